# red_T: the T (models/tools/T.yaml) in the target's colour, a tool
# the robot must never take for the target.
name: red_T
color: [0.90, 0.10, 0.10]   # the target's colour
thickness: 0.02
mass: 0.22
parts:
  - [[0.00, -0.012], [0.28, -0.012], [0.28, 0.012], [0.00, 0.012]]
  - [[0.26, -0.10], [0.29, -0.10], [0.29, 0.10], [0.26, 0.10]]
