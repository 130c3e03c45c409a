"""Round trip of the retargeting stages: robot trajectory → hand → camera pixels + depth → robot.

A scripted SO-101 pick-and-place (joint space, gripper opening and closing) gives the tool pose by
FK; ``synthetic_hand`` builds the hand that asks for it; the hand is seen by a virtual D435 colour
camera at the paper's stand pose (the ``paper_stand`` preset): landmarks are projected to pixels and
a depth image is rendered (the table plane with a small disc of each landmark's depth, nearest wins:
a landmark hidden behind another gets the occluder's depth, as on a real camera). Then the real
stages run: deprojection → camera→base → target pose → warm-started IK → gripper. The recovered
joints and gripper must match the script.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from lerobot_handshadow.camera.lens import pixel_rays, project_points
from lerobot_handshadow.convert.camera_pose.extrinsics import camera_to_base
from lerobot_handshadow.convert.depth.deproject import deproject_landmarks
from lerobot_handshadow.convert.retarget.gripper import GripperEstimator
from lerobot_handshadow.convert.retarget.hand_pose import gripper_target_from_landmarks
from lerobot_handshadow.convert.sample.synthetic_hand import SyntheticHandConfig, hand_landmarks_for_gripper
from lerobot_handshadow.robot.ik import solve_ik_trajectory
from lerobot_handshadow.robot.kinematics import load_chain
from lerobot_handshadow.robot.so101 import joints_to_action
from lerobot_handshadow.types import Intrinsics, RigidTransform

FPS = 30.0
INTR = Intrinsics(width=640, height=480, fx=615.0, fy=615.0, cx=320.0, cy=240.0)
CHAIN = load_chain()
CONFIG = SyntheticHandConfig()
# Ready → above the object → grasp → lift and carry → place → back (joint waypoints, rad), and the
# gripper angle at each waypoint (open 1.2 rad, closed at the lower clamp).
WAYPOINTS = np.array([
    [-0.41, -0.20, -0.26, 1.32, 0.00],
    [-0.48, 0.41, -0.66, 1.11, 0.30],
    [-0.46, 0.46, -0.41, 0.82, 0.30],
    [-0.32, 0.05, -0.38, 1.21, -0.20],
    [-0.08, -0.14, 0.32, 0.70, -0.40],
    [-0.41, -0.20, -0.26, 1.32, 0.00],
])
GRIPPER = np.array([1.2, 1.2, 0.087, 0.087, 1.2, 1.2])
USED_LANDMARKS = [0, 2, 3, 4, 5, 7, 8, 17]
"""What target pose and gripper angle read: wrist, thumb MCP/IP/tip, index MCP/DIP/tip, little MCP."""


def _pick_and_place(frames_per_segment: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """Smooth (smoothstep-blended) joint trajectory (T, 5) and gripper angles (T,)."""
    s = np.linspace(0.0, 1.0, frames_per_segment, endpoint=False)
    blend = (3 * s**2 - 2 * s**3)[:, None]
    q = [a + blend * (b - a) for a, b in itertools.pairwise(WAYPOINTS)]
    g = [a + blend[:, 0] * (b - a) for a, b in itertools.pairwise(GRIPPER)]
    return np.concatenate([*q, WAYPOINTS[-1:]]), np.concatenate([*g, GRIPPER[-1:]])


def _table_depth(cam_to_base: RigidTransform) -> np.ndarray:
    """Depth (H, W, m) of the table plane z = 0 seen by the camera."""
    v, u = np.mgrid[0 : INTR.height, 0 : INTR.width]
    xy = pixel_rays(INTR, np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64))[:, :2]
    rays_base = np.concatenate([xy, np.ones((len(xy), 1))], axis=1) @ cam_to_base.R.T
    depth = -cam_to_base.t_m[2] / rays_base[:, 2]  # z_cam of the ray's hit with the table
    return np.where(depth > 0, depth, 0.0).reshape(INTR.height, INTR.width)


def _render(
    p_cam_m: np.ndarray, table: np.ndarray, radius_m: float = 0.003, margin_px: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of the landmarks and a depth image: a disc of each landmark's depth (radius ``radius_m``
    plus ``margin_px``, so that a detector error of that size still lands on the landmark's own
    surface) over the table, nearest wins."""
    uv = project_points(INTR, p_cam_m)
    centre = np.rint(uv).astype(int)
    r_px = radius_m * INTR.fx / p_cam_m[:, 2] + margin_px
    reach = int(np.ceil(r_px.max()))
    dv, du = (g.ravel() for g in np.mgrid[-reach : reach + 1, -reach : reach + 1])
    rows, cols = centre[:, 1:] + dv, centre[:, :1] + du
    keep = ((du**2 + dv**2)[None, :] <= (r_px**2)[:, None]) & (rows >= 0) & (rows < INTR.height)
    keep &= (cols >= 0) & (cols < INTR.width)
    depth = table.copy()
    np.minimum.at(depth, (rows[keep], cols[keep]), np.broadcast_to(p_cam_m[:, 2:], rows.shape)[keep])
    return uv, depth


