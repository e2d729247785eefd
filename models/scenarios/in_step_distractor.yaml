# The paper's moving box (Fig. 6): the distractor first moves in step with
# the hand (copying the scripted hand path, shifted by in_step_offset_W),
# then leaves for its own circle. The contingency check must not take it for
# the tool: its canonical correlation drops after the in-step phase.
distractor:
  present: true
  in_step_until_s: 1.5
  in_step_offset_W: [-0.9, 0.0]
