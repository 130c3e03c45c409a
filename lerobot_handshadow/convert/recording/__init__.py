"""Recordings in, frames out: the RealSense SDK's ROS1 ``.bag`` read without the SDK.

Takes a ``.bag`` path; gives :class:`~lerobot_handshadow.types.RGBDFrame` on a constant-rate
timeline (``t_s = k / fps`` after the first colour frame): colour (H, W, 3) uint8 RGB, raw depth
(z16 codes) and, on request, depth aligned to the colour image (m, colour-camera z), with the
streams' intrinsics, depth units and the depth → colour extrinsic from the bag itself.

Modules: :mod:`.bag_reader` (the reader interface, ``open_recording``), :mod:`.bag_chunks` and
:mod:`.ros1_messages` (payloads by the bag index; the SDK's fixed message types),
:mod:`.timeline` (which source frame each output frame shows), :mod:`.frame_gate` (which timeline
frames an episode keeps), :mod:`.prefetch` (decoding in a background thread), :mod:`.bag_writer`
(writing SDK-layout bags: the sample and test recordings).
"""
