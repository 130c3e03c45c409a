# Every converter setting with its default (python -m lerobot_handshadow.convert --config FILE).
# A config file only needs the keys it changes; this one lists them all, as documentation.
# Frames: camera optical frame (x right, y down, z forward); robot base = SO-101 base_link
# (x forward, z up). Units: metres, radians, seconds, pixels unless a name says otherwise.
# Each section is one pipeline stage's dataclass; its docstrings explain every field:
#   camera            lerobot_handshadow/convert/camera_pose/extrinsics.py   CameraPoseConfig (see configs/cameras/)
#   camera.marker     lerobot_handshadow/convert/camera_pose/marker.py   the printed ChArUco board and where it lies
#                     (mode: marker = a pose per frame from it; python -m lerobot_handshadow.calibrate prints it
#                     and calibrates a still camera)
#   camera_motion     lerobot_handshadow/convert/retarget/camera_motion.py (filtering of mode: marker's poses)
#   detector          lerobot_handshadow/convert/hands/mediapipe_detector.py
#   selection         lerobot_handshadow/convert/hands/tracking.py (which hand, swap correction)
#   observe           lerobot_handshadow/convert/observe.py (parallel detectors)
#   deproject         lerobot_handshadow/convert/depth/deproject.py
#   lift              lerobot_handshadow/convert/lift/config_lift.py (pixels + depth → 3-D landmarks)
#   landmark_smoothing / gaps   lerobot_handshadow/convert/retarget/filters.py, gaps.py (3-D, camera frame)
#   hand_pose         lerobot_handshadow/convert/retarget/hand_pose.py (hand frame → gripper_frame_link)
#   ik                lerobot_handshadow/robot/ik.py
#   gripper           lerobot_handshadow/convert/retarget/gripper.py
#   joint_smoothing   lerobot_handshadow/convert/retarget/joint_smoothing.py
#   output            lerobot_handshadow/convert/config.py (dataset contents, units)
#   recording         lerobot_handshadow/convert/recording/sources.py (ROS 2 bag topics: null = found)
# Every default works at every RealSense frame rate (6, 15, 30, 60, 90 fps): a zero_lag cutoff_hz
# at or above 0.8 × fps/2 is lowered to that limit, with one logged note (2.4 Hz at 6 fps).
camera:
  look_at_m: null
  marker:
    corner_sigma_px: 0.3
    depth_sigma_m: 0.002
    depth_window_px: 5
    dictionary: DICT_4X4_50
    marker_m: 0.026
    matrix: null
    max_reprojection_px: 2.0
    min_corners: 6
    origin_base_m:
    - 0.55
    - 0.2725
    - 0.0
    square_m: 0.035
    squares_x: 7
    squares_y: 5
    subpix_window: 0.15
    use_depth: true
    yaw_deg: -90.0
  matrix: null
  mode: fixed
  position_m: null
  preset: paper_stand
  up:
  - 0.0
  - 0.0
  - 1.0
camera_motion:
  bridging_method: hermite
  smoothing:
    cutoff_hz: 6.0
    ema_alpha: 0.8
    method: zero_lag
    one_euro_beta: 0.05
    one_euro_d_cutoff_hz: 1.0
    one_euro_min_cutoff_hz: 1.0
deproject:
  max_depth_m: 5.0
  mcp_fallback: true
  min_depth_m: 0.1
  min_valid_fraction: 0.5
  undistort_iterations: 20
  window_px: 5
detector:
  min_hand_detection_confidence: 0.5
  min_hand_presence_confidence: 0.5
  min_tracking_confidence: 0.5
  mirrored: false
  model_path: null
  num_hands: 1
fps: null
gaps:
  bridging:
    max_gap_s: 0.3
    method: linear
  trim_ends: true
gripper:
  binary_hysteresis_rad: 0.13962634015954636
  binary_threshold_rad: 1.0471975511965976
  max_rad: 1.658
  min_rad: 0.087
  min_vector_m: 0.001
  mode: offset
  offset_rad: -0.175
  phi_max_rad: 1.5707963267948966
