# Fault: white pixel noise, σ = 20 of 255 intensity levels per channel.
camera_noise:
  pixel_sigma: 20.0
