"""Accuracy and smoothness with the project's metrics, beside the paper's tables (REFERENCE §1).

Two recordings, converted with the real MediaPipe model and the converter's default
configuration (``retarget_recording``: pass 1 + offline retargeting, no dataset):

* the rendered 10 s sample, whose ground truth (``.truth.npz``) gives the true landmarks, tool
  pose and joints: landmark pixel / 3-D errors, target-pose error, commanded end-effector error and
  joint error against the truth, besides the paper's metrics;
* the real hand video as a 640×480 RGB-D bag with constructed depth (``bench_common.video_bag``):
  the paper's metrics only (no truth).

Paper metrics (``quality.evaluate_episode``): detection and valid-target rates, IK position and
orientation error (FK of the per-frame IK solution against its target), RMS jerk per joint of the
per-frame IK solution (raw) and of the written actions (smoothed), end-effector jitter (mean
frame-to-frame change of the commanded pose) and joint saturation (within 0.05 rad of a limit).
Both ``num_hands`` settings of the detector are run. Prints markdown tables and writes
``outputs/bench/accuracy.json``.

    .venv/bin/python benchmarks/accuracy.py [--config FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
from pathlib import Path

import numpy as np
from bench_common import machine_info, machine_markdown, markdown_table, sample_bag, video_bag, write_json

from lerobot_handshadow.convert.config import ConvertConfig, load_config
from lerobot_handshadow.convert.pipeline import ConversionError, retarget_recording
from lerobot_handshadow.convert.quality import EpisodeQuality, evaluate_episode
from lerobot_handshadow.convert.recording.bag_reader import open_recording
from lerobot_handshadow.convert.retarget.trajectory import Trajectory
from lerobot_handshadow.convert.sample.builtin import SampleTruth, truth_path
from lerobot_handshadow.robot.kinematics import SerialChain, load_chain
from lerobot_handshadow.robot.so101 import MOTORS
from lerobot_handshadow.types import rotation_angle_rad

PAPER = {
    "detection rate": "62.8 % (347 frames); right hand 77.3 % (503)",
    "valid-target rate": "59.9 %",
    "IK pos. error mean (mm)": "36.4 (std 2.5, max 43.3)",
    "IK orient. error mean (deg)": "163.4 (std 5.6)",
    "EE jitter (mm / deg per frame)": "4.52 / 2.42 (raw 5.75 / 3.89)",
    "max saturation (%)": "4.7 (wrist flex, upper)",
}
PAPER_JERK = {"shoulder_pan": (10.4, 3.3), "shoulder_lift": (16.9, 6.5), "elbow_flex": (25.8, 9.5),
              "wrist_flex": (35.9, 13.6), "wrist_roll": (47.3, 20.4), "gripper": (66.2, 24.2)}
"""Paper: RMS jerk raw → smoothed (rad/s³) per joint."""


def convert(bag: Path, config: ConvertConfig) -> tuple[Trajectory, float]:
    with open_recording(bag) as rec:
        fps = config.fps or rec.color_fps
        return retarget_recording(rec, config, fps, load_chain(config.urdf) if config.urdf else load_chain(),
                                  progress=False), fps


def truth_errors(traj: Trajectory, truth: SampleTruth, chain: SerialChain) -> dict[str, float]:
    """Errors of the converted track against the sample's ground truth (frames are index-aligned)."""
    n = min(traj.n_frames, len(truth.t_s))
    det = traj.detected[:n]
    uv_err = np.linalg.norm(traj.uv_px[:n][det] - truth.uv_px[:n][det], axis=-1)
    p_err = np.linalg.norm(traj.p_cam_m[:n] - truth.p_cam_m[:n], axis=-1)
    p_err = p_err[np.isfinite(p_err)]
    tv = traj.target_valid[:n]
    T_t, T_true = traj.target_pose_base[:n][tv], truth.T_base_tool[:n][tv]
    keep = traj.keep[:n]
    T_cmd = chain.fk(traj.q_rad[:n][keep])
    T_true_k = truth.T_base_tool[:n][keep]
    q_err = np.abs(np.rad2deg(traj.q_rad[:n][keep] - truth.q_rad[:n][keep]))
    g_err = np.abs(np.rad2deg(traj.gripper_rad[:n][keep] - truth.gripper_rad[:n][keep]))

    def med(x: np.ndarray) -> float:
        return float(np.median(x)) if x.size else float("nan")

    return {
        "landmark pixel error median (px)": med(uv_err),
        "landmark 3-D error median (mm)": med(p_err * 1e3),
        "target position error median (mm)": med(
            np.linalg.norm(T_t[:, :3, 3] - T_true[:, :3, 3], axis=1) * 1e3),
        "target orientation error median (deg)": med(np.rad2deg(rotation_angle_rad(T_t[:, :3, :3],
                                                                                   T_true[:, :3, :3]))),
        "commanded EE position error median (mm)": med(
            np.linalg.norm(T_cmd[:, :3, 3] - T_true_k[:, :3, 3], axis=1) * 1e3),
        "commanded EE orientation error median (deg)": med(
            np.rad2deg(rotation_angle_rad(T_cmd[:, :3, :3], T_true_k[:, :3, :3]))),
        "arm joint error median (deg)": med(q_err),
        "gripper error median (deg)": med(g_err),
    }


