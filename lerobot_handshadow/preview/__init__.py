"""Headless preview: the recording, its depth and the simulated SO-101 executing the trajectory, as an MP4.

``python -m lerobot_handshadow.preview --repo-id user/ds --episode 0 --out preview.mp4`` (or ``--bag``);
see ``render.render_preview`` for the Python API.
"""
