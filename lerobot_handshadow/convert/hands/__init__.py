"""Hand landmark stage: detectors (MediaPipe, replay from file), hand selection and identity.

Modules: :mod:`.detector` (the ``HandDetector`` interface), :mod:`.mediapipe_detector`,
:mod:`.replay_detector`, :mod:`.tracking` (which hand to follow, swap correction).
"""
