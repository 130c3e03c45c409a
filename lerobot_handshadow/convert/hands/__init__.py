"""Hands: colour images → the followed hand's 21 landmarks, its label and a stable identity.

Takes RGB uint8 images with their times ``t_s``; gives per frame
:class:`~lerobot_handshadow.types.HandDetection` (``uv_px`` (21, 2) colour pixels, MediaPipe's
metric ``p_world_m`` (21, 3), handedness, score) and the one hand to follow.

Modules: :mod:`.detector` (the ``HandDetector`` interface), :mod:`.mediapipe_detector` with
:mod:`.hand_model` (the model bundle), :mod:`.replay_detector` (landmark files),
:mod:`.tracking` (which hand to follow, swap correction), :mod:`.chunked` (several detectors on
one video, stitched without seams).
"""
