# Fault: one camera frame in five is lost.
camera_noise:
  drop_probability: 0.2
