"""The contact-line solver (the paper's sensory extension, Sec. II-D and
III-B): where the tool touched, from the wrist wrench alone, and where the
bare arm touched, from the skin. One module per part: the configs, the
predicted and residual wrench, the onset/release detector, the polygon's
geometry, the line of action and its candidates, their pruning, the
choice of point, the skin, the per-simulation state, and the LeafSystem."""
