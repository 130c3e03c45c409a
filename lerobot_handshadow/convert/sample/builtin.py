"""The built-in sample recording: a rendered right hand doing a scripted pick-and-place.

Everything is generated from code, deterministically (no downloaded data): a scripted SO-101
joint trajectory (reach, pinch-close, lift, move, lower, release, retract; minimum-jerk between
waypoints) → forward kinematics → ``gripper_frame_link`` pose → the landmarks of a hand asking
for exactly that pose and opening (``synthetic_hand.hand_landmarks_for_gripper``) → the camera
frame of the configured stand (``paper_stand`` by default) → a ray-cast RGB-D render
(:mod:`~lerobot_handshadow.convert.sample.hand_render`) of the hand, its sleeve, a block it carries, a
table and a wall → an SDK-layout RealSense ``.bag`` (``bag_writer.RealSenseBagWriter``; depth
aligned to colour: same intrinsics, identity extrinsics, 1 mm units).

Beside the bag, ``<name>.truth.npz`` holds the ground truth (:class:`SampleTruth`): per frame
the joint trajectory, tool poses and the 21 landmarks in the base and camera frames and in
pixels, and the camera's pose.

Options for the camera-pose work: ``marker`` prints the ChArUco board on the table (at its
configured pose), ``head_motion`` moves the camera along a head-like path (yaw about the vertical,
pitch about the image's x axis, translation; sums of sines) around the configured pose.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from lerobot_handshadow.convert.camera_pose.extrinsics import CameraPoseConfig, camera_to_base
from lerobot_handshadow.convert.camera_pose.marker import MarkerConfig, board_texture
from lerobot_handshadow.convert.recording.bag_writer import RealSenseBagWriter
from lerobot_handshadow.convert.sample.hand_render import (
    Box,
    Decal,
    HandRenderConfig,
    HandRenderer,
    RenderedFrame,
    SceneConfig,
    TexturedPlane,
)
from lerobot_handshadow.convert.sample.synthetic_hand import SyntheticHandConfig, hand_landmarks_for_gripper
from lerobot_handshadow.robot.kinematics import load_chain
from lerobot_handshadow.robot.so101 import BUILTIN_URDF
from lerobot_handshadow.types import Intrinsics, RigidTransform

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Waypoint:
    """A key pose of the scripted motion."""

    t_frac: float
    """Time as a fraction of the sample's duration, in [0, 1]."""
    q_rad: tuple[float, float, float, float, float]
    """Arm joints (shoulder pan, shoulder lift, elbow flex, wrist flex, wrist roll), new-calib radians."""
    gripper_rad: float
    """Gripper joint angle (rad): small = closed, large = open."""


OPEN_RAD = 1.0
GRASP_RAD = 0.4
"""Gripper angle while holding the block: the hand's thumb and index pads ≈ 30 mm apart."""
DEFAULT_WAYPOINTS: tuple[Waypoint, ...] = (
    # Tool point (gripper_frame_link) in the base frame; approach pitched ≈ 20° down; wrist rolled
    # +2.45 rad, so the stand camera sees the back of the hand, thumb and index unoccluded (the
    # view MediaPipe tracks best here, and whose depth reaches the thumb and index).
    Waypoint(0.00, (-0.462, -0.46, 1.04, -0.24, 2.45), OPEN_RAD),  # start (0.28, 0.13, 0.11) m, open
    Waypoint(0.16, (-0.332, -0.48, 0.90, -0.08, 2.45), OPEN_RAD),  # above the block (0.30, 0.10, 0.13)
    Waypoint(0.28, (-0.332, -0.12, 1.06, -0.60, 2.45), OPEN_RAD),  # down at it (0.30, 0.10, 0.08)
    Waypoint(0.37, (-0.332, -0.12, 1.06, -0.60, 2.45), GRASP_RAD),  # pinch closed
    Waypoint(0.50, (-0.332, -0.48, 0.90, -0.08, 2.45), GRASP_RAD),  # lifted
    Waypoint(0.65, (-0.688, -0.28, 0.68, -0.04, 2.45), GRASP_RAD),  # moved (0.27, 0.20, 0.14)
    Waypoint(0.76, (-0.688, 0.04, 0.86, -0.56, 2.45), GRASP_RAD),  # lowered (0.27, 0.20, 0.08)
    Waypoint(0.85, (-0.688, 0.04, 0.86, -0.56, 2.45), OPEN_RAD),  # released
    Waypoint(1.00, (-0.462, -0.46, 1.04, -0.24, 2.45), OPEN_RAD),  # retracted to the start
)
"""Pick at the 3rd–4th waypoints, place at the 7th–8th (tool heights equal, block on the table)."""


