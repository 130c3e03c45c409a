"""Live hand shadowing: the follower mirrors a hand in front of a RealSense, in real time.

``config_handshadow_live`` registers ``--teleop.type=handshadow_live`` (light imports);
``handshadow_live`` is the teleoperator (capture and processing threads, safety logic),
``pipeline`` the per-frame chain of the converter's stages, ``realsense_source`` the SDK capture.
Sits above the converter and the robot package (it imports both; neither imports it).
"""
