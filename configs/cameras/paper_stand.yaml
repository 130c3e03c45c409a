# Camera pose of the paper's stand, re-expressed in the official SO-101 base frame
# (base_link of so101_new_calib.urdf: x forward, y left, z up; metres).
#
# `matrix` is T_base_cam: it maps a point in the camera optical frame (x right, y down,
# z forward) to the robot base frame, p_base = R @ p_cam + t. Columns of R are the camera
# axes expressed in the base frame.
#
# Derivation (REFERENCE.md §1 step 3 and §4):
#   The paper gives, in the base frame of the authors' dual-arm URDF (arms point along -y),
#     R_dual_cam = [[-1, 0, 0], [0, sin50, -cos50], [0, -cos50, -sin50]],
#     t_dual_cam = (0.04, -0.049, 0.48) m   (camera 50 deg below horizontal).
#   The right arm's base sits at b = (-0.11603, -0.0146, 0.0048) in that frame, turned -90 deg
#   about z (arm +x = dual -y):  R_dual_arm = Rz(-90) = [[0, 1, 0], [-1, 0, 0], [0, 0, 1]].
#   Hence  R_base_cam = R_dual_arm^T @ R_dual_cam  and  t_base_cam = R_dual_arm^T @ (t - b):
#     x_cam (image right) = (0, -1, 0)                 -> the robot's right (-y)
#     y_cam (image down)  = (-sin50, 0, -cos50)        =  z_cam x x_cam
#     z_cam (optical axis)= (cos50, 0, -sin50)         -> forward and 50 deg down
#     t = (0.0344, 0.15603, 0.4752) m                  -> 34 mm forward, 156 mm left, 475 mm up
#   cos50 = 0.6427876097, sin50 = 0.7660444431.
# The authors' arm base differs slightly from the official one (first joint origin 0.0452/0.0648
# vs 0.0388/0.0624 m); the camera is kept where the paper puts it relative to the base, not
# shifted by that difference.
matrix:
  - [0.0, -0.7660444431, 0.6427876097, 0.0344]
  - [-1.0, 0.0, 0.0, 0.15603]
  - [0.0, -0.6427876097, -0.7660444431, 0.4752]
  - [0.0, 0.0, 0.0, 1.0]
