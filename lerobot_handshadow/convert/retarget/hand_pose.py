"""Target gripper pose from 3-D hand landmarks (the paper's construction + a fixed hand→tool map).

Hand frame ``[e1 e2 e3]`` from landmarks in any frame (here the base frame, m), with the centre
``c`` = midpoint of thumb MCP (2) and index MCP (5) and the finger direction
``d = norm(u_thumb + u_index)``, unit vectors along the thumb and the index finger (MCP → tip, 5→8);
when a tip is missing ``d = norm(c − wrist)`` (REFERENCE §1 step 4). ``thumb_base`` chooses where
``u_thumb`` starts:

* ``cmc`` (default): the whole thumb, CMC (1) → tip (4), a baseline ≈ 1.6× longer than the
  phalanges'. A thumb MCP pixel error then tilts ``d`` less, and the MCP is the thumb landmark
  hidden most often: under the palm whenever the camera sees the back of the hand. On the built-in
  sample (stand camera, back of the hand) the approach of MediaPipe's lifted hand is 2.6° median
  from the truth, against 6.0° with the MCP base (``benchmarks/lifting.py``, each on a sample posed
  by it); on MediaPipe's world landmarks of the real hand video its frame-to-frame jitter is 1.10°
  against 1.20°.
* ``mcp``: the paper's phalanges, MCP (2) → tip (4).

``e1`` is the jaw-opening direction (thumb → index side), ``e2`` the approach, ``e3 = e1 × e2``.
``jaw_axis`` chooses ``e1``:

* ``knuckles`` (default): the knuckle line, index MCP (5) → little-finger MCP (17), made ⟂ ``d``;
  ``e2 = d``. The knuckles run across the palm, so the roll follows the palm (the forearm's
  pronation), and the approach is the fingers' direction itself. Without the little-finger MCP the
  line is thumb MCP → index MCP.
* ``thumb_index`` (the paper): ``e1 = norm(P5 − P2)``, ``e3 = norm(e1 × d)``, ``e2 = e3 × e1``.
  On a real hand the thumb's MCP sits ~25 mm nearer the wrist than the index's, so this ``e1`` runs
  largely along the fingers (62–78° from the knuckle line in ``synthetic_hand``'s pinch): MediaPipe's
  landmarks of a thumb-up fist ask for a wrist roll of 77° instead of ≈ 0.

Where the frame is degenerate (``|sin(e1 line, d)| < min_sin_angle``: the finger direction runs along
the jaw line) and ``degenerate_fallback: palm``, ``d`` is taken in the palm plane instead: from the
wrist (0) to the middle of the index (5) and little-finger (17) MCPs, so every hand with its knuckles
and wrist gives a target. A jaw line shorter than ``min_mcp_distance_m`` (its baseline: the knuckle
row, or the paper's thumb → index MCP) is degenerate too, and gives none. :data:`TARGET_PATHS` names
the path each frame took (``TargetTrack.path``).

SO-101 ``gripper_frame_link`` (the IK tool frame, official URDF): ``z`` = approach; the moving jaw
turns about tool ``−y`` and sits on the tool ``−x`` side, so the jaws open along tool ``x``
(at q = 0: z = base +x, x ≈ base −z, moving jaw on top). The fixed map ``R_HAND_TOOL`` sends

    tool x = e1 (thumb → index),  tool z = e2 (approach),  tool y = z × x = −e3,

i.e. the thumb plays the moving jaw and the index the fixed jaw. Checked against the URDF and
MediaPipe's real landmarks (``tests/convert/retarget/test_conventions.py``): a thumb-up "handshake"
(fingers forward, thumb on top) asks for wrist roll ≈ 0, a right hand palm down (thumb on the
robot's left) for roll ≈ +90° and a left hand palm down for ≈ −90°, all inside the roll range
(−157° … +163°). ``thumb_jaw="fixed"`` turns the map by 180° about the approach. Using
``[e1 e2 e3]`` directly as the tool orientation (the reference implementation's omission) is 90° off
for a hand posed like the gripper.

The tool point is ``c + R_base_tool @ tool_offset_m``: the offset (tool frame, m) moves the target
from the knuckles to the pinch point between thumb and index tips, where the gripper frame sits.

:func:`hand_frames` / :func:`gripper_targets_from_landmarks` build the frames / targets of a whole
track at once (the converter's path); the per-frame :func:`hand_frame` /
:func:`gripper_target_from_landmarks` are the same computation on a track of one frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from lerobot_handshadow.types import NUM_LANDMARKS

WRIST, THUMB_CMC, THUMB_MCP, THUMB_TIP, INDEX_MCP, INDEX_TIP, PINKY_MCP = 0, 1, 2, 4, 5, 8, 17
PATH_NONE, PATH_TIPS, PATH_WRIST, PATH_PALM = 0, 1, 2, 3
TARGET_PATHS = ("none", "tips", "wrist", "palm")
"""How a frame's ``d`` was built, by ``TargetTrack.path`` value: no target; the thumb's and the
index's directions to their tips; the wrist → MCP-midpoint fallback (a tip missing); the palm-plane
fallback (degenerate)."""

R_HAND_TOOL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
"""Columns: the tool axes x, y, z expressed in the hand frame [e1 e2 e3] (x = e1, y = −e3, z = e2)."""
R_ROLL_180 = np.diag([-1.0, -1.0, 1.0])
"""180° about the tool z (approach) axis."""


@dataclass(frozen=True)
class HandPoseConfig:
    """How a hand becomes a gripper target pose."""

    tool_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.06)
    """Tool point relative to the MCP midpoint, in the tool frame (m). Default: 60 mm along the
    approach, about the distance from the thumb/index knuckle midpoint to the pad-to-pad pinch
    point of an adult hand (62 mm in ``synthetic_hand``), where the held object is; (0, 0, 0) is
    the paper's target (the knuckle midpoint)."""
    thumb_jaw: Literal["moving", "fixed"] = "moving"
    """Which SO-101 jaw the thumb plays (see the module docstring)."""
    jaw_axis: Literal["knuckles", "thumb_index"] = "knuckles"
    """``e1``: the knuckle line (index → little-finger MCP) made ⟂ the finger direction, or the
    paper's thumb MCP → index MCP (see the module docstring)."""
    thumb_base: Literal["cmc", "mcp"] = "cmc"
    """Where ``u_thumb`` starts: the thumb's CMC (1), the whole thumb, or the paper's MCP (2), its
    phalanges only (see the module docstring)."""
    min_mcp_distance_m: float = 0.01
    """A jaw line shorter than this (index → little-finger MCP with ``knuckles``, thumb → index MCP
    with ``thumb_index``) gives no target: a degenerate frame (a detection that collapsed the hand)."""
    min_sin_angle: float = 0.05
    """A jaw line (``e1`` before orthogonalisation) and ``d`` closer to parallel than asin(0.05) ≈ 3°
    are degenerate."""
    degenerate_fallback: Literal["palm", "none"] = "palm"
    """A degenerate frame takes ``d`` from the palm plane (wrist → index/little-finger MCP midpoint);
    ``none``: it gives no target (the paper)."""

    def __post_init__(self) -> None:
        if self.degenerate_fallback not in ("palm", "none"):
            raise ValueError(
                f"HandPoseConfig.degenerate_fallback must be 'palm' or 'none', got "
                f"{self.degenerate_fallback!r}"
            )
        if self.thumb_base not in ("cmc", "mcp"):
            raise ValueError(f"HandPoseConfig.thumb_base must be 'cmc' or 'mcp', got {self.thumb_base!r}")
        if self.jaw_axis not in ("knuckles", "thumb_index"):
            raise ValueError(
                f"HandPoseConfig.jaw_axis must be 'knuckles' or 'thumb_index', got {self.jaw_axis!r}"
            )


