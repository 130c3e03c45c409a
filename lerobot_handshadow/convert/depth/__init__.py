"""Depth geometry: raw depth → colour-aligned metric depth → 3-D landmarks in the camera frame.

Takes raw depth (z16 codes, depth units m/code), both streams' intrinsics and the depth → colour
extrinsic; gives depth in m at colour pixels (:mod:`.align`), and for 21 landmark pixels
``uv_px`` (N, 21, 2) their 3-D points ``p_cam_m`` (N, 21, 3) in the colour camera's optical frame
(x right, y down, z forward) with a validity mask (:mod:`.deproject`).
"""
