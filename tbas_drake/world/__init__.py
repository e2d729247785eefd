"""The simulated world and the robot's sensors: the MultibodyPlant (arm,
tool, table, target, screen, distractor), the wrist force/torque sensor,
the tactile skin, the camera and its noise, tool files and scenarios.
Ground truth lives here; no TBAS module imports it."""