def _run(px_noise: float = 0.0, depth_noise: float = 0.0, seed: int = 0) -> dict[str, np.ndarray]:
    """The scripted motion through the stages; per-frame errors against the script."""
    rng = np.random.default_rng(seed)
    q_true, g_true = _pick_and_place()
    T_true = CHAIN.fk(q_true)
    cam_to_base = camera_to_base()
    base_to_cam = cam_to_base.inverse()
    table = _table_depth(cam_to_base)
    targets = np.tile(np.eye(4), (len(q_true), 1, 1))
    found = np.zeros(len(q_true), dtype=bool)
    gripper = GripperEstimator(CONFIG.gripper)
    g_est = np.zeros(len(q_true))
    occluded = np.zeros(len(q_true), dtype=bool)
    for t in range(len(q_true)):
        p_cam_true = base_to_cam.apply(hand_landmarks_for_gripper(T_true[t], g_true[t], CONFIG))
        assert (p_cam_true[:, 2] > 0.2).all()
        uv, depth = _render(p_cam_true, table, margin_px=2.0 * px_noise)
        seen = deproject_landmarks(uv, depth, INTR).p_cam_m
        occluded[t] = (np.abs(seen - p_cam_true)[USED_LANDMARKS] > 1e-3).any()  # read another surface
        assert (uv >= 0).all() and (uv[:, 0] < INTR.width).all() and (uv[:, 1] < INTR.height).all()
        uv = uv + rng.normal(0.0, px_noise, uv.shape)
        depth = depth * (1.0 + rng.normal(0.0, depth_noise, depth.shape))
        hand = deproject_landmarks(uv, depth, INTR)
        p_base = cam_to_base.apply(hand.p_cam_m)
        target = gripper_target_from_landmarks(p_base, hand.valid, CONFIG.hand_pose)
        if hand.accepted and target is not None:
            targets[t], found[t] = target.T_base_tool, True
        g_est[t] = gripper.update(p_base, hand.valid).angle_rad
    ik = solve_ik_trajectory(CHAIN, targets, found, WAYPOINTS[0])
    T_ik = CHAIN.fk(np.where(found[:, None], ik.q_rad, 0.0))
    return {
        "found": found,
        "occluded": occluded,
        "joint_err_deg": np.degrees(np.abs(ik.q_rad - q_true)),
        "target_err_mm": 1e3 * np.linalg.norm(targets[:, :3, 3] - T_true[:, :3, 3], axis=1),
        "fk_vs_target_mm": 1e3 * ik.position_error_m,
        "fk_vs_truth_mm": 1e3 * np.linalg.norm(T_ik[:, :3, 3] - T_true[:, :3, 3], axis=1),
        "orientation_err_deg": np.degrees(np.arccos(np.clip(
            (np.einsum("tij,tij->t", T_ik[:, :3, :3], T_true[:, :3, :3]) - 1) / 2, -1, 1))),
        "gripper_err_units": np.abs(joints_to_action(q_true, g_est) - joints_to_action(q_true, g_true))[:, 5],
        "reachable": ik.reachable,
    }


def test_noise_free_round_trip_recovers_the_script() -> None:
    """Bounds ~2x the values measured on this deterministic script (121 frames): medians joint
    0.014°, FK vs target 0.0057 mm, FK vs truth 0.018 mm, orientation 0.017°, gripper 3e-14 units;
    on the 87 frames that see every landmark they read (72 %): max joint 0.24°, FK vs truth 0.087
    mm, gripper 8e-14. The 34 occluded frames read the occluder's depth (a real camera's failure
    too; this is the paper's per-landmark deprojection, which the lift stage's fit corrects): median
    worst joint 4.0°, FK vs truth 2.6 mm; 23 of them are off by > 1°, 13 by > 5 mm (up to 127°,
    76 mm: a hidden little-finger knuckle turns the jaw axis): bounded by count."""
    r = _run()
    assert r["found"].all() and r["reachable"].all()
    assert np.median(r["joint_err_deg"]) < 0.02
    assert np.median(r["fk_vs_target_mm"]) < 0.03
    assert np.median(r["fk_vs_truth_mm"]) < 0.04
    assert np.median(r["orientation_err_deg"]) < 0.03
    assert np.median(r["gripper_err_units"]) < 1e-6
    seen = ~r["occluded"]
    assert seen.mean() > 0.65
    assert r["joint_err_deg"][seen].max() < 0.5
    assert r["fk_vs_truth_mm"][seen].max() < 0.2
    assert r["gripper_err_units"][seen].max() < 1e-6
    worst_occluded = r["joint_err_deg"][~seen].max(axis=1)
    assert np.median(worst_occluded) < 8.0 and np.median(r["fk_vs_truth_mm"][~seen]) < 5.0
    assert (worst_occluded > 1.0).sum() <= 27 and (r["fk_vs_truth_mm"][~seen] > 5.0).sum() <= 17


@pytest.mark.parametrize("px_noise", [1.0, 3.0])
def test_noisy_round_trip_degrades_gracefully(px_noise: float) -> None:
    """1–3 px landmark noise and 1 % depth noise (seed 0). Measured at 1 px / 3 px: median FK vs
    truth 1.26 / 3.52 mm, orientation 1.75 / 5.74°, gripper 0.72 / 1.99 units; every frame found.
    Bounds ~2x those."""
    bounds = {1.0: (2.5, 3.5, 1.4), 3.0: (7.0, 11.0, 4.0)}[px_noise]
    r = _run(px_noise=px_noise, depth_noise=0.01)
    assert r["found"].mean() > 0.95
    ok = r["found"]
    assert np.median(r["fk_vs_truth_mm"][ok]) < bounds[0]
    assert np.median(r["orientation_err_deg"][ok]) < bounds[1]
    assert np.median(r["gripper_err_units"]) < bounds[2]
