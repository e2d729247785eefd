# Fault: the wrist wrench sensor is three times noisier than the default
# (σ per 100 Hz report: 0.047 N and 0.0047 N·m against 0.016 N and 0.0016
# N·m). The inertia estimate and contact sensing must cope.
wrist_sensor:
  force_sigma_N: 0.04743416490252569
  torque_sigma_Nm: 0.004743416490252569
