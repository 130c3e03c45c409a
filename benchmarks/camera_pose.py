"""Camera pose from the printed marker: per-frame accuracy with a head-worn camera, what it does to
the commanded joints, static calibration, and the printed page through a real lens.

Inputs (rendered once into ``outputs/bench/``, ≈ 4 min each): the built-in sample's task (5 s,
30 fps, 640×480) with the ChArUco board on the table, seen from a camera behind the arm
(``HEAD_CAMERA``), once still and once moving like a head (``HeadMotionConfig``: ±15° yaw at
0.6 Hz, ±10° pitch at 0.8 Hz, ±5 cm per axis at 0.5/0.7/0.9 Hz).

Tables:

1. per-frame ``T_base_cam`` error against the renderer's pose: the board's raw per-frame poses
   (colour only, and refined with depth) and the filtered track the converter uses;
2. commanded joints against the script's, with the hand landmarks from a replay of the true
   pixels (so that only the camera pose differs; depth and everything after it are the
   converter's): still camera with its true fixed pose, moving camera with ``camera.mode:
   marker``, moving camera with one fixed pose (the mean), i.e. the error head motion causes;
3. static calibration (``calibrate_recording``) of the still recording against the renderer;
4. frames where the hand hides part of the board (fewer corners) vs the others;
5. the print command's page rendered through a distorting lens (blur, noise) at 0.3–1 m.

    .venv/bin/python benchmarks/camera_pose.py
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import cv2
import numpy as np
from bench_common import machine_info, machine_markdown, markdown_table, rendered_bag, write_json

from lerobot_handshadow.calibrate.static import calibrate_recording
from lerobot_handshadow.convert.actions import retarget
from lerobot_handshadow.convert.camera_pose.extrinsics import CameraPoseConfig
from lerobot_handshadow.convert.camera_pose.marker import (
    M_PER_INCH,
    BoardEstimator,
    MarkerConfig,
    board_page,
    page_pattern_origin_px,
)
from lerobot_handshadow.convert.camera_pose.track import observe_camera_poses
from lerobot_handshadow.convert.config import ConvertConfig
from lerobot_handshadow.convert.hands.replay_detector import ReplayDetector, save_detections
from lerobot_handshadow.convert.hands.tracking import HandSelector
from lerobot_handshadow.convert.observe import observe_hand
from lerobot_handshadow.convert.pipeline import camera_poses
from lerobot_handshadow.convert.recording.bag_reader import open_recording
from lerobot_handshadow.convert.retarget.camera_motion import CameraPoseTrack, filter_camera_poses
from lerobot_handshadow.convert.sample.builtin import (
    HeadMotionConfig,
    SampleConfig,
    SampleTruth,
    truth_path,
)
from lerobot_handshadow.convert.sample.printed_view import PrintViewConfig, render_print
from lerobot_handshadow.robot.kinematics import load_chain
from lerobot_handshadow.robot.so101 import MOTORS
from lerobot_handshadow.types import HandDetection, Intrinsics, RigidTransform, rotation_angle_rad

logger = logging.getLogger(__name__)

HEAD_CAMERA = CameraPoseConfig(preset=None, position_m=(-0.05, 0.15, 0.60), look_at_m=(0.36, 0.15, 0.04))
"""Mean pose: 5 cm behind and 60 cm above the base, looking at the workspace (board ≈ 0.8 m away)."""
LENS = Intrinsics(640, 480, 615.0, 615.0, 319.5, 239.5, "brown_conrady", (0.1, -0.25, 0.001, -0.0005, 0.1))


def recording(name: str, moving: bool) -> tuple[Path, SampleTruth]:
    config = SampleConfig(
        camera=HEAD_CAMERA, marker=MarkerConfig(), head_motion=HeadMotionConfig() if moving else None
    )
    path = rendered_bag(f"camera_{name}_5s", config)
    return path, SampleTruth.load(truth_path(path))


def pose_errors(T: np.ndarray, T_true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (mm) and orientation (deg) errors of (N, 4, 4) poses."""
    return (
        np.linalg.norm(T[:, :3, 3] - T_true[:, :3, 3], axis=1) * 1e3,
        np.degrees(rotation_angle_rad(T[:, :3, :3], T_true[:, :3, :3])),
    )


def stats_row(label: str, frames: str, dt: np.ndarray, dr: np.ndarray) -> list[str]:
    return [
        label,
        frames,
        f"{np.median(dt):.2f}",
        f"{np.percentile(dt, 95):.2f}",
        f"{dt.max():.2f}",
        f"{np.median(dr):.3f}",
        f"{np.percentile(dr, 95):.3f}",
        f"{dr.max():.3f}",
    ]


