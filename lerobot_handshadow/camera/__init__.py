"""Camera geometry shared by the converter and the preview: lens models and the camera model.

:mod:`.lens` maps pixels ↔ normalised image coordinates ↔ rays for every RealSense distortion
model; :mod:`.model` is one colour camera (intrinsics + ``T_base_cam``) and its JSON file.
"""