@dataclass(frozen=True)
class TargetPose:
    """A gripper target in the base frame."""

    T_base_tool: np.ndarray
    """(4, 4) requested ``gripper_frame_link`` pose (m)."""
    center_base_m: np.ndarray
    """(3,) MCP midpoint (the paper's target position; vertex of the gripper angle)."""
    R_base_hand: np.ndarray
    """(3, 3) hand frame [e1 e2 e3]."""
    used_wrist_fallback: bool
    """``d`` came from wrist → centre because a fingertip was missing."""
    used_palm_fallback: bool = False
    """``d`` came from the palm plane because the frame was degenerate."""


@dataclass(frozen=True)
class TargetTrack:
    """Gripper targets of every frame of a recording in the base frame; NaN where ``valid`` is False."""

    T_base_tool: np.ndarray
    """(T, 4, 4) requested ``gripper_frame_link`` poses (m)."""
    center_base_m: np.ndarray
    """(T, 3) MCP midpoints."""
    R_base_hand: np.ndarray
    """(T, 3, 3) hand frames [e1 e2 e3]."""
    used_wrist_fallback: np.ndarray
    """(T,) bool: ``d`` came from wrist → centre (meaningful where ``valid``)."""
    valid: np.ndarray
    """(T,) bool: the frame has a target."""
    path: np.ndarray | None = None
    """(T,) int8 index into :data:`TARGET_PATHS`: how ``d`` was built (0 = no target)."""
    degenerate: np.ndarray | None = None
    """(T,) bool: the paper's frame was degenerate (whether or not the palm fallback saved it): the
    jaw line along ``d`` or shorter than ``min_mcp_distance_m``."""


