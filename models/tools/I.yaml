# I: a straight bar.
name: I
color: [0.95, 0.55, 0.10]
thickness: 0.02
mass: 0.15
parts:
  - [[0.00, -0.012], [0.32, -0.012], [0.32, 0.012], [0.00, 0.012]]
