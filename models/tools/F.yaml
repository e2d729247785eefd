# F: a bar with two prongs on one side (concave: a reference line can cross
# it several times).
name: F
color: [0.20, 0.80, 0.30]
thickness: 0.02
mass: 0.22
parts:
  - [[0.00, -0.012], [0.31, -0.012], [0.31, 0.012], [0.00, 0.012]]
  - [[0.28, 0.012], [0.31, 0.012], [0.31, 0.13], [0.28, 0.13]]
  - [[0.17, 0.012], [0.20, 0.012], [0.20, 0.10], [0.17, 0.10]]
