"""Where preview frames come from: a converted dataset episode, or a ``.bag`` run through the converter.

Each source yields ``PreviewFrame`` s on the recording's constant-rate timeline with the commanded
joints (``q_rad`` (5,), ``gripper_rad``; radians, ``so101_new_calib`` convention) and, when known,
the overlays: landmarks ``uv_px`` (21, 2) and ``p_base_m`` (21, 3), ``target_pose_base`` (4, 4).

A converted dataset keeps its overlays in ``meta/handshadow/``: ``episode_<N:06d>.npz``
(``convert.trajectory.Trajectory``; dataset frame ``i`` is trajectory row ``flatnonzero(keep)[i]``),
``config.yaml`` (the conversion settings: camera pose, action units) and ``camera.json`` (the
colour camera model, ``save_camera_model``). Whatever is absent is simply not drawn.
"""

from __future__ import annotations

import abc
import logging
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from lerobot_handshadow.camera.model import CameraModel, load_camera_model
from lerobot_handshadow.robot.so101 import ACTION_NAMES, ActionUnits, action_to_joints
from lerobot_handshadow.types import RigidTransform

logger = logging.getLogger(__name__)

HANDSHADOW_META = Path("meta") / "handshadow"
"""The converter's extra files inside a dataset."""


@dataclass
class PreviewFrame:
    """One timeline frame to preview."""

    index: int
    t_s: float
    color_rgb: np.ndarray
    """(H, W, 3) uint8."""
    depth_m: np.ndarray | None
    """(H, W) metres aligned to the colour image, 0 = no data; ``None`` when the source has no depth."""
    q_rad: np.ndarray
    """(5,) commanded arm joints; NaN = no command (the simulated arm holds its last target)."""
    gripper_rad: float
    uv_px: np.ndarray | None = None
    p_base_m: np.ndarray | None = None
    target_pose_base: np.ndarray | None = None
    """Requested ``gripper_frame_link`` pose, ``None`` (or NaN) where there is none."""
    T_base_cam: np.ndarray | None = None
    """(4, 4) this frame's camera pose when the camera moves (``camera.mode: marker``); ``None`` (or
    NaN): the source's camera model."""

    def camera(self, default: CameraModel | None) -> CameraModel | None:
        """The camera model to draw this frame with."""
        if default is None or self.T_base_cam is None or not np.all(np.isfinite(self.T_base_cam)):
            return default
        T = self.T_base_cam
        return CameraModel(default.intrinsics, RigidTransform(T[:3, :3], T[:3, 3]))


class PreviewSource(abc.ABC):
    """Frames of one episode, with its rate and (optional) camera model."""

    def __init__(
        self, name: str, fps: float, n_frames: int, camera: CameraModel | None,
        board_pose_base: np.ndarray | None = None,
    ) -> None:
        self.name, self.fps, self.n_frames, self.camera = name, fps, n_frames, camera
        self.board_pose_base = board_pose_base
        """(4, 4) the marker board's pose in the base frame when the camera was tracked from it."""

    @abc.abstractmethod
    def __iter__(self) -> Iterator[PreviewFrame]:
        """The frames in timeline order."""

    def close(self) -> None:  # noqa: B027 (optional hook: only sources holding files override it)
        """Release files."""


def _dataset_units(meta_dir: Path) -> ActionUnits:
    """Action units the converter used (``output.units`` of its saved config), degrees by default."""
    config = meta_dir / "config.yaml"
    settings = yaml.safe_load(config.read_text()) if config.is_file() else None
    return ActionUnits((settings or {}).get("output", {}).get("units", ActionUnits.DEGREES))


def _board_pose(meta_dir: Path) -> np.ndarray | None:
    """The marker board's pose (4×4, base frame) if the converter tracked the camera from it."""
    path = meta_dir / "config.yaml"
    settings = (yaml.safe_load(path.read_text()) or {}) if path.is_file() else {}
    if settings.get("camera", {}).get("mode") != "marker":
        return None
    from lerobot_handshadow.convert.config import load_config

    return load_config(path).camera.marker.T_base_board.matrix


def _load_trajectory_rows(meta_dir: Path, episode: int, n_frames: int) -> dict[str, np.ndarray] | None:
    """Per-dataset-frame overlay arrays of ``episode``, or ``None`` when absent or inconsistent."""
    path = meta_dir / f"episode_{episode:06d}.npz"
    if not path.is_file():
        logger.info("no %s: previewing without landmark/target overlays", path)
        return None
    with np.load(path) as data:
        rows = np.flatnonzero(data["keep"]) if "keep" in data else np.arange(len(data["t_s"]))
        if len(rows) != n_frames:
            logger.warning(
                "%s has %d kept frames but the episode has %d: overlays skipped", path, len(rows), n_frames
            )
            return None
        keys = ("uv_px", "p_base_m", "target_pose_base", "T_base_cam")
        overlays = {key: data[key][rows] for key in keys if key in data}
        if "target_valid" in data:
            overlays["target_valid"] = data["target_valid"][rows]
    return overlays


