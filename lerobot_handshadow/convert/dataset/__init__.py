"""Dataset output: actions + synchronised frames → a LeRobotDataset (v3.0), written atomically.

Takes the recording, the timeline frames an episode keeps and its actions (follower units:
degrees / 0–100, or ±100); gives LeRobot's files (``data/``, ``videos/``, ``meta/``) in a staging
work folder that the pipeline moves into place at the end.

Modules: :mod:`.output_config` (what the dataset holds, video settings), :mod:`.dataset_writer`
(features as ``lerobot-record`` writes them for ``so101_follower``), :mod:`.dataset_root` (repo
ids, the locked work folder, the final move that never replaces what is not a dataset),
:mod:`.episode_writer` (the writer process's parent and child sides), :mod:`.writer_process`
(starting that process before anything else is imported), :mod:`.video_encoder` (PyAV encoding as
frames come).
"""
