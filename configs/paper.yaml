# The paper's settings (REFERENCE.md §1), for comparisons: causal EMA smoothing of the 2-D
# landmarks (α = 0.8, here applied to the 3-D landmarks) and of the joints (α_IK = 0.5), depth
# from a single pixel, no gap bridging, the MCP midpoint itself as the tool point, and the
# paper's [-100, 100] action range. Everything else keeps our defaults (consistent frames, the
# knuckle-line jaw axis, the thumb's direction from its CMC, limits inside the IK, ...), which is
# what fixes the paper's 36 mm / 163° IK error.
landmark_smoothing:
  method: ema
  ema_alpha: 0.8
joint_smoothing:
  method: ema
  ema_alpha: 0.5
deproject:
  window_px: 1
gaps:
  bridging:
    max_gap_s: 0.0
hand_pose:
  tool_offset_m: [0.0, 0.0, 0.0]
gripper:
  mode: offset
output:
  units: range_m100_100
