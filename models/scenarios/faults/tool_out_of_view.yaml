# Fault: the camera is shifted 0.14 m to the left, so its view ends at
# x = 0.66 m on the working plane instead of 0.80 m: during about half of
# the swing the far end of the T (up to a third of its area) leaves the
# image. The robot's camera calibration knows the shifted camera.
camera:
  X_PB:
    translation: [-0.14, 0.35, 2.0]
    rotation: !Rpy {deg: [180.0, 0.0, 0.0]}
