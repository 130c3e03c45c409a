"""Joint-smoothing ablation: the paper's EMA over α_IK beside the converter's zero-lag default.

Pass 1 (MediaPipe detection + deprojection) runs once per recording; the offline retargeting is
then repeated with ``joint_smoothing`` = EMA for each α_IK in {0.3, 0.5, 0.7, 0.8, 0.9, 0.95, 1.0}
(α = 1 is no smoothing), and the zero-lag default (forward-backward Butterworth, 4 Hz). The joint
velocity and position limits stay on in every row, as in the converter. Per row:

* RMS jerk of the written actions (rad/s³), mean over the 5 arm joints and the gripper;
* end-effector jitter: mean frame-to-frame change of the commanded pose (mm, deg);
* lag of the written actions behind the per-frame IK solution (``filters.estimate_lag_frames``,
  ms at the recording's rate);
* on the synthetic sample: median commanded end-effector position error against the truth (mm).

Recordings: the rendered 10 s sample (ground truth) and the real hand video with constructed
depth. Prints markdown tables and writes ``outputs/bench/ema_ablation.json``.

    .venv/bin/python benchmarks/ema_ablation.py
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
from pathlib import Path

import numpy as np
from bench_common import machine_info, machine_markdown, markdown_table, sample_bag, video_bag, write_json

from lerobot_handshadow.convert.actions import retarget
from lerobot_handshadow.convert.camera_pose.extrinsics import camera_to_base
from lerobot_handshadow.convert.config import ConvertConfig
from lerobot_handshadow.convert.hands.mediapipe_detector import MediaPipeHandDetector
from lerobot_handshadow.convert.hands.tracking import HandSelector
from lerobot_handshadow.convert.observe import HandObservations, observe_hand
from lerobot_handshadow.convert.quality import evaluate_episode
from lerobot_handshadow.convert.recording.bag_reader import open_recording
from lerobot_handshadow.convert.retarget.filters import estimate_lag_frames
from lerobot_handshadow.convert.retarget.joint_smoothing import JointSmoothingConfig
from lerobot_handshadow.convert.sample.builtin import SampleTruth, truth_path
from lerobot_handshadow.robot.kinematics import load_chain

ALPHAS = (0.3, 0.5, 0.7, 0.8, 0.9, 0.95, 1.0)
PAPER = {0.3: "7.0 / 3.9 mm (lags)", 0.5: "12.9 / 4.5 mm / 2.3°", 1.0: "33.7 / 5.7 mm"}
"""Paper's ablation: mean RMS jerk (rad/s³) / EE jitter."""


def observe(bag: Path, config: ConvertConfig) -> tuple[HandObservations, float]:
    with open_recording(bag) as rec, MediaPipeHandDetector(config.detector) as detector:
        fps = config.fps or rec.color_fps
        return observe_hand(rec, detector, HandSelector(config.selection), config.deproject, fps, False), fps


def ablate(bag: Path, truth: SampleTruth | None) -> list[dict]:
    config = ConvertConfig()
    chain, cam_to_base = load_chain(), camera_to_base(config.camera)
    obs, fps = observe(bag, config)
    variants = [(f"EMA α={a:g}", JointSmoothingConfig(method="ema", ema_alpha=a)) for a in ALPHAS]
    variants.append(("zero-lag 4 Hz (default)", JointSmoothingConfig()))
    rows = []
    for name, smoothing in variants:
        cfg = dataclasses.replace(config, joint_smoothing=smoothing)
        traj = retarget(obs, cfg, chain, cam_to_base, fps)
        report = evaluate_episode(traj, bag.name, fps, chain)
        valid = traj.target_valid
        q6_raw = np.concatenate([traj.q_ik_rad, traj.gripper_raw_rad[:, None]], 1)
        raw = np.where(valid[:, None], q6_raw, np.nan)
        out = np.where(valid[:, None], np.concatenate([traj.q_rad, traj.gripper_rad[:, None]], 1), np.nan)
        row = {
            "variant": name,
            "alpha": smoothing.ema_alpha if smoothing.method == "ema" else None,
            "rms_jerk_mean": float(np.mean(list(report.rms_jerk_smoothed.values()))),
            "rms_jerk": report.rms_jerk_smoothed,
            "ee_jitter_mm": report.ee_jitter_mm,
            "ee_jitter_deg": report.ee_jitter_deg,
            "lag_ms": estimate_lag_frames(raw, out) * 1e3 / fps,
        }
        if truth is not None:
            n = min(traj.n_frames, len(truth.t_s))
            keep = traj.keep[:n]
            p_cmd = chain.fk(traj.q_rad[:n][keep])[:, :3, 3]
            row["ee_error_vs_truth_mm"] = float(np.median(
                np.linalg.norm(p_cmd - truth.T_base_tool[:n][keep][:, :3, 3], axis=1)) * 1e3)
        rows.append(row)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample-s", type=float, default=10.0)
    logging.basicConfig(level=logging.WARNING)
    args = parser.parse_args()
    results = {}
    print(machine_markdown(machine_info()))
    for name, bag in (("synthetic (GT)", sample_bag(args.sample_s)), ("real video", video_bag())):
        truth = SampleTruth.load(truth_path(bag)) if truth_path(bag).is_file() else None
        rows = ablate(bag, truth)
        results[name] = {"bag": str(bag), "rows": rows}
        header = ["joint smoothing", "RMS jerk mean (rad/s³)", "EE jitter mm / deg", "lag (ms)"]
        header += ["EE error vs truth (mm)"] if truth is not None else []
        table = []
        for r in rows:
            cells = [r["variant"], f"{r['rms_jerk_mean']:.1f}",
                     f"{r['ee_jitter_mm']:.2f} / {r['ee_jitter_deg']:.2f}", f"{r['lag_ms']:.0f}"]
            cells += [f"{r['ee_error_vs_truth_mm']:.1f}"] if truth is not None else []
            table.append([*cells, PAPER.get(r["alpha"], "") if r["alpha"] is not None else "—"])
        print(f"\n### {name}: {bag.name}\n")
        print(markdown_table([*header, "paper (jerk / jitter)"], table))
    print(f"\nwritten {write_json('ema_ablation', results)}")


if __name__ == "__main__":
    main()
