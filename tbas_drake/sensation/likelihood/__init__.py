"""The likelihood map of the hidden target's centre as plain data and
functions (no Drake): the grid, what the camera can see, the evidence
(camera, sweep, contact, push) and the summary the `likelihood` output
carries. The LeafSystem that keeps the map is
sensation/visual_haptic_memory.py."""
