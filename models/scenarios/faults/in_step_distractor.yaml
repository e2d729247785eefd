# Fault: the distractor box copies the hand's motion (shifted 0.9 m to the
# left) for the first 2.5 s, well into the swing, before it leaves for its
# circle: the contingency check must not adopt it as the tool
# (models/scenarios/in_step_distractor.yaml is the paper's 1.5 s version).
distractor:
  present: true
  in_step_until_s: 2.5
  in_step_offset_W: [-0.9, 0.0]