class DatasetSource(PreviewSource):
    """Episode ``episode`` of a LeRobotDataset: actions, colour (and depth) frames decoded by LeRobot."""

    def __init__(self, repo_id: str, root: Path | None, episode: int, camera_key: str = "egocentric") -> None:
        from lerobot.datasets import LeRobotDataset  # imports torch: only for this source
        from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

        where = f"dataset '{repo_id}'" + (f" at {root}" if root else "")
        if root is not None and not (root / "meta" / "info.json").is_file():
            raise FileNotFoundError(f"{where}: {root / 'meta' / 'info.json'} is missing (no LeRobotDataset)")
        meta = LeRobotDatasetMetadata(repo_id, root=root)
        if not 0 <= episode < meta.total_episodes:
            raise ValueError(f"{where} has episodes 0…{meta.total_episodes - 1}, not --episode {episode}")
        image_key = f"observation.images.{camera_key}"
        if image_key not in meta.video_keys:
            raise ValueError(f"{where} has no colour video '{image_key}'; its videos are {meta.video_keys}")
        names = meta.features.get("action", {}).get("names")
        if tuple(names or ()) != ACTION_NAMES:
            raise ValueError(f"{where}: 'action' names are {names}, expected {list(ACTION_NAMES)}")
        depth_key = f"{image_key}_depth"
        self._keys = (image_key, depth_key if depth_key in meta.video_keys else None)
        self._dataset = LeRobotDataset(
            repo_id, root=root, episodes=[episode], return_uint8=True, depth_output_unit="m"
        )
        table = self._dataset.hf_dataset.with_format("numpy")
        order = np.argsort(np.asarray(table["frame_index"]))
        meta_dir = self._dataset.root / HANDSHADOW_META
        self._q_rad, self._gripper_rad = action_to_joints(
            np.asarray(table["action"], dtype=np.float64)[order], _dataset_units(meta_dir)
        )
        self._order = order
        n_frames = len(order)
        self._overlays = _load_trajectory_rows(meta_dir, episode, n_frames)
        camera_path = meta_dir / "camera.json"
        camera = load_camera_model(camera_path) if camera_path.is_file() else None
        name = f"{repo_id} episode {episode}"
        super().__init__(name, float(meta.fps), n_frames, camera, _board_pose(meta_dir))

    def __iter__(self) -> Iterator[PreviewFrame]:
        image_key, depth_key = self._keys
        overlays = self._overlays or {}
        valid = overlays.get("target_valid")
        for k, row in enumerate(self._order):
            item = self._dataset[int(row)]
            target = overlays.get("target_pose_base")
            yield PreviewFrame(
                index=k,
                t_s=k / self.fps,
                color_rgb=item[image_key].permute(1, 2, 0).numpy(),
                depth_m=item[depth_key][0].numpy() if depth_key else None,
                q_rad=self._q_rad[k],
                gripper_rad=float(self._gripper_rad[k]),
                uv_px=overlays["uv_px"][k] if "uv_px" in overlays else None,
                p_base_m=overlays["p_base_m"][k] if "p_base_m" in overlays else None,
                target_pose_base=None
                if target is None or (valid is not None and not valid[k])
                else target[k],
                T_base_cam=overlays["T_base_cam"][k] if "T_base_cam" in overlays else None,
            )


class BagSource(PreviewSource):
    """A RealSense ``.bag`` run through the converter's detection and retargeting (no dataset written)."""

    def __init__(self, bag: Path, config_path: Path | None = None, progress: bool = True) -> None:
        from lerobot_handshadow.convert.camera_pose.extrinsics import camera_to_base
        from lerobot_handshadow.convert.camera_pose.track import chordal_mean
        from lerobot_handshadow.convert.config import load_config
        from lerobot_handshadow.convert.pipeline import retarget_recording
        from lerobot_handshadow.convert.recording.sources import open_recording
        from lerobot_handshadow.robot.kinematics import load_chain
        from lerobot_handshadow.robot.so101 import BUILTIN_URDF

        config = load_config(config_path)
        self._recording = open_recording(bag, config.recording)
        try:
            self._fps = float(config.fps or self._recording.color_fps)
            chain = load_chain(config.urdf or BUILTIN_URDF)
            self._trajectory = retarget_recording(
                self._recording, config, self._fps, chain, progress=progress
            )
        except Exception:
            self._recording.close()
            raise
        self._moving = config.camera.mode == "marker"
        pose = camera_to_base(config.camera)
        if self._moving:  # the mean pose; each frame is drawn with its own (PreviewFrame.T_base_cam)
            valid = self._trajectory.camera_pose_valid
            pose = RigidTransform(
                chordal_mean(self._trajectory.T_base_cam[valid, :3, :3]),
                self._trajectory.T_base_cam[valid, :3, 3].mean(axis=0),
            )
        camera = CameraModel(self._recording.color_intrinsics, pose)
        board = config.camera.marker.T_base_board.matrix if self._moving else None
        super().__init__(Path(bag).name, self._fps, self._trajectory.n_frames, camera, board)

    def __iter__(self) -> Iterator[PreviewFrame]:
        traj = self._trajectory
        for frame in self._recording.iter_frames(fps=self._fps, with_depth=True, align=True):
            i = frame.index
            yield PreviewFrame(
                index=i,
                t_s=frame.t_s,
                color_rgb=frame.color_rgb,
                depth_m=frame.depth_m,
                q_rad=traj.q_rad[i],
                gripper_rad=float(traj.gripper_rad[i]),
                uv_px=traj.uv_px[i],
                p_base_m=traj.p_base_m[i],
                target_pose_base=traj.target_pose_base[i] if traj.target_valid[i] else None,
                T_base_cam=traj.T_base_cam[i] if self._moving else None,
            )

    def close(self) -> None:
        self._recording.close()
