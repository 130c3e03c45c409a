"""RealSense ``.bag`` → LeRobotDataset conversion, one module per pipeline stage."""
