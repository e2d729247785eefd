# red_cloud: the cloud (models/tools/cloud.yaml) in the target's colour, a tool
# the robot must never take for the target.
name: red_cloud
color: [0.90, 0.10, 0.10]   # the target's colour
thickness: 0.02
mass: 1.2
parts:
  - [[0.00, -0.015], [0.20, -0.015], [0.20, 0.015], [0.00, 0.015]]
  - [[0.33, 0.00], [0.3095, 0.0566], [0.26, 0.08], [0.2105, 0.0566],
     [0.19, 0.00], [0.2105, -0.0566], [0.26, -0.08], [0.3095, -0.0566]]
