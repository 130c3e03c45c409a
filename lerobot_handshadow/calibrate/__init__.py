"""Camera calibration from the printed marker board: print the board, then estimate a still
camera's ``T_base_cam`` from a recording that shows it and write the camera YAML the converter
reads (``python -m lerobot_handshadow.calibrate``)."""