hand_pose:
  # palm: a degenerate frame (|sin(jaw line, d)| < min_sin_angle) takes d from the palm plane
  # (wrist → index/little-finger MCP midpoint); none: such a frame has no target (the paper).
  degenerate_fallback: palm
  # knuckles: the jaw axis (tool x) is the knuckle line, index → little-finger MCP, made ⟂ the
  # fingers' direction d, which is the approach; the wrist roll follows the palm. thumb_index:
  # the paper's thumb MCP → index MCP, which on a real hand runs largely along the fingers (a
  # thumb-up fist asks for roll 77° instead of ≈ 0).
  jaw_axis: knuckles
  # a jaw line shorter than this (the knuckle row; with thumb_index, thumb MCP → index MCP) is a
  # degenerate frame without a target.
  min_mcp_distance_m: 0.01
  min_sin_angle: 0.05
  # cmc: the thumb's direction runs from its CMC (landmark 1) to the tip, the whole thumb; its MCP
  # (2), often hidden under the palm, then tilts the approach less. mcp: the paper's MCP → tip.
  thumb_base: cmc
  thumb_jaw: moving
  tool_offset_m:
  - 0.0
  - 0.0
  - 0.06
ik:
  damping_m: 0.001
  error_damping: 0.5
  extrapolate_seed: true
  keyframe_stride: 8
  max_iters: 100
  max_step_rad: 0.3
  orientation_damping: 0.05
  orientation_weight: 1.0
  posture_gain: 0.3
  reach_tol_m: 0.001
  step_tol_rad: 0.001
  tol_m: 0.0001
  z_min_m: 0.05
joint_smoothing:
  cutoff_hz: 4.0
  ema_alpha: 0.5
  limits:
    arm_lower_rad:
    - -1.91986
    - -1.74533
    - -1.69
    - -1.65806
    - -2.74385
    arm_upper_rad:
    - 1.91986
    - 1.74533
    - 1.69
    - 1.65806
    - 2.84121
    gripper_lower_rad: -0.174533
    gripper_upper_rad: 1.74533
  max_velocity_rad_s:
  - 4.0
  - 4.0
  - 4.0
  - 4.0
  - 4.0
  - 4.0
  method: zero_lag
landmark_smoothing:
  cutoff_hz: 6.0
  ema_alpha: 0.8
  method: zero_lag
  one_euro_beta: 0.05
  one_euro_d_cutoff_hz: 1.0
  one_euro_min_cutoff_hz: 1.0
