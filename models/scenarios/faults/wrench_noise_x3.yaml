# Fault: the wrist wrench sensor is three times noisier than the default
# (0.05 N, 0.005 N·m). The inertia estimate and contact sensing must cope.
wrist_sensor:
  force_sigma_N: 0.15
  torque_sigma_Nm: 0.015
