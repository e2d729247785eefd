# `tbas learn`: the blinder is away and the target in view, so the camera
# sees what each poke does to it. Nothing else moves.
blinder:
  present: false
distractor:
  present: false
target:
  present: true
  position_W: [0.10, 0.70]
time_limit_s: 200.0
