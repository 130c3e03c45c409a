"""Fast synthetic recordings with known ground truth, for end-to-end converter tests.

The scripted pick-and-place of the built-in sample (``sample_truth``: joint trajectory → FK →
the hand asking for that pose) is written as an SDK-layout bag without the slow ray-cast render:
the colour image is a plain backdrop and the landmarks come from a replay file holding what a
perfect detector would give: the true pixels and the true metric hand (MediaPipe's "world
landmarks": the camera-frame landmarks about their mean). The depth image is the table plane (base
z = 0) with a disc around each landmark at the depth of the skin over it (the joint's depth less
the skin depth the default lift's view model gives the true pose, ``lift.skin``): a hand over a
table, each landmark's pixel on its own skin.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lerobot_handshadow.camera.lens import pixel_rays
from lerobot_handshadow.convert.hands.replay_detector import save_detections
from lerobot_handshadow.convert.lift import LiftConfig
from lerobot_handshadow.convert.lift.skin import seen_skin_depth_m
from lerobot_handshadow.convert.sample.builtin import (
    SampleConfig,
    SampleTruth,
    sample_bag_writer,
    sample_truth,
)
from lerobot_handshadow.types import HandDetection

DISC_RADIUS_PX = 4.0
"""Radius of each landmark's depth disc (a finger is ~8 px wide at 0.5 m for a D435 at 640×480)."""


def skin_depth_m(p_cam_m: np.ndarray) -> np.ndarray:
    """(21,) depth (m, along the optical axis) of the skin the camera sees over each joint of the true
    hand ``p_cam_m`` (21, 3): the joint's less the default lift's view-model skin depth."""
    rays = p_cam_m / np.linalg.norm(p_cam_m, axis=1, keepdims=True)
    return p_cam_m[:, 2] - seen_skin_depth_m(p_cam_m[None], rays[None], LiftConfig())[0] * rays[:, 2]


def table_depth_m(config: SampleConfig, T_base_cam: np.ndarray) -> np.ndarray:
    """Depth (H, W) of the table plane z_base = 0 along the camera's optical axis; 0 where not seen."""
    intr = config.intrinsics
    v, u = np.mgrid[0 : intr.height, 0 : intr.width].astype(np.float64)
    rays = pixel_rays(intr, np.stack([u, v], axis=-1))
    down = rays @ T_base_cam[2, :3]
    with np.errstate(divide="ignore"):
        depth = np.where(down < 0.0, -T_base_cam[2, 3] / down, 0.0)
    return depth.astype(np.float32)


def hand_depth_m(table_m: np.ndarray, uv_px: np.ndarray, z_m: np.ndarray, radius_px: float) -> np.ndarray:
    """``table_m`` with a disc of depth ``z_m[j]`` around each landmark ``uv_px[j]``; where discs
    overlap, the landmark nearest in the image owns the pixel (each landmark's own pixel reads its
    own skin, at any resolution), and the hand wins over the table behind it."""
    depth = table_m.copy()
    h, w = depth.shape
    u0, v0 = np.maximum(np.floor(uv_px.min(axis=0) - radius_px).astype(int), 0)
    u1, v1 = np.ceil(uv_px.max(axis=0) + radius_px).astype(int) + 1
    u1, v1 = min(u1, w), min(v1, h)
    if u0 >= u1 or v0 >= v1:
        return depth
    v, u = np.mgrid[v0:v1, u0:u1]
    d2 = (u[None] - uv_px[:, 0, None, None]) ** 2 + (v[None] - uv_px[:, 1, None, None]) ** 2
    owner = np.where(d2 <= radius_px**2, d2, np.inf).argmin(axis=0)
    discs = np.where(np.take_along_axis(d2, owner[None], axis=0)[0] <= radius_px**2, z_m[owner], np.inf)
    window = depth[v0:v1, u0:u1]
    cover = np.isfinite(discs) & ((window == 0) | (discs < window))
    window[cover] = discs[cover]
    return depth


def perfect_detection(truth: SampleTruth, k: int) -> HandDetection:
    """Frame ``k``'s hand as a perfect detector gives it: the true pixels and, as MediaPipe's metric
    hand ("world landmarks"), the camera-frame landmarks about their mean."""
    world_m = truth.p_cam_m[k] - truth.p_cam_m[k].mean(axis=0)
    return HandDetection(
        uv_px=truth.uv_px[k], presence=np.ones(21), handedness="Right", score=1.0, p_world_m=world_m
    )


def write_ground_truth_recording(
    bag: Path, landmarks: Path, config: SampleConfig, drop_frames: tuple[int, ...] = ()
) -> SampleTruth:
    """Write ``bag`` and the replay file ``landmarks`` (true pixels) for the scripted motion.

    ``drop_frames``: frame indices whose landmarks are left out of the replay file (the hand is
    "lost" there), to exercise gap bridging and holding.
    """
    truth = sample_truth(config)
    intr = config.intrinsics
    table = table_depth_m(config, truth.T_base_cam)
    backdrop = np.full((intr.height, intr.width, 3), 120, dtype=np.uint8)
    backdrop[..., 0] = np.linspace(60, 200, intr.width, dtype=np.uint8)[None]
    detections: list[list[HandDetection]] = []
    with sample_bag_writer(bag, config) as writer:
        for k, t_s in enumerate(truth.t_s):
            skin_z_m = skin_depth_m(truth.p_cam_m[k])
            depth = hand_depth_m(table, truth.uv_px[k], skin_z_m, DISC_RADIUS_PX)
            writer.add_depth(float(t_s), np.rint(depth / config.depth_units_m).astype(np.uint16))
            writer.add_color(float(t_s), backdrop)
            detections.append([] if k in drop_frames else [perfect_detection(truth, k)])
    save_detections(landmarks, truth.t_s, detections)
    return truth
