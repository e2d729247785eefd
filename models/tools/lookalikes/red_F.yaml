# red_F: the F (models/tools/F.yaml) in the target's colour, a tool
# the robot must never take for the target.
name: red_F
color: [0.90, 0.10, 0.10]   # the target's colour
thickness: 0.02
mass: 0.22
parts:
  - [[0.00, -0.012], [0.31, -0.012], [0.31, 0.012], [0.00, 0.012]]
  - [[0.28, 0.012], [0.31, 0.012], [0.31, 0.13], [0.28, 0.13]]
  - [[0.17, 0.012], [0.20, 0.012], [0.20, 0.10], [0.17, 0.10]]
