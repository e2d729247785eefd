# Poking experiments: a fixed post (a welded cylinder) in view, no target,
# no blinder, no distractor, so the contact solver can be measured apart
# from the target (benchmarks/contact.py).
blinder:
  present: false
distractor:
  present: false
target:
  present: false
post:
  present: true
  position_W: [0.35, 0.45]
  radius_m: 0.015