lift:
  # fit (default): MediaPipe's metric hand (world landmarks) fitted to the depth-lifted landmarks
  # (robust similarity, pixel rays for landmarks without usable depth); a landmark whose depth
  # lies more than consistency_m in front of the fitted hand (occluded) or more than behind_m
  # behind it (depth edge, background) is flagged and takes the hand's depth on its own pixel ray;
  # up to behind_m behind it the depth wins (nothing in front of a hand puts its surface farther
  # away: the detector's shape is wrong there). depth: the paper's per-landmark deprojection
  # (deproject: section), bit for bit as before; with hand_pose.degenerate_fallback: none as well,
  # the whole conversion is the paper's.
  # the skin seen from the back of the hand (skin_model: view): the thumb's CMC and MCP lie palmar
  # of the knuckle plane, a hand's thickness under the back of the palm (per landmark 0..20, m;
  # source in config_lift.py); it takes over from surface_offset_m as the cosine between the ray
  # and the fitted palm's palmar normal rises from 0 to back_full_cos (1: the weight is that
  # cosine), scaled down while the thumb's and fingers' joints lie less than palmar_full_m palmar
  # of the knuckle plane on average (a flat hand has no side to tell).
  back_full_cos: 1.0
  back_offset_m:
  - 0.018
  - 0.03
  - 0.02
  - 0.01
  - 0.008
  - 0.013
  - 0.009
  - 0.008
  - 0.007
  - 0.013
  - 0.009
  - 0.008
  - 0.007
  - 0.012
  - 0.0085
  - 0.0075
  - 0.0065
  - 0.011
  - 0.008
  - 0.007
  - 0.006
  behind_m: 0.05
  # bone_samples depth pixels along each bone (0 = off, else >= 3); a bone whose samples
  # (+ offsets) lie within bone_flat_m of a line gives its two joints a candidate depth, and a
  # landmark keeps the farthest of its own depth and its bones' that lies on the fitted hand (an
  # occluder only lies in front: the thumb MCP under the palm's edge). Off by default: with
  # MediaPipe's pixels it adds jerk and little accuracy (see config_lift.py).
  bone_flat_m: 0.004
  bone_samples: 0
  # landmarks whose bones are cylinders for skin_model: view (thumb IP and tip, DIPs, tips): a
  # bone coming towards the camera is seen r / sin(angle to the ray) before its joint, at most
  # capsule_max_radii radii (one finger's thickness) before it.
  capsule_landmarks:
  - 3
  - 4
  - 7
  - 8
  - 11
  - 12
  - 15
  - 16
  - 19
  - 20
  capsule_max_radii: 2.0
  completion_sigma_m: 0.02
  consistency_m: 0.015
  iterations: 5
  method: fit
  min_consistent: 5
  min_depth_landmarks: 3
  palmar_full_m: 0.01
  ray_weight: 0.3
  robust_m: 0.03
  scale_range:
  - 0.6
  - 1.6
  # a ramp soft_m wide across each edge of that band: a landmark whose depth lies near an edge
  # takes a blend of its measured and the hand's depth, so crossing the edge moves it continuously
  # (no frame-to-frame jump).
  # view (default): each landmark's measured depth gets the skin depth of the fitted hand's pose
  # (a curled fingertip under its own distal bone, the thumb's base under the back of the palm;
  # lift/skin.py); fixed: surface_offset_m whatever the view. The fit itself uses surface_offset_m.
  skin_model: view
  soft_m: 0.005
  # skin → joint centre along the ray for a joint seen broadside, per landmark 0..20 (wrist; thumb
  # CMC, MCP, IP, tip; index, middle, ring, little MCP, PIP, DIP, tip): half the finger / knuckle /
  # wrist thickness of an adult hand (sources in config_lift.py).
  surface_offset_m:
  - 0.018
  - 0.015
  - 0.013
  - 0.01
  - 0.008
  - 0.013
  - 0.009
  - 0.008
  - 0.007
  - 0.013
  - 0.009
  - 0.008
  - 0.007
  - 0.012
  - 0.0085
  - 0.0075
  - 0.0065
  - 0.011
  - 0.008
  - 0.007
  - 0.006
observe:
  align_batch_frames: 8
  backoff_max_chunks: 16
  chunk_frames: 60
  detect_workers: 2
  handoff_tolerance_px: 1.0
  prefetch_frames: 8
  warmup_frames: 8
output:
  camera_key: egocentric
  crf: 26
  depth_video: false
  encoder_queue_frames: 60
  encoder_threads: 1
  gop: 2
  pix_fmt: yuv420p
  preset: ultrafast
  sim_camera:
    distance_m: 0.7
    far_m: 5.0
    fov_deg: 55.0
    height: 240
    near_m: 0.02
    pitch_deg: -25.0
    target_m:
    - 0.15
    - 0.0
    - 0.12
    width: 320
    yaw_deg: 30.0
  sim_view: false
  stats_every_frames: 3
  units: degrees
  vcodec: h264
  writer_niceness: 10
recording:
  ros2:
    color_info_topic: null
    color_topic: null
    depth_info_topic: null
    depth_topic: null
    depth_units_m: 0.001
    extrinsics_topic: null
selection:
  follow: right
  max_jump: 1.5
  max_lost_s: 0.5
  swap_correction: true
  switch_votes: 12
  vote_window: 15
task: Pick up the object and place it at the target location.
urdf: null