@dataclass(frozen=True)
class SampleSceneConfig:
    """The world around the hand, in the robot base frame (metres)."""

    table_srgb: tuple[float, float, float] = (0.45, 0.33, 0.24)
    table_pattern: str = "wood"
    table_period_m: float = 0.08
    table_contrast: float = 0.10
    wall_x_m: float = 0.75
    """A wall facing the camera at base x = wall_x_m (the table top is z = 0)."""
    wall_srgb: tuple[float, float, float] = (0.86, 0.85, 0.82)
    block: bool = True
    """Render the block the hand picks and places."""
    block_size_m: tuple[float, float, float] = (0.03, 0.03, 0.08)
    """Block edges: across the pinch, along it, height."""
    block_srgb: tuple[float, float, float] = (0.15, 0.45, 0.80)
    grasp_waypoints: tuple[int, int] = (3, 7)
    """The block is held from the waypoint the pinch closes at to the one it opens at."""
    forearm_heading_deg: float = 200.0
    """Direction from the wrist to the elbow in the table plane (0° = base +x, 90° = +y)."""
    elbow_height_m: float = 0.06
    """The elbow sits this high above the table (sets the forearm's slope)."""


@dataclass(frozen=True)
class HeadMotionConfig:
    """A head-worn camera's motion around its configured pose: ``a·sin(2π f t + φ)`` per axis."""

    yaw_deg: float = 15.0
    """Turn about the base's vertical axis through the camera (amplitude, deg)."""
    pitch_deg: float = 10.0
    """Nod about the camera's x axis (image right)."""
    translation_m: tuple[float, float, float] = (0.05, 0.05, 0.05)
    """Amplitude along base x, y, z."""
    yaw_hz: float = 0.6
    pitch_hz: float = 0.8
    translation_hz: tuple[float, float, float] = (0.5, 0.7, 0.9)
    phase_rad: tuple[float, float, float, float, float] = (0.0, 1.0, 2.0, 3.0, 4.0)
    """Phases of yaw, pitch, x, y, z."""


def head_path(motion: HeadMotionConfig, T_base_cam: RigidTransform, t_s: np.ndarray) -> np.ndarray:
    """(T, 4, 4) camera poses ``T_base_cam(t) = [Rz(yaw) R₀ Rx(pitch) | t₀ + d]``."""
    ph = motion.phase_rad
    yaw = np.radians(motion.yaw_deg) * np.sin(2 * np.pi * motion.yaw_hz * t_s + ph[0])
    pitch = np.radians(motion.pitch_deg) * np.sin(2 * np.pi * motion.pitch_hz * t_s + ph[1])
    axes = zip(motion.translation_m, motion.translation_hz, ph[2:], strict=True)
    d = np.stack([a * np.sin(2 * np.pi * f * t_s + p) for a, f, p in axes], axis=1)
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    one, zero = np.ones_like(yaw), np.zeros_like(yaw)
    Rz = np.stack([np.stack(r, 1) for r in ((cy, -sy, zero), (sy, cy, zero), (zero, zero, one))], 1)
    Rx = np.stack([np.stack(r, 1) for r in ((one, zero, zero), (zero, cp, -sp), (zero, sp, cp))], 1)
    T = np.repeat(np.eye(4)[None], len(t_s), axis=0)
    T[:, :3, :3] = Rz @ T_base_cam.R @ Rx
    T[:, :3, 3] = T_base_cam.t_m + d
    return T