def hand_tool_rotation(thumb_jaw: Literal["moving", "fixed"] = "moving") -> np.ndarray:
    """``R_hand_tool`` (3, 3) for the chosen thumb ↔ jaw correspondence."""
    if thumb_jaw == "moving":
        return R_HAND_TOOL
    if thumb_jaw == "fixed":
        return R_HAND_TOOL @ R_ROLL_180
    raise ValueError(f"HandPoseConfig.thumb_jaw must be 'moving' or 'fixed', got {thumb_jaw!r}")


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit rows of ``v`` (T, 3) and their norms (T,); zero rows stay zero. ``np.vecdot`` is the same
    dot product as ``v @ v`` on one row, so a batch and a single frame give identical bits."""
    n = np.sqrt(np.vecdot(v, v))
    return v / np.where(n > 0.0, n, 1.0)[:, None], n


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products of the rows of (T, 3) arrays."""
    return np.stack(
        [a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
         a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]],
        axis=1,
    )


def _one_hand(p_m: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One frame's landmarks (21, 3) and validity (21,) as a track of one frame."""
    p_m, valid = np.asarray(p_m, dtype=np.float64), np.asarray(valid, dtype=bool)
    if p_m.shape != (NUM_LANDMARKS, 3) or valid.shape != (NUM_LANDMARKS,):
        raise ValueError(f"expected landmarks (21, 3) and valid (21,), got {p_m.shape} and {valid.shape}")
    return p_m[None], valid[None]


def hand_frames(
    p_m: np.ndarray, valid: np.ndarray, config: HandPoseConfig = HandPoseConfig()
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The paper's hand frame for every frame of a track, landmarks ``p_m`` (T, 21, 3) in any frame
    with ``valid`` (T, 21) (a non-finite landmark counts as missing).

    Returns ``c`` (T, 3), ``R = [e1 e2 e3]`` (T, 3, 3), ``used_wrist_fallback`` (T,), ``ok`` (T,):
    False (and ``c``, ``R`` NaN) where the MCPs are missing or the frame is degenerate (and the palm
    fallback is off or impossible), ``path`` (T,) int8 (:data:`TARGET_PATHS`) and ``degenerate`` (T,).
    """
    p_m, valid = np.asarray(p_m, dtype=np.float64), np.asarray(valid, dtype=bool)
    if p_m.ndim != 3 or p_m.shape[1:] != (NUM_LANDMARKS, 3) or valid.shape != p_m.shape[:2]:
        raise ValueError(
            f"expected landmarks (T, 21, 3) and valid (T, 21), got {p_m.shape} and {valid.shape}"
        )
    valid = valid & np.isfinite(p_m).all(axis=2)
    p2, p5 = p_m[:, THUMB_MCP], p_m[:, INDEX_MCP]
    c = 0.5 * (p2 + p5)
    line, width = _unit(p5 - p2)
    if config.jaw_axis == "knuckles":  # the jaw line's baseline is then the knuckle row
        knuckle_line, knuckle_width = _unit(p_m[:, PINKY_MCP] - p5)
        line = np.where(valid[:, PINKY_MCP, None], knuckle_line, line)
        width = np.where(valid[:, PINKY_MCP], knuckle_width, width)
    thumb_base = THUMB_CMC if config.thumb_base == "cmc" else THUMB_MCP
    tips = valid[:, THUMB_TIP] & valid[:, INDEX_TIP] & valid[:, thumb_base]
    u_thumb, _ = _unit(p_m[:, THUMB_TIP] - p_m[:, thumb_base])
    u_index, _ = _unit(p_m[:, INDEX_TIP] - p5)
    d_tips, _ = _unit(u_thumb + u_index)
    d_wrist, _ = _unit(c - p_m[:, WRIST])
    d = np.where(tips[:, None], d_tips, d_wrist)
    _, sin_angle = _unit(_cross(line, d))
    mcps = valid[:, THUMB_MCP] & valid[:, INDEX_MCP]
    has_d = mcps & (tips | valid[:, WRIST])
    base_ok = mcps & (width >= config.min_mcp_distance_m)
    ok = base_ok & has_d
    degenerate = (ok & ~(sin_angle >= config.min_sin_angle)) | (has_d & ~base_ok)
    ok &= sin_angle >= config.min_sin_angle
    path = np.where(ok, np.where(tips, PATH_TIPS, PATH_WRIST), PATH_NONE).astype(np.int8)
    if config.degenerate_fallback == "palm":
        d_palm, _ = _unit(0.5 * (p_m[:, INDEX_MCP] + p_m[:, PINKY_MCP]) - p_m[:, WRIST])
        _, sin_palm = _unit(_cross(line, d_palm))
        palm = base_ok & ~ok & valid[:, WRIST] & valid[:, PINKY_MCP] & (sin_palm >= config.min_sin_angle)
        d = np.where(palm[:, None], d_palm, d)
        path[palm] = PATH_PALM
        ok |= palm
    if config.jaw_axis == "knuckles":
        e2 = d
        e1, _ = _unit(line - np.vecdot(line, d)[:, None] * d)
        e3 = _cross(e1, e2)
    else:
        e1 = line
        e3, _ = _unit(_cross(e1, d))
        e2 = _cross(e3, e1)
    R = np.stack([e1, e2, e3], axis=2)
    c[~ok], R[~ok] = np.nan, np.nan
    return c, R, ~tips, ok, path, degenerate


def hand_frame(
    p_m: np.ndarray, valid: np.ndarray, config: HandPoseConfig = HandPoseConfig()
) -> tuple[np.ndarray, np.ndarray, bool] | None:
    """The paper's hand frame from landmarks ``p_m`` (21, 3) in any frame: ``(c, R = [e1 e2 e3],
    used_wrist_fallback)``, or None when the MCPs are missing or the frame is degenerate."""
    c, R, fallback, ok, _, _ = hand_frames(*_one_hand(p_m, valid), config)
    return (c[0], R[0], bool(fallback[0])) if ok[0] else None


def gripper_targets_from_landmarks(
    p_base_m: np.ndarray, valid: np.ndarray, config: HandPoseConfig = HandPoseConfig()
) -> TargetTrack:
    """Requested ``gripper_frame_link`` pose of every frame of a track (landmarks (T, 21, 3) in the
    base frame, m, with ``valid`` (T, 21)); frames without a target (thumb/index MCP missing,
    degenerate hand) are NaN and not ``valid``."""
    c, R_base_hand, fallback, ok, path, degenerate = hand_frames(p_base_m, valid, config)
    R_base_tool = R_base_hand @ hand_tool_rotation(config.thumb_jaw)
    T = np.full((len(ok), 4, 4), np.nan)
    T[ok] = np.eye(4)
    T[ok, :3, :3] = R_base_tool[ok]
    T[ok, :3, 3] = c[ok] + R_base_tool[ok] @ np.asarray(config.tool_offset_m, dtype=np.float64)
    return TargetTrack(T_base_tool=T, center_base_m=c, R_base_hand=R_base_hand, used_wrist_fallback=fallback,
                       valid=ok, path=path, degenerate=degenerate)


def gripper_target_from_landmarks(
    p_base_m: np.ndarray, valid: np.ndarray, config: HandPoseConfig = HandPoseConfig()
) -> TargetPose | None:
    """Requested ``gripper_frame_link`` pose for one hand (landmarks (21, 3) in the base frame, m),
    or None when no target can be built (thumb/index MCP missing, degenerate hand)."""
    track = gripper_targets_from_landmarks(*_one_hand(p_base_m, valid), config)
    if not track.valid[0]:
        return None
    return TargetPose(
        T_base_tool=track.T_base_tool[0], center_base_m=track.center_base_m[0],
        R_base_hand=track.R_base_hand[0], used_wrist_fallback=bool(track.used_wrist_fallback[0]),
        used_palm_fallback=bool(track.path[0] == PATH_PALM),
    )
