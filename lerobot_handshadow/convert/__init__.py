"""RealSense recordings → SO-101 LeRobotDataset: the converter, one sub-package per pipeline stage.

Data flows down the stages, each importing only those above it in this list (and the shared
:mod:`lerobot_handshadow.types`, :mod:`lerobot_handshadow.camera`, :mod:`lerobot_handshadow.robot`):

1. :mod:`.depth` — raw depth → colour-aligned depth (m) → landmarks in 3-D (camera frame, m);
2. :mod:`.recording` — ``.bag`` → constant-rate RGB-D frames with their calibration;
3. :mod:`.hands` — colour images → the followed hand's 21 landmarks (px, and metric shape);
4. :mod:`.lift` — landmarks + depth → the hand's 3-D landmark centres (camera frame, m);
5. :mod:`.camera_pose` — the camera's pose in the robot base frame (configured, or from a board);
6. :mod:`.retarget` — 3-D landmarks → gripper targets → joints (rad), filtered;
7. :mod:`.dataset` — actions + frames → LeRobotDataset files, atomically;
8. :mod:`.sample` — the built-in rendered recording and its ground truth.

The orchestration sits here: :mod:`.config` (all stages' settings), :mod:`.observe` (pass 1:
detect and lift), :mod:`.actions` (pass 2: landmarks → actions), :mod:`.quality` (the report),
:mod:`.pipeline` (recordings → dataset), :mod:`.distributed` (many recordings in shards) and
``__main__`` (the command line). :mod:`.errors` holds
the conversion's errors.
"""
