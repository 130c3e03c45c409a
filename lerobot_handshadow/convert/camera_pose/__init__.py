"""Where the camera is: the colour camera's pose ``T_base_cam`` in the robot base frame.

Takes the ``camera`` configuration (a preset, position + look-at point, or a 4×4 matrix); gives a
:class:`~lerobot_handshadow.types.RigidTransform` with ``p_base_m = R @ p_cam_m + t_m``
(:mod:`.extrinsics`).
"""
