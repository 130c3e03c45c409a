"""The built-in sample: a rendered right hand doing a pick-and-place, written as a RealSense ``.bag``.

Takes nothing but a :class:`~.builtin.SampleConfig`; gives a recording (colour + exact depth in
the SDK's bag layout) and its ground truth (``.truth.npz``: the commanded gripper poses in the
robot base frame (m), joint angles (rad), landmarks in the camera frame (m) and pixels).

Modules: :mod:`.synthetic_hand` (landmarks of a hand that asks for a given gripper pose),
:mod:`.hand_render` (ray-cast skin, nails, sleeve, block; colour and depth images),
:mod:`.builtin` (the scripted task and the writer; ``python -m lerobot_handshadow.convert.sample``).
"""