def metric_rows(reports: list[EpisodeQuality]) -> list[tuple[str, list[str]]]:
    return [
        ("detection rate", [f"{r.detection_rate:.1%}" for r in reports]),
        ("valid-target rate", [f"{r.valid_target_rate:.1%}" for r in reports]),
        ("frames kept / total", [f"{r.frames_kept}/{r.frames_total}" for r in reports]),
        ("IK pos. error mean (mm)", [
            f"{r.ik_position_error_mm_mean:.2f} (max {r.ik_position_error_mm_max:.1f})" for r in reports]),
        ("IK orient. error mean (deg)", [f"{r.ik_orientation_error_deg_mean:.2f}" for r in reports]),
        ("EE jitter (mm / deg per frame)", [
            f"{r.ee_jitter_mm:.2f} / {r.ee_jitter_deg:.2f}" for r in reports]),
        ("max saturation (%)", [f"{max(r.saturation_pct.values()):.1f} "
                                f"({max(r.saturation_pct, key=r.saturation_pct.get)})" for r in reports]),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample-s", type=float, default=10.0, help="duration of the rendered sample")
    parser.add_argument("--config", type=Path, default=None,
                        help="a converter YAML to measure instead of the defaults")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    chain = load_chain()
    inputs = {"synthetic (GT)": sample_bag(args.sample_s), "real video": video_bag()}
    columns: list[str] = []
    reports: list[EpisodeQuality] = []
    truth_cols: dict[str, dict[str, float]] = {}
    out: dict[str, dict] = {}
    for hands in (2, 1):
        config = load_config(args.config)
        config.detector = dataclasses.replace(config.detector, num_hands=hands)
        for name, bag in inputs.items():
            column = f"{name}, num_hands={hands}"
            try:
                traj, fps = convert(bag, config)
            except ConversionError as err:
                logging.warning("%s: %s", column, err)
                continue
            report = evaluate_episode(traj, bag.name, fps, chain)
            columns.append(column)
            reports.append(report)
            out[column] = {"bag": str(bag), "quality": report.to_json()}
            if truth_path(bag).is_file():
                truth_cols[column] = truth_errors(traj, SampleTruth.load(truth_path(bag)), chain)
                out[column]["vs_truth"] = truth_cols[column]

    print(machine_markdown(machine_info()))
    print("\n### Paper metrics\n")
    rows = [[name, *values, PAPER.get(name, "")] for name, values in metric_rows(reports)]
    print(markdown_table(["metric", *columns, "paper"], rows))
    print("\n### RMS jerk per joint, raw IK → written actions (rad/s³)\n")
    jerk_rows = [[m, *[f"{r.rms_jerk_raw[m]:.1f} → {r.rms_jerk_smoothed[m]:.1f} "
                       f"({100 * (r.rms_jerk_smoothed[m] / r.rms_jerk_raw[m] - 1):+.0f} %)" for r in reports],
                  f"{PAPER_JERK[m][0]} → {PAPER_JERK[m][1]}"] for m in MOTORS]
    print(markdown_table(["joint", *columns, "paper"], jerk_rows))
    print("\n### Saturation per joint (% of kept frames within 0.05 rad of a limit)\n")
    print(markdown_table(["joint", *columns], [[m, *[f"{r.saturation_pct[m]:.1f}" for r in reports]]
                                                for m in MOTORS]))
    if truth_cols:
        print("\n### Against the synthetic ground truth\n")
        names = list(next(iter(truth_cols.values())))
        print(markdown_table(["error", *truth_cols], [[k, *[f"{v[k]:.2f}" for v in truth_cols.values()]]
                                                      for k in names]))
    print(f"\nwritten {write_json('accuracy', {'columns': out})}")


if __name__ == "__main__":
    main()
