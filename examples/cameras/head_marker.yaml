# A RealSense worn on the head (glasses, a strap) that moves while you record: the converter finds
# the printed marker board in every frame and computes the camera's pose there, so head turns do
# not become robot motion. Pass it with `--config examples/cameras/head_marker.yaml`.
#
# 1. Print the board at 100 % (no fit-to-page):
#      python -m lerobot_handshadow.calibrate board --out board.png --pdf
#    and check its 100 mm bar (if a square is not 35.0 mm, set marker.square_m to what you measure).
# 2. Lay it flat on the table, face up, its text on the far side from the robot, its top-left
#    pattern corner ("origin") at origin_base_m in the SO-101 base frame (origin on the table under
#    the first joint, x forward, y to the robot's left, z up, metres): by default 55 cm in front of
#    the base and 27.25 cm to its left, the pattern's top edge square to the robot's x axis.
# 3. Keep the board in view while you record: frames where it is hidden for longer than
#    gaps.bridging.max_gap_s hold the last action, like frames without a hand.
camera:
  mode: marker
  marker:
    origin_base_m: [0.55, 0.2725, 0.0]
    yaw_deg: -90.0