@dataclass(frozen=True)
class SampleConfig:
    """Everything that defines the sample recording (defaults: 5 s, 30 fps, 640×480)."""

    duration_s: float = 5.0
    fps: float = 30.0
    width: int = 640
    height: int = 480
    fx: float = 615.0
    fy: float = 615.0
    cx: float = 319.5
    cy: float = 239.5
    """Colour intrinsics (pixels), a D435's at 640×480; depth is rendered in the same grid."""
    depth_units_m: float = 0.001
    seed: int = 0
    """Seeds the colour sensor noise (replaces ``render.sensor.seed``)."""
    min_tool_height_m: float = 0.05
    """The scripted tool point must stay this high above the table: the IK raises lower targets
    (``IKConfig.z_min_m``), so a lower script would not be recoverable from the recording."""
    camera: CameraPoseConfig = field(default_factory=CameraPoseConfig)
    """The camera's (mean) pose."""
    marker: MarkerConfig | None = None
    """Print this ChArUco board on the table (None: no board)."""
    marker_margin_m: float = 0.015
    """White paper around the printed pattern."""
    head_motion: HeadMotionConfig | None = None
    """Move the camera like a head-worn one (None: still)."""
    waypoints: tuple[Waypoint, ...] = DEFAULT_WAYPOINTS
    urdf_path: str = str(BUILTIN_URDF)
    hand: SyntheticHandConfig = field(default_factory=SyntheticHandConfig)
    render: HandRenderConfig = field(default_factory=HandRenderConfig)
    scene: SampleSceneConfig = field(default_factory=SampleSceneConfig)

    @property
    def intrinsics(self) -> Intrinsics:
        return Intrinsics(self.width, self.height, self.fx, self.fy, self.cx, self.cy)

    @property
    def n_frames(self) -> int:
        return round(self.duration_s * self.fps) + 1


@dataclass
class SampleTruth:
    """Ground truth of a sample recording, T frames."""

    t_s: np.ndarray
    """(T,) frame times (s), ``index / fps``."""
    q_rad: np.ndarray
    """(T, 5) arm joints (rad)."""
    gripper_rad: np.ndarray
    """(T,) gripper joint (rad)."""
    T_base_tool: np.ndarray
    """(T, 4, 4) ``gripper_frame_link`` poses in the base frame (m)."""
    p_base_m: np.ndarray
    """(T, 21, 3) hand landmarks in the base frame."""
    p_cam_m: np.ndarray
    """(T, 21, 3) hand landmarks in the colour camera's optical frame."""
    uv_px: np.ndarray
    """(T, 21, 2) their projections (u right, v down, origin at the top-left pixel's centre)."""
    T_base_cam: np.ndarray
    """(4, 4) camera optical frame → base (the configured pose; the mean pose of a moving camera)."""
    K: np.ndarray
    """(3, 3) colour (and depth) camera matrix."""
    T_base_cam_frames: np.ndarray | None = None
    """(T, 4, 4) the camera's pose in each frame (equal to ``T_base_cam`` for a still camera)."""

    def __post_init__(self) -> None:
        if self.T_base_cam_frames is None:
            self.T_base_cam_frames = np.repeat(np.asarray(self.T_base_cam)[None], len(self.t_s), axis=0)

    def save(self, path: str | Path) -> None:
        np.savez_compressed(Path(path), **{name: getattr(self, name) for name in self.__dataclass_fields__})

    @classmethod
    def load(cls, path: str | Path) -> SampleTruth:
        optional = {"T_base_cam_frames"}
        with np.load(Path(path)) as data:
            missing = sorted(set(cls.__dataclass_fields__) - set(data.files) - optional)
            if missing:
                raise ValueError(f"{path}: not a sample ground-truth file, missing arrays {missing}")
            return cls(**{name: data[name] for name in cls.__dataclass_fields__ if name in data.files})


def truth_path(bag_path: str | Path) -> Path:
    """Where the ground truth of the sample at ``bag_path`` is saved: ``<name>.truth.npz``."""
    bag_path = Path(bag_path)
    return bag_path.with_name(bag_path.stem + ".truth.npz")


