"""Feeling through the tool: the inertia estimator, the contact-line
solver, the visual-haptic associative memory and the likelihood map of the
hidden target."""
