"""Recordings in, frames out: RealSense SDK ``.bag`` files (read without the SDK), ROS 2 bags and
frame folders, through one reader interface.

Takes a recording path (:func:`.sources.open_recording` picks the reader); gives
:class:`~lerobot_handshadow.types.RGBDFrame` on a constant-rate timeline (``t_s = k / fps`` after
the first colour frame): colour (H, W, 3) uint8 RGB, raw depth (16-bit codes) and, on request,
depth aligned to the colour image (m, colour-camera z), with the streams' intrinsics, depth units
and the depth → colour extrinsic from the recording itself.

Modules: :mod:`.base` (the reader interface, ``Recording``), :mod:`.sources` (``open_recording``:
the reader by the file given), :mod:`.bag_reader` (RealSense ROS 1 bags), :mod:`.rosbag2_reader`
(ROS 2 bags, sqlite3 and MCAP), :mod:`.frame_folder` (colour + depth images), :mod:`.bag_chunks` and
:mod:`.ros1_messages` (payloads by the bag index; the SDK's fixed message types),
:mod:`.timeline` (which source frame each output frame shows), :mod:`.frame_gate` (which timeline
frames an episode keeps), :mod:`.prefetch` (decoding in a background thread), :mod:`.bag_writer`
(writing SDK-layout bags: the sample and test recordings).
"""
