"""Seeing the body: hand kinematics from the encoders, the camera
segmenter, the canonical-correlation contingency that finds the tool, and
the body schema that assimilates it."""