def scripted_joints(config: SampleConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frame times (T,), arm joints (T, 5) and gripper (T,) (rad): minimum-jerk between waypoints."""
    wps = config.waypoints
    t_key = np.array([w.t_frac for w in wps]) * config.duration_s
    if len(wps) < 2 or np.any(np.diff(t_key) <= 0.0) or t_key[0] != 0.0 or wps[-1].t_frac != 1.0:
        raise ValueError(
            "SampleConfig.waypoints need ≥ 2 entries with t_frac strictly increasing from 0 to 1, "
            f"got {[w.t_frac for w in wps]}"
        )
    q_key = np.array([(*w.q_rad, w.gripper_rad) for w in wps])
    t_s = np.arange(config.n_frames) / config.fps
    k = np.clip(np.searchsorted(t_key, t_s, side="right") - 1, 0, len(wps) - 2)
    s = np.clip((t_s - t_key[k]) / (t_key[k + 1] - t_key[k]), 0.0, 1.0)
    s = s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
    q = q_key[k] + s[:, None] * (q_key[k + 1] - q_key[k])
    return t_s, q[:, :5], q[:, 5]


def _plane(
    T_cam_base: RigidTransform,
    normal_base: np.ndarray,
    point_base: np.ndarray,
    u_base: np.ndarray,
    v_base: np.ndarray,
    **look: object,
) -> TexturedPlane:
    """A base-frame plane through ``point_base`` with ``normal_base`` as a camera-frame ``TexturedPlane``."""
    n_cam = T_cam_base.R @ normal_base
    origin_cam = T_cam_base.apply(point_base)
    return TexturedPlane(
        normal_cam=tuple(n_cam),
        offset_m=float(n_cam @ origin_cam),
        origin_cam_m=tuple(origin_cam),
        u_axis_cam=tuple(T_cam_base.R @ u_base),
        v_axis_cam=tuple(T_cam_base.R @ v_base),
        **look,
    )


MARKER_PX_PER_SQUARE = 64
"""Texels per board square of the printed board decal (≈ 0.55 mm each for 35 mm squares)."""


def board_decal(config: SampleConfig, T_cam_base: RigidTransform) -> Decal:
    """The printed board (pattern + white margin) as a decal on the table, in the camera frame."""
    marker = config.marker
    T_base_board = marker.T_base_board
    if abs(T_base_board.R[2, 2] + 1.0) > 1e-6 or abs(T_base_board.t_m[2]) > 1e-9:
        raise ValueError(
            "SampleConfig.marker: the sample renders the board lying face up on the table (z = 0, board z "
            f"= base -z); got T_base_board {T_base_board.matrix.round(4).tolist()}"
        )
    n = MARKER_PX_PER_SQUARE
    pattern = board_texture(marker, n)
    margin_px = round(config.marker_margin_m / marker.square_m * n)
    texture = np.pad(pattern, margin_px, constant_values=255)
    margin_m = margin_px * marker.square_m / n
    x_b, y_b = T_base_board.R[:, 0], T_base_board.R[:, 1]
    origin = T_base_board.t_m - margin_m * (x_b + y_b)
    width_m, height_m = (s + 2 * margin_m for s in marker.size_m)
    return Decal(
        texture=texture,
        origin_cam_m=tuple(T_cam_base.apply(origin)),
        u_axis_cam=tuple(T_cam_base.R @ x_b),
        v_axis_cam=tuple(T_cam_base.R @ y_b),
        size_m=(width_m, height_m),
    )


def sample_scene(config: SampleConfig, T_cam_base: RigidTransform) -> SceneConfig:
    """The table (base z = 0, with the printed board when configured) and the wall, in the camera frame."""
    sc = config.scene
    ex, ey, ez = np.eye(3)
    table = _plane(
        T_cam_base,
        ez,
        np.zeros(3),
        ex,
        ey,
        albedo_srgb=sc.table_srgb,
        pattern=sc.table_pattern,
        period_m=sc.table_period_m,
        contrast=sc.table_contrast,
        decal=board_decal(config, T_cam_base) if config.marker is not None else None,
    )
    wall = _plane(T_cam_base, -ex, sc.wall_x_m * ex, ey, ez, albedo_srgb=sc.wall_srgb, pattern="plain")
    return SceneConfig(planes=(table, wall))


def forearm_directions(p_base_m: np.ndarray, scene: SampleSceneConfig, forearm_length_m: float) -> np.ndarray:
    """(T, 3) unit wrist → elbow directions (base frame) for landmarks (T, 21, 3): a fixed heading
    in the table plane, sloping so that the elbow is ``elbow_height_m`` above the table."""
    dz = np.clip((scene.elbow_height_m - p_base_m[:, 0, 2]) / forearm_length_m, -1.0, 1.0)
    heading = np.radians(scene.forearm_heading_deg)
    horizontal = np.sqrt(1.0 - dz * dz)
    return np.stack([horizontal * np.cos(heading), horizontal * np.sin(heading), dz], axis=1)


def _upright(x_m: float, y_m: float, yaw_rad: float, height_m: float) -> np.ndarray:
    """Pose of a block standing on the table at (x, y), turned by ``yaw_rad`` about z."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = [x_m, y_m, 0.5 * height_m]
    return T


def block_poses(config: SampleConfig, t_s: np.ndarray, T_base_tool: np.ndarray) -> np.ndarray:
    """(T, 4, 4) block poses in the base frame: standing on the table under the pinch until the
    grasp, carried rigidly with the tool while held, standing where it was released after."""
    height = config.scene.block_size_m[2]
    t_grasp, t_release = (
        config.waypoints[i].t_frac * config.duration_s for i in config.scene.grasp_waypoints
    )
    i_grasp = int(np.clip(np.searchsorted(t_s, t_grasp), 0, len(t_s) - 1))
    i_release = int(np.clip(np.searchsorted(t_s, t_release), i_grasp, len(t_s) - 1))
    T_grasp = T_base_tool[i_grasp]
    start = _upright(T_grasp[0, 3], T_grasp[1, 3], np.arctan2(T_grasp[1, 2], T_grasp[0, 2]), height)
    T_tool_block = np.linalg.inv(T_grasp) @ start
    held = T_base_tool @ T_tool_block
    release = held[i_release]
    poses = np.repeat(start[None], len(t_s), axis=0)
    poses[i_grasp:i_release] = held[i_grasp:i_release]
    poses[i_release:] = _upright(
        release[0, 3], release[1, 3], np.arctan2(release[1, 0], release[0, 0]), height
    )
    return poses


def sample_truth(config: SampleConfig) -> SampleTruth:
    """The scripted motion's ground truth (no rendering)."""
    intr = config.intrinsics
    T_base_cam = camera_to_base(config.camera)
    t_s, q_rad, gripper_rad = scripted_joints(config)
    T_base_tool = load_chain(config.urdf_path).fk(q_rad)
    if np.any(T_base_tool[:, 2, 3] < config.min_tool_height_m):
        raise ValueError(
            f"the scripted motion puts the tool {T_base_tool[:, 2, 3].min():.3f} m above the table, below "
            f"SampleConfig.min_tool_height_m = {config.min_tool_height_m} m; check SampleConfig.waypoints"
        )
    grasp, release = config.scene.grasp_waypoints
    if not 0 <= grasp < release < len(config.waypoints):
        raise ValueError(
            f"SampleSceneConfig.grasp_waypoints {config.scene.grasp_waypoints} must be two increasing "
            f"indices into the {len(config.waypoints)} waypoints"
        )
    p_base = np.stack(
        [hand_landmarks_for_gripper(T, g, config.hand) for T, g in zip(T_base_tool, gripper_rad, strict=True)]
    )
    T_base_cam_frames = (
        head_path(config.head_motion, T_base_cam, t_s)
        if config.head_motion is not None
        else np.repeat(T_base_cam.matrix[None], len(t_s), axis=0)
    )
    T_cam_base = np.linalg.inv(T_base_cam_frames)
    p_cam = np.einsum("tij,tkj->tki", T_cam_base[:, :3, :3], p_base) + T_cam_base[:, None, :3, 3]
    uv_px = np.stack(
        [
            intr.fx * p_cam[..., 0] / p_cam[..., 2] + intr.cx,
            intr.fy * p_cam[..., 1] / p_cam[..., 2] + intr.cy,
        ],
        axis=-1,
    )
    return SampleTruth(
        t_s=t_s,
        q_rad=q_rad,
        gripper_rad=gripper_rad,
        T_base_tool=T_base_tool,
        p_base_m=p_base,
        p_cam_m=p_cam,
        uv_px=uv_px,
        T_base_cam=T_base_cam.matrix,
        K=intr.K,
        T_base_cam_frames=T_base_cam_frames,
    )


def render_sample_frames(config: SampleConfig, truth: SampleTruth) -> Iterator[RenderedFrame]:
    """The sample's RGB-D frames, one at a time, for ``truth = sample_truth(config)``."""
    T_cam_base_frames = np.linalg.inv(truth.T_base_cam_frames)
    moving = not np.allclose(truth.T_base_cam_frames, truth.T_base_cam_frames[:1])
    forearm_base = forearm_directions(truth.p_base_m, config.scene, config.render.look.forearm_length_m)
    forearm_cam = np.einsum("tij,tj->ti", T_cam_base_frames[:, :3, :3], forearm_base)
    T_cam_block = T_cam_base_frames @ block_poses(config, truth.t_s, truth.T_base_tool)
    half = 0.5 * np.asarray(config.scene.block_size_m)
    render = replace(config.render, sensor=replace(config.render.sensor, seed=config.seed))

    def cam_base(i: int) -> RigidTransform:
        return RigidTransform(T_cam_base_frames[i, :3, :3], T_cam_base_frames[i, :3, 3])

    renderer = HandRenderer(config.intrinsics, render, sample_scene(config, cam_base(0)))
    for i in range(len(truth.t_s)):
        if moving and i > 0:
            renderer.set_scene(sample_scene(config, cam_base(i)))
        boxes = (
            (Box(T_cam_block[i, :3, 3], T_cam_block[i, :3, :3], half, config.scene.block_srgb),)
            if config.scene.block
            else ()
        )
        yield renderer.render(truth.p_cam_m[i], boxes, frame_index=i, forearm_dir_cam=forearm_cam[i])


def sample_bag_writer(path: str | Path, config: SampleConfig) -> RealSenseBagWriter:
    """An SDK-layout bag writer for ``config``'s camera: depth rendered in the colour grid."""
    intr = config.intrinsics
    return RealSenseBagWriter(
        path,
        intr,
        intr,
        RigidTransform.identity(),
        config.depth_units_m,
        color_fps=config.fps,
        depth_fps=config.fps,
    )


def write_sample_recording(
    path: str | Path, config: SampleConfig = SampleConfig(), overwrite: bool = False
) -> SampleTruth:
    """Render the sample and write it to ``path`` (``.bag``) plus ``<name>.truth.npz``; returns the truth."""
    path = Path(path)
    if path.exists():
        if not overwrite:
            raise FileExistsError(f"{path} exists; pass overwrite=True (or another path) to write the sample")
        path.unlink()
    path.parent.mkdir(parents=True, exist_ok=True)
    truth = sample_truth(config)
    with sample_bag_writer(path, config) as writer:
        for t, frame in zip(truth.t_s, render_sample_frames(config, truth), strict=True):
            depth_u16 = np.clip(np.rint(frame.depth_m / config.depth_units_m), 0, np.iinfo(np.uint16).max)
            writer.add_depth(float(t), depth_u16.astype(np.uint16))
            writer.add_color(float(t), frame.color_rgb)
    truth.save(truth_path(path))
    logger.info(
        "sample recording: %d frames (%.1f s at %g fps) → %s (+ %s)",
        len(truth.t_s),
        config.duration_s,
        config.fps,
        path,
        truth_path(path).name,
    )
    return truth


def main() -> None:
    parser = argparse.ArgumentParser(description="Write the built-in sample recording (.bag + .truth.npz).")
    parser.add_argument("path", type=Path, help="output .bag")
    parser.add_argument("--duration-s", type=float, default=SampleConfig.duration_s)
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    write_sample_recording(args.path, SampleConfig(duration_s=args.duration_s), overwrite=args.overwrite)


