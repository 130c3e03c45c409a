"""SO-101 side: kinematics, IK, the ``handshadow`` teleoperator and the ``so101_sim`` robot."""