def truth_landmarks(bag: Path, truth: SampleTruth) -> Path:
    """A replay file of the true pixel landmarks (every frame, the hand as MediaPipe would label it)."""
    path = bag.with_suffix(".landmarks.npz")
    hands = [[HandDetection(uv, np.ones(21), "Right", 1.0)] for uv in truth.uv_px]
    save_detections(path, truth.t_s, hands)
    return path


def retargeted(bag: Path, truth: SampleTruth) -> dict[str, object]:
    """Trajectories of one recording, pass 1 once (true pixels, the recording's depth), retargeted
    with: the renderer's per-frame camera poses, ``camera.mode: marker``'s track, one fixed pose (the
    mean)."""
    config = ConvertConfig()
    marker_config = dataclasses.replace(config, camera=dataclasses.replace(HEAD_CAMERA, mode="marker"))
    chain = load_chain()
    with open_recording(bag) as rec:
        fps = rec.color_fps
        detector = ReplayDetector(truth_landmarks(bag, truth))
        obs = observe_hand(
            rec,
            detector,
            HandSelector(config.selection),
            config.deproject,
            fps,
            progress=False,
            config=config.observe,
            lift=config.lift,
        )
        marker_track = camera_poses(rec, marker_config, fps, progress=False)
    n = len(truth.t_s)
    true_track = CameraPoseTrack(truth.T_base_cam_frames, np.ones(n, bool), np.zeros(n, bool))
    fixed = RigidTransform(truth.T_base_cam[:3, :3], truth.T_base_cam[:3, 3])
    return {
        label: retarget(obs, config, chain, camera, fps)
        for label, camera in (("true poses", true_track), ("marker", marker_track), ("fixed", fixed))
    }


