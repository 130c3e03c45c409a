"""Retargeting: 3-D hand landmarks → gripper targets → IK joints → smoothed follower joints.

Takes landmark tracks ``p_cam_m`` / ``p_base_m`` (T, 21, 3) with validity masks and times
``t_s``; gives the target gripper pose (4×4, base frame, m), the gripper angle (rad), joint
trajectories ``q_rad`` (T, 6) and a :class:`~.trajectory.Trajectory` of every per-frame result.

Modules: :mod:`.filters` (landmark and joint filters), :mod:`.gaps` (bridging short losses),
:mod:`.hand_pose` (the paper's hand frame and the fixed hand → tool map), :mod:`.gripper`
(thumb–index opening → jaw angle), :mod:`.joint_smoothing` (after IK; velocity and position
limits), :mod:`.trajectory` (the per-episode record). IK itself is
:mod:`lerobot_handshadow.robot.ik`.
"""
