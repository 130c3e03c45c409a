"""LeRobotDataset output with the features lerobot-record writes for so101_follower, written atomically."""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import tempfile
import uuid
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from lerobot_handshadow.convert.dataset.output_config import OutputConfig
from lerobot_handshadow.robot.so101 import ACTION_NAMES

logger = logging.getLogger(__name__)

ROBOT_TYPE = "so_follower"
"""``robot_type`` that ``lerobot-record`` stores for ``--robot.type=so101_follower`` (``SOFollower.name``)."""
SIM_VIEW_KEY = "sim"
"""Camera name of the optional simulated view (``observation.images.sim``)."""
HANDSHADOW_META = Path("meta") / "handshadow"
"""Our extra files inside the dataset: quality report, plots, per-frame trajectories, config."""


def default_root(repo_id: str) -> Path:
    """Where LeRobot keeps dataset ``repo_id`` locally, ``$HF_LEROBOT_HOME/<repo_id>``
    (``lerobot.utils.constants.HF_LEROBOT_HOME``, which takes 2.6 s to import with torch)."""
    from huggingface_hub.constants import HF_HOME

    return Path(os.getenv("HF_LEROBOT_HOME", Path(HF_HOME) / "lerobot")).expanduser() / repo_id


class OutputError(RuntimeError):
    """The dataset root cannot be written (exists without --overwrite, not writable, ...)."""


def dataset_features(height: int, width: int, output: OutputConfig) -> dict[str, dict]:
    """Feature spec built the way lerobot-record builds it from the follower's hardware features."""
    from lerobot.utils.feature_utils import hw_to_dataset_features  # imports torch: only where needed

    joints: dict[str, type | tuple] = dict.fromkeys(ACTION_NAMES, float)
    cameras: dict[str, type | tuple] = {output.camera_key: (height, width, 3)}
    if output.depth_video:
        cameras[f"{output.camera_key}_depth"] = (height, width, 1)
    if output.sim_view:
        cameras[SIM_VIEW_KEY] = (output.sim_camera.height, output.sim_camera.width, 3)
    return {
        **hw_to_dataset_features(joints, "action"),
        **hw_to_dataset_features({**joints, **cameras}, "observation"),
    }


def check_root(root: Path, overwrite: bool) -> None:
    """Fail before any work if ``root`` cannot receive a dataset. Creates nothing."""
    if root.exists() and not root.is_dir():
        raise OutputError(f"{root} exists and is not a directory")
    if root.exists() and not overwrite:
        raise OutputError(
            f"{root} already exists; pass --overwrite to replace it (it is kept untouched otherwise)"
        )
    parent = root.parent
    ancestor = parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputError(
            f"cannot create the dataset's parent folder {parent}: {ancestor} is not a directory"
        )
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputError(f"cannot create the dataset in {parent}: {ancestor} is not writable")


@contextlib.contextmanager
def atomic_dataset_root(root: Path, overwrite: bool) -> Iterator[Path]:
    """Yield a fresh temporary path beside ``root``; on success move it to ``root``.

    On any exception (or Ctrl-C) the temporary folder (and any parent folder made for it) is
    deleted and an existing ``root`` is left exactly as it was. With ``overwrite`` an existing
    ``root`` is replaced only after the new dataset is complete.
    """
    check_root(root, overwrite)
    created = [folder for folder in (root.parent, *root.parent.parents) if not folder.exists()]
    root.parent.mkdir(parents=True, exist_ok=True)
    token = uuid.uuid4().hex[:8]
    staging = root.parent / f".{root.name}.partial-{token}"
    try:
        yield staging
        if not staging.is_dir():
            raise OutputError(f"no dataset was written to {staging}")
        old = root.parent / f".{root.name}.old-{token}"
        if root.exists():
            root.rename(old)
        staging.rename(root)
        shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        for folder in created:  # the parent folders this call made, innermost first, if still empty
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise


@contextlib.contextmanager
def scratch_folder(staging: Path) -> Iterator[Path]:
    """A fresh folder beside ``staging`` (same file system: finished videos are moved, not copied),
    removed on exit."""
    scratch = Path(tempfile.mkdtemp(prefix=f"{staging.name}.videos-", dir=staging.parent))
    try:
        yield scratch
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def camera_images(
    color_rgb: np.ndarray, depth_m: np.ndarray | None, output: OutputConfig, sim_rgb: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """One frame's video images by feature key. Depth is stored in millimetres (uint16, (H, W, 1)),
    LeRobot's depth unit."""
    images = {f"observation.images.{output.camera_key}": color_rgb}
    if output.depth_video:
        if depth_m is None:
            raise ValueError("depth video requested but the frame carries no aligned depth")
        images[f"observation.images.{output.camera_key}_depth"] = np.round(
            np.clip(depth_m, 0.0, 65.535) * 1000.0
        ).astype(np.uint16)[..., None]
    if output.sim_view:
        if sim_rgb is None:
            raise ValueError("a simulated view was requested but none was rendered")
        images[f"observation.images.{SIM_VIEW_KEY}"] = sim_rgb
    return images


class SimView:
    """Renders the SO-101 at each written action (kinematic pose, no physics) for ``sim_view``."""

    def __init__(self, output: OutputConfig, urdf: str | None) -> None:
        from lerobot_handshadow.robot.sim_scene import SimScene, SimSceneConfig

        self._camera = output.sim_camera
        self._scene = SimScene(SimSceneConfig(urdf_path=urdf))

    def render(self, q_rad: np.ndarray, gripper_rad: float) -> np.ndarray:
        self._scene.reset(q_rad, gripper_rad)
        return self._scene.render(self._camera)

    def close(self) -> None:
        self._scene.close()
