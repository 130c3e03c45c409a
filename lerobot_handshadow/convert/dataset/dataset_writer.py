"""LeRobotDataset output with the features lerobot-record writes for so101_follower (the final move:
:mod:`.dataset_root`)."""

from __future__ import annotations

import logging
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
