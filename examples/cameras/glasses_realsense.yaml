# A RealSense worn on glasses (or a head strap), the wearer seated behind the SO-101 and looking
# down at the workspace. Pass it with `--config examples/cameras/glasses_realsense.yaml`.
#
# All values are in the SO-101 base frame (origin on the table under the first joint, x forward,
# y to the robot's left, z up), in metres. This is a *fixed* pose: the converter applies it to every
# frame, so keep your head still while recording (a 10° head turn moves a target 40 cm away by
# about 7 cm), or track the camera with a printed board instead (examples/cameras/head_marker.yaml).
# Measure it for your own set-up:
#   position_m: the camera between your eyes: here 35 cm behind the base, 5 cm to its left,
#               55 cm above the table (seated, the table at elbow height).
#   look_at_m:  where you look while working: the middle of the workspace, 20 cm in front of the base.
#   up:         roughly up in the image (the top of your head); only its part across the view counts.
camera:
  preset: null
  position_m: [-0.35, 0.05, 0.55]
  look_at_m: [0.20, 0.0, 0.0]
  up: [0.0, 0.0, 1.0]