def joint_rows(label: str, traj, reference_q: np.ndarray, reference_ee: np.ndarray, chain) -> list[str]:
    """Per-joint mean |Δq| (deg) and the commanded end-effector's mean distance (mm) to a reference."""
    q = np.concatenate([traj.q_rad, traj.gripper_rad[:, None]], axis=1)
    err = np.degrees(np.abs(q - reference_q)).mean(axis=0)
    ee_mm = np.linalg.norm(chain.fk(traj.q_rad)[:, :3, 3] - reference_ee, axis=1).mean() * 1e3
    return [label, *(f"{e:.2f}" for e in err), f"{err[:5].mean():.2f}", f"{ee_mm:.1f}"]


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(message)s")
    info = machine_info()
    results: dict[str, object] = {}
    head_bag, head = recording("head", moving=True)
    still_bag, still = recording("still", moving=False)

    # 1. Per-frame pose.
    rows = []
    with open_recording(head_bag) as rec:
        for label, marker in (
            ("raw, colour only", MarkerConfig(use_depth=False)),
            ("raw, colour + depth", MarkerConfig()),
        ):
            obs = observe_camera_poses(rec, marker, rec.color_fps, progress=False)
            f = obs.found
            dt, dr = pose_errors(obs.T_base_cam[f], head.T_base_cam_frames[f])
            rows.append(stats_row(label, f"{f.sum()}/{len(f)}", dt, dr))
            results[label] = {
                "found": int(f.sum()),
                "median_mm": float(np.median(dt)),
                "median_deg": float(np.median(dr)),
            }
        config = ConvertConfig()
        track = filter_camera_poses(obs, config.gaps.bridging, config.camera_motion)
    v = track.valid
    dt, dr = pose_errors(track.T_base_cam[v], head.T_base_cam_frames[v])
    rows.append(
        stats_row("filtered track (converter)", f"{v.sum()}/{len(v)} ({track.bridged.sum()} bridged)", dt, dr)
    )
    results["filtered"] = {
        "valid": int(v.sum()),
        "median_mm": float(np.median(dt)),
        "median_deg": float(np.median(dr)),
    }
    header = [
        "T_base_cam per frame, head motion",
        "frames",
        "median mm",
        "p95 mm",
        "max mm",
        "median °",
        "p95 °",
        "max °",
    ]
    print("\n" + markdown_table(header, rows))

    # 4. Partly hidden board (from the same raw colour + depth run).
    full = obs.n_corners == obs.n_corners.max()
    rows = []
    for label, sel in (
        ("all 24 corners", obs.found & full),
        ("12–23 corners", obs.found & ~full & (obs.n_corners >= 12)),
        ("6–11 corners", obs.found & (obs.n_corners < 12)),
    ):
        if sel.any():
            dt, dr = pose_errors(obs.T_base_cam[sel], head.T_base_cam_frames[sel])
            rows.append(stats_row(label, str(int(sel.sum())), dt, dr))
    print("\n" + markdown_table(["board seen (hand, image edge)", "frames", *header[2:]], rows))

    # 2. Commanded joints.
    chain = load_chain()
    head_runs, still_runs = retargeted(head_bag, head), retargeted(still_bag, still)
    joint_header = ["commanded joints", *MOTORS, "arm mean °", "EE mm"]

    def q6(traj) -> np.ndarray:
        return np.concatenate([traj.q_rad, traj.gripper_rad[:, None]], axis=1)

    rows = []
    for label, truth, traj in (
        ("still camera (true pose) vs script", still, still_runs["true poses"]),
        ("head motion, marker vs script", head, head_runs["marker"]),
        ("head motion, fixed mean pose vs script", head, head_runs["fixed"]),
    ):
        q_true = np.concatenate([truth.q_rad, truth.gripper_rad[:, None]], axis=1)
        rows.append(joint_rows(label, traj, q_true, truth.T_base_tool[:, :3, 3], chain))
    reference = head_runs["true poses"]
    for label in ("marker", "fixed"):
        rows.append(
            joint_rows(
                f"head motion, {label} vs the renderer's per-frame poses",
                head_runs[label],
                q6(reference),
                chain.fk(reference.q_rad)[:, :3, 3],
                chain,
            )
        )
    results["joints"] = rows
    print("\n" + markdown_table(joint_header, rows))
    print(
        "(mean over all frames; hand from the true pixels, depth from the recording. 'vs the renderer's "
        "per-frame poses': the same observations retargeted with the true camera poses, so only the camera "
        "pose differs)"
    )

    # 3. Static calibration.
    mean, frames, total = calibrate_recording(still_bag, MarkerConfig(), progress=False)
    dt, dr = pose_errors(mean.T_base_cam.matrix[None], still.T_base_cam[None])
    print(
        "\n"
        + markdown_table(
            [
                "static calibration (still recording)",
                "frames with the board",
                "error mm",
                "error °",
                "spread mm RMS",
                "spread ° RMS",
            ],
            [
                [
                    "calibrate --bag",
                    f"{frames}/{total} ({int(mean.inliers.sum())} in the mean)",
                    f"{dt[0]:.2f}",
                    f"{dr[0]:.3f}",
                    f"{mean.spread_mm:.2f}",
                    f"{mean.spread_deg:.3f}",
                ]
            ],
        )
    )
    results["static"] = {
        "error_mm": float(dt[0]),
        "error_deg": float(dr[0]),
        "spread_mm": mean.spread_mm,
        "spread_deg": mean.spread_deg,
    }

    # 5. The printed page through a lens.
    config = MarkerConfig()
    page, dpi = board_page(config, 150.0)
    px_per_m = dpi / M_PER_INCH
    T_print_board = np.eye(4)
    T_print_board[:2, 3] = np.asarray(page_pattern_origin_px(config, page, dpi)) / px_per_m
    rows = []
    for distance in (0.3, 0.5, 0.7, 1.0):
        R = (
            cv2.Rodrigues(np.array([-np.radians(35.0), 0.0, 0.0]))[0]
            @ cv2.Rodrigues(np.array([0, 0, np.radians(10.0)]))[0]
        )
        centre = np.array([page.shape[1] / 2, page.shape[0] / 2, 0.0]) / px_per_m
        T_cam_print = RigidTransform(R, np.array([0.02, 0.01, distance]) - R @ centre)
        image, depth = render_print(page, px_per_m, T_cam_print, LENS, PrintViewConfig(seed=3))
        T_true = T_cam_print.matrix @ T_print_board
        estimator = BoardEstimator(config, LENS)
        detection = estimator.detect(image)
        if detection is None:
            rows.append([f"{distance} m", "0", "–", "–", "–", "–"])
            continue
        cells = [f"{distance} m", str(len(detection.ids))]
        for sampler in (None, estimator.depth_sampler(depth)):
            pose = estimator.estimate(detection, sampler)
            dt, dr = pose_errors(pose.T_cam_board.matrix[None], T_true[None])
            cells.append(f"{dt[0]:.2f} mm / {dr[0]:.3f}°")
        scale = np.linalg.norm(pose.T_cam_board.t_m) / np.linalg.norm(T_true[:3, 3]) - 1.0
        cells.append(f"{scale * 100:+.3f} %")
        rows.append(cells)
    print(
        "\n"
        + markdown_table(
            [
                "printed page, 35° tilt, Brown-Conrady lens, blur 0.8 px, noise 2",
                "corners",
                "colour only",
                "colour + depth",
                "distance error",
            ],
            rows,
        )
    )
    print("\n" + machine_markdown(info))
    write_json("camera_pose", results)


if __name__ == "__main__":
    main()
