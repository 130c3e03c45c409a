"""lerobot_handshadow: RealSense recordings of a human hand → SO-101 LeRobot datasets."""

__version__ = "0.1.0"
