"""Hand lifting, old (``lift.method: depth``, the paper's per-landmark deprojection) against new
(``fit``: MediaPipe's metric hand placed by depth), on this machine, same commands.

1. **Lifting alone** on the rendered sample (ground truth): the true pixels (and, second, MediaPipe's
   pixels) with the rendered depth; the shape for ``fit`` is MediaPipe's world landmarks of the same
   frame. 3-D landmark error (median, mm) per landmark group.
2. **End to end** with the real MediaPipe model (``retarget_recording``, default configuration; old =
   ``lift.method: depth`` + ``hand_pose.degenerate_fallback: none``): commanded arm joints, tool point
   and tool orientation against the truth (median over the kept frames).
   2b: the same with MediaPipe's pixels or shape replaced by the truth (landmark files), to tell
   the fit's own error from the detector's. 2c: ``hand_pose.thumb_base`` ``mcp`` (the paper) against
   ``cmc`` (default), each on a sample posed by it.
3. **Real hand video** with constant-plane depth (``bench_common.video_bag``): valid-target rate,
   frames by reason, target paths, bone-length CV, the target approach's change per frame (also
   with the paper's thumb direction).
4. **Cost** of the lift stage's own work: the bone samples' depth and the fit (CPU ms/frame in
   batches of ``ObserveConfig.align_batch_frames``).

    .venv/bin/python benchmarks/lifting.py [--sample-s 10] [--hard | --hard-only]

``--hard`` adds rendered cases (distance, palm / back / side to the camera, the thumb behind the
index, fingers at the camera, both camera presets; the block is held mid-way, covering fingers),
each a short rendered recording with its truth.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import logging
import time
from pathlib import Path

import numpy as np
from bench_common import (
    BENCH_DIR,
    machine_info,
    machine_markdown,
    markdown_table,
    rendered_bag,
    sample_bag,
    video_bag,
    write_json,
)

from lerobot_handshadow.convert.camera_pose.extrinsics import CameraPoseConfig, camera_to_base
from lerobot_handshadow.convert.config import ConvertConfig
from lerobot_handshadow.convert.depth.deproject import DeprojectConfig, deproject_landmarks, sample_depth
from lerobot_handshadow.convert.hands.mediapipe_detector import MediaPipeDetectorConfig, MediaPipeHandDetector
from lerobot_handshadow.convert.hands.replay_detector import ReplayDetector, save_detections
from lerobot_handshadow.convert.lift import LiftConfig, fit_hands
from lerobot_handshadow.convert.lift.bones import bone_sample_pixels
from lerobot_handshadow.convert.lift.hands import bone_depths
from lerobot_handshadow.convert.lift.skin import seen_skin_depth_m
from lerobot_handshadow.convert.pipeline import ConversionError, retarget_recording
from lerobot_handshadow.convert.quality import evaluate_episode
from lerobot_handshadow.convert.recording.bag_reader import open_recording
from lerobot_handshadow.convert.retarget.hand_pose import HandPoseConfig
from lerobot_handshadow.convert.retarget.trajectory import FRAME_REASONS, Trajectory
from lerobot_handshadow.convert.sample.builtin import (
    DEFAULT_WAYPOINTS,
    SampleConfig,
    SampleTruth,
    Waypoint,
    truth_path,
)
from lerobot_handshadow.convert.sample.synthetic_hand import SyntheticHandConfig
from lerobot_handshadow.robot.kinematics import load_chain
from lerobot_handshadow.robot.so101 import MOTORS
from lerobot_handshadow.types import HandDetection, rotation_angle_rad

GROUPS = {
    "wrist": [0], "thumb CMC": [1], "thumb MCP": [2], "thumb IP": [3], "index MCP": [5],
    "MCPs (5,9,13,17)": [5, 9, 13, 17], "PIPs (6,10,14,18)": [6, 10, 14, 18],
    "DIPs (7,11,15,19)": [7, 11, 15, 19],
    "thumb tip": [4], "index tip": [8], "other tips": [12, 16, 20], "all": list(range(21)),
}
"""Landmark groups of the lifting tables: every landmark is in one besides "all" (the index MCP
and tip are also shown alone, as the hand → gripper map reads them)."""


def old_config() -> ConvertConfig:
    config = ConvertConfig()
    config.lift = LiftConfig(method="depth")
    config.hand_pose = dataclasses.replace(config.hand_pose, degenerate_fallback="none")
    return config


def new_config() -> ConvertConfig:
    return ConvertConfig()


BONE_LIFT = LiftConfig(bone_samples=3)
"""The default lift with depth sampled along the bones (``lift.bone_samples``, off by default)."""


def bone_samples_config() -> ConvertConfig:
    config = new_config()
    config.lift = BONE_LIFT
    return config


def paper_thumb_config() -> ConvertConfig:
    """The default with the paper's thumb direction (MCP → tip)."""
    config = new_config()
    config.hand_pose = dataclasses.replace(config.hand_pose, thumb_base="mcp")
    return config


@functools.cache
def detections(bag: Path) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], object]:
    """MediaPipe (one hand, VIDEO mode) on every frame: pixels (T, 21, 2), world landmarks (T, 21, 3)
    (NaN where none), the colour-aligned depth images and the colour intrinsics. Run once per bag:
    lifting alone, the error sources and the cost all read the same detections (not modified)."""
    uv, world, depth = [], [], []
    with open_recording(bag) as rec, MediaPipeHandDetector(MediaPipeDetectorConfig(num_hands=1)) as det:
        intr = rec.color_intrinsics
        for frame in rec.iter_frames(with_depth=True, align=True):
            hands = det.detect(frame.color_rgb, frame.t_s)
            uv.append(hands[0].uv_px if hands else np.full((21, 2), np.nan))
            world.append(hands[0].p_world_m if hands else np.full((21, 3), np.nan))
            depth.append(frame.depth_m)
    return np.array(uv), np.array(world), depth, intr


def _angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) angles (°) between the unit rows of ``a`` and ``b`` (N, 3)."""
    return np.rad2deg(np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0)))


def group_stats(values: np.ndarray) -> dict[str, str]:
    """Median / p90 of per-landmark ``values`` (N, 21) over each of :data:`GROUPS` (NaN left out)."""
    out = {}
    for name, idx in GROUPS.items():
        e = values[:, idx]
        e = e[np.isfinite(e)]
        out[name] = f"{np.median(e):.1f} / {np.percentile(e, 90):.1f}" if e.size else "—"
    return out


def lift_errors(p_est: np.ndarray, p_true: np.ndarray) -> dict[str, str]:
    err = np.linalg.norm(p_est - p_true, axis=2) * 1e3
    return {**group_stats(err), "landmarks lifted": f"{np.isfinite(err).mean():.1%}"}


def lifting_alone(bag: Path, truth: SampleTruth) -> dict[str, dict[str, str]]:
    uv_mp, world, depth, intr = detections(bag)
    n = min(len(uv_mp), len(truth.t_s))
    found = np.isfinite(world[:n]).all(axis=(1, 2))
    deproject, lift, one_px = DeprojectConfig(), LiftConfig(), DeprojectConfig(window_px=1)
    cols = {}
    for label, uv in (("true pixels", truth.uv_px[:n]), ("MediaPipe pixels", uv_mp[:n])):
        old = np.full((n, 21, 3), np.nan)
        z = np.full((n, 21), np.nan)
        for t in np.flatnonzero(found):
            old[t] = deproject_landmarks(uv[t], depth[t], intr, deproject).p_cam_m
            z[t] = sample_depth(uv[t], depth[t], deproject)
        px = bone_sample_pixels(uv, BONE_LIFT.bone_samples)
        bones = np.stack([sample_depth(px[t], depth[t], one_px) for t in np.flatnonzero(found)])
        p_true = truth.p_cam_m[:n][found]
        cols[f"old, {label}"] = lift_errors(old[found], p_true)
        fitted = fit_hands(uv[found], world[:n][found], z[found], intr, lift).p_cam_m
        cols[f"new, {label}"] = lift_errors(fitted, p_true)
        cols[f"new + bone samples, {label}"] = lift_errors(
            fit_hands(uv[found], world[:n][found], z[found], intr, BONE_LIFT, bones).p_cam_m, p_true)
        if label == "true pixels":
            shape = perturbed_true_shape(p_true, np.random.default_rng(0))
            fitted = fit_hands(uv[found], shape, z[found], intr, lift).p_cam_m
            cols["new, true pixels, true shape ± 3 mm"] = lift_errors(fitted, p_true)
    return cols


def skin_depths(bag: Path, truth: SampleTruth) -> dict[str, dict[str, str]]:
    """How far each landmark group's joint centre lies behind the surface the camera sees at its true
    pixel (true depth − measured depth, 5×5 window median; median / p90, mm), beside the
    view-independent skin offset (``lift.surface_offset_m``) and the skin depth the default
    ``skin_model: view`` gives the true pose (``lift.skin``, along the optical axis)."""
    _, world, depth, _ = detections(bag)
    n = min(len(world), len(truth.t_s))
    found = np.flatnonzero(np.isfinite(world[:n]).all(axis=(1, 2)))
    z = np.stack([sample_depth(truth.uv_px[t], depth[t], DeprojectConfig()) for t in found])
    behind = group_stats((truth.p_cam_m[found][..., 2] - z) * 1e3)
    offset = np.asarray(LiftConfig().surface_offset_m) * 1e3
    p_true = truth.p_cam_m[found]
    rays = p_true / np.linalg.norm(p_true, axis=2, keepdims=True)
    view = group_stats(seen_skin_depth_m(p_true, rays, LiftConfig()) * rays[..., 2] * 1e3)
    return {name: {"joint behind the seen surface (mm)": behind[name],
                   "offset (mm)": f"{np.median(offset[idx]):.1f}",
                   "view model, true pose (mm)": view[name]} for name, idx in GROUPS.items()}


def perturbed_true_shape(p_cam_m: np.ndarray, rng: np.random.Generator, noise_m: float = 0.003) -> np.ndarray:
    """(B, 21, 3) the true hands as a detector's shape would come: centred, in a random frame,
    scaled by 0.9, with ``noise_m`` of independent shape error per coordinate — the fit's error
    without MediaPipe's shape error."""
    out = []
    for p in p_cam_m:
        q, r = np.linalg.qr(rng.normal(size=(3, 3)))
        q = q * np.sign(np.diag(r))
        q = q if np.linalg.det(q) > 0 else -q
        out.append((p - p.mean(axis=0)) @ q.T * 0.9 + rng.normal(scale=noise_m, size=p.shape))
    return np.array(out)


def convert(bag: Path, config: ConvertConfig) -> tuple[Trajectory, float]:
    with open_recording(bag) as rec:
        fps = config.fps or rec.color_fps
        return retarget_recording(rec, config, fps, load_chain(), progress=False), fps


def end_to_end(traj: Trajectory, truth: SampleTruth) -> dict[str, str]:
    chain = load_chain()
    n = min(traj.n_frames, len(truth.t_s))
    keep = traj.keep[:n]
    T_cmd = chain.fk(traj.q_rad[:n][keep])
    T_true = truth.T_base_tool[:n][keep]
    q_err = np.abs(np.rad2deg(traj.q_rad[:n][keep] - truth.q_rad[:n][keep]))
    out = {f"{m} (deg)": f"{np.median(q_err[:, k]):.1f} / {np.percentile(q_err[:, k], 90):.1f}"
           for k, m in enumerate(MOTORS[:5])}
    g_err = np.abs(np.rad2deg(traj.gripper_rad[:n][keep] - truth.gripper_rad[:n][keep]))
    out["gripper (deg)"] = f"{np.median(g_err):.1f} / {np.percentile(g_err, 90):.1f}"
    pos = np.linalg.norm(T_cmd[:, :3, 3] - T_true[:, :3, 3], axis=1) * 1e3
    rot = np.rad2deg(rotation_angle_rad(T_cmd[:, :3, :3], T_true[:, :3, :3]))
    out["tool point (mm)"] = f"{np.median(pos):.1f} / {np.percentile(pos, 90):.1f}"
    out["tool orientation (deg)"] = f"{np.median(rot):.1f} / {np.percentile(rot, 90):.1f}"
    tv = traj.target_valid[:n]
    both = tv & traj.keep[:n]
    z_target, z_true = traj.target_pose_base[:n][both][:, :3, 2], truth.T_base_tool[:n][both][:, :3, 2]
    approach = _angles_deg(z_target, z_true)
    out["target approach (deg)"] = f"{np.median(approach):.1f} / {np.percentile(approach, 90):.1f}"
    err3 = np.linalg.norm(traj.p_cam_m[:n] - truth.p_cam_m[:n], axis=2) * 1e3
    for name in ("thumb tip", "index tip", "wrist"):
        e = err3[:, GROUPS[name]]
        out[f"3-D {name} (mm)"] = f"{np.nanmedian(e):.1f}"
    out["valid-target rate"] = f"{tv.mean():.1%}"
    report = evaluate_episode(traj, "sample", 1.0 / float(np.median(np.diff(traj.t_s))), chain)
    out["bone-length CV median / max"] = (f"{100 * report.bone_length_cv_median:.1f} / "
                                          f"{100 * report.bone_length_cv_max:.1f} %")
    return out


def error_sources(bag: Path, truth: SampleTruth) -> dict[str, dict[str, str]]:
    """End to end (new lifting) with the detector's pixels and shape swapped for the truth, one at a
    time, through landmark files: where the remaining error comes from."""
    uv_mp, world_mp, _, _ = detections(bag)
    n = min(len(uv_mp), len(truth.t_s))
    found = np.isfinite(world_mp[:n]).all(axis=(1, 2))
    world_true = np.full((n, 21, 3), np.nan)
    world_true[found] = perturbed_true_shape(truth.p_cam_m[:n][found], np.random.default_rng(0))
    out = {}
    for name, uv, world in (("MediaPipe pixels + true shape ± 3 mm", uv_mp[:n], world_true),
                            ("true pixels + MediaPipe shape", truth.uv_px[:n], world_mp[:n]),
                            ("true pixels + true shape ± 3 mm", truth.uv_px[:n], world_true)):
        frames = [[HandDetection(uv_px=uv[k], presence=np.ones(21), handedness="Right", score=1.0,
                                 p_world_m=world[k])] if found[k] else [] for k in range(n)]
        path = save_detections(BENCH_DIR / "lifting_sources.npz", truth.t_s[:n], frames)
        with open_recording(bag) as rec:
            traj = retarget_recording(rec, new_config(), rec.color_fps, load_chain(), ReplayDetector(path),
                                      progress=False)
        out[name] = end_to_end(traj, truth)
    return out


def thumb_bases(duration_s: float) -> dict[str, dict[str, str]]:
    """End to end (new lifting) with each ``hand_pose.thumb_base``, each on a sample whose hands are
    posed by that convention (so its truth is that convention's)."""
    out = {}
    for base in ("mcp", "cmc"):
        hand_pose = HandPoseConfig(thumb_base=base)
        sample = SampleConfig(duration_s=duration_s, hand=SyntheticHandConfig(hand_pose=hand_pose))
        bag = rendered_bag(f"sample_{duration_s:g}s", sample)
        config = new_config()
        config.hand_pose = hand_pose
        out[f"thumb_base: {base}"] = end_to_end(convert(bag, config)[0], SampleTruth.load(truth_path(bag)))
    return out


def video_metrics(traj: Trajectory, fps: float) -> dict[str, str]:
    report = evaluate_episode(traj, "video", fps, load_chain())
    out = {
        "valid-target rate": f"{report.valid_target_rate:.1%}",
        "frames kept / total": f"{report.frames_kept}/{report.frames_total}",
        "bone-length CV median": f"{100 * report.bone_length_cv_median:.1f} %",
        "bone-length CV max": f"{100 * report.bone_length_cv_max:.1f} %",
        "lift residual median (mm)": f"{report.lift_residual_mm_median:.1f}",
        "EE jitter (mm / deg)": f"{report.ee_jitter_mm:.2f} / {report.ee_jitter_deg:.2f}",
    }
    z = traj.target_pose_base[:, :3, 2]
    both = traj.target_valid[1:] & traj.target_valid[:-1]
    change = _angles_deg(z[1:], z[:-1])[both]
    if change.size:
        out["target approach change per frame (deg)"] = (f"{np.median(change):.2f} / "
                                                          f"{np.percentile(change, 90):.2f}")
    if report.target_paths:
        paths = report.target_paths
        out["target path tips/wrist/palm"] = "/".join(str(paths[p]) for p in ("tips", "wrist", "palm"))
    out.update({f"frames: {r}": str(report.frames_by_reason[r]) for r in FRAME_REASONS
                if report.frames_by_reason[r]})
    return out


def fit_cost(bag: Path, batch: int = 8, repeats: int = 5) -> dict[str, float]:
    """Process CPU ms/frame (best of ``repeats``) of the lift stage's own work on the sample's
    detections in batches of ``batch`` frames: :func:`fit_hands` with the bone samples and their
    depth (aligned from the raw depth, as pass 1 does with ``lift.bone_samples: 3``). On this
    shared 2-core VM other tenants inflate the wall time; the CPU time is the stage's own cost.
    (The landmark windows are aligned for the paper's method too.)"""
    uv, world, depth, intr = detections(bag)
    found = np.flatnonzero(np.isfinite(world).all(axis=(1, 2)))
    z = np.stack([sample_depth(uv[t], depth[t]) for t in found])
    lift, deproject = BONE_LIFT, DeprojectConfig()
    with open_recording(bag) as rec:
        raw = [frame.depth_raw for frame in rec.iter_frames(with_depth=True, align=False)]
        aligner = rec.aligner
        best = {"fit": np.inf, "bone depth": np.inf, "fit with bones": np.inf}
        for _ in range(repeats):
            spent = dict.fromkeys(best, 0.0)
            for k in range(0, len(found), batch):
                idx = found[k : k + batch]
                cpu0 = time.process_time()
                fit_hands(uv[idx], world[idx], z[k : k + batch], intr, LiftConfig())
                cpu1 = time.process_time()
                bones = bone_depths(aligner, [raw[t] for t in idx], uv[idx], deproject, lift)
                cpu2 = time.process_time()
                fit_hands(uv[idx], world[idx], z[k : k + batch], intr, lift, bones)
                spent["fit"] += cpu1 - cpu0
                spent["bone depth"] += cpu2 - cpu1
                spent["fit with bones"] += time.process_time() - cpu2
            best = {name: min(best[name], spent[name] / len(found) * 1e3) for name in best}
    return best


def _camera_moved(distance_m: float) -> CameraPoseConfig:
    """The paper stand moved ``distance_m`` along its optical axis (positive: towards the hand)."""
    T = camera_to_base(CameraPoseConfig()).matrix.copy()
    T[:3, 3] += distance_m * T[:3, 2]
    return CameraPoseConfig(preset=None, matrix=tuple(map(tuple, T)))


def _rolled(delta_rad: float) -> tuple[Waypoint, ...]:
    """The sample's waypoints with the wrist roll turned by ``delta_rad``, wrapped into (−π, π] (the
    same tool pose, inside the joint's range)."""
    def wrap(q: float) -> float:
        return float(np.pi - (np.pi - q) % (2 * np.pi))

    return tuple(dataclasses.replace(w, q_rad=(*w.q_rad[:4], wrap(w.q_rad[4] + delta_rad)))
                 for w in DEFAULT_WAYPOINTS)


HARD_CASES: dict[str, dict] = {
    "back to camera, 0.5 m (default)": {},
    "palm to camera": {"waypoints": _rolled(np.pi)},
    "side to camera": {"waypoints": _rolled(np.pi / 2)},
    "side to camera, thumb behind the index": {"waypoints": _rolled(-np.pi / 2)},
    "fingers at the camera (camera in front)": {
        "camera": CameraPoseConfig(preset=None, position_m=(0.75, 0.05, 0.35), look_at_m=(0.3, 0.12, 0.1))
    },
    "near, ≈ 0.3 m": {"camera": _camera_moved(0.2)},
    "far, ≈ 0.8 m": {"camera": _camera_moved(-0.3)},
    "example_lookat camera": {"camera": CameraPoseConfig(preset="example_lookat")},
}
"""Rendered variants of the sample (2 s at 15 fps, the block held mid-way), each with its truth."""


def hard_cases() -> dict[str, dict[str, dict[str, str]]]:
    out = {}
    rows = []
    for name, change in HARD_CASES.items():
        config = SampleConfig(duration_s=2.0, fps=15.0, **change)
        path = rendered_bag(f"hard_{list(HARD_CASES).index(name)}", config)
        truth = SampleTruth.load(truth_path(path))
        case = {}
        for label, make in (("old", old_config), ("new", new_config)):
            cfg = make()
            cfg.camera = config.camera  # the converter is told the camera pose the case was rendered with
            try:
                case[label] = end_to_end(convert(path, cfg)[0], truth)
            except ConversionError as err:
                case[label] = {"error": str(err)}
        out[name] = case
        for label in ("old", "new"):
            r = case[label]
            if "error" in r:
                rows.append([name, label, r["error"][:60], "", "", "", "", ""])
                continue
            joints = {m: float(r[f"{m} (deg)"].split(" / ")[0]) for m in MOTORS[:5]}
            worst = max(joints, key=joints.get)
            rows.append([name, label, r["valid-target rate"], r["3-D thumb tip (mm)"], r["3-D wrist (mm)"],
                         r["tool point (mm)"], r["tool orientation (deg)"], f"{joints[worst]:.1f} ({worst})"])
    print("\n### 5. Harder rendered cases, end to end (median / p90)\n")
    header = ["case", "lift", "valid-target", "3-D thumb tip (mm)", "3-D wrist (mm)", "tool point (mm)",
              "tool orient. (deg)", "worst joint median (deg)"]
    print(markdown_table(header, rows))
    return out


def table(columns: dict[str, dict[str, str]]) -> str:
    names = list(dict.fromkeys(k for col in columns.values() for k in col))
    return markdown_table(["", *columns], [[k, *[col.get(k, "") for col in columns.values()]] for k in names])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample-s", type=float, default=10.0)
    parser.add_argument("--hard", action="store_true", help="also the harder rendered cases")
    parser.add_argument("--hard-only", action="store_true", help="only the harder rendered cases")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    if args.hard_only:
        print(machine_markdown(machine_info()))
        print(f"\nwritten {write_json('lifting_hard', {'hard': hard_cases()})}")
        return
    bag = sample_bag(args.sample_s)
    truth = SampleTruth.load(truth_path(bag))
    out: dict[str, dict] = {}
    print(machine_markdown(machine_info()))
    print(f"\n### 1. Lifting alone, rendered {args.sample_s:g} s sample (3-D error median / p90, mm)\n")
    out["lifting_alone"] = lifting_alone(bag, truth)
    print(table(out["lifting_alone"]))
    print("\n### 1b. How deep each joint lies under the surface the camera sees (true pixels)\n")
    out["skin_depths"] = skin_depths(bag, truth)
    rows = [[name, *col.values()] for name, col in out["skin_depths"].items()]
    print(markdown_table(["", "joint behind the seen surface (mm)", "fixed offset (mm)",
                          "view model on the true pose (mm)"], rows))
    print("\n### 2. End to end, real MediaPipe model, rendered sample (error median / p90 vs truth)\n")
    out["end_to_end"] = {name: end_to_end(convert(bag, cfg())[0], truth)
                         for name, cfg in (("old (depth)", old_config), ("new (fit)", new_config),
                                           ("new + lift.bone_samples: 3", bone_samples_config))}
    print(table(out["end_to_end"]))
    print("\n### 2b. Where the error comes from: new lifting end to end with pixels / shape from the truth\n")
    out["error_sources"] = error_sources(bag, truth)
    print(table(out["error_sources"]))
    print("\n### 2c. The thumb's direction from its MCP (the paper) or its CMC (default), new lifting\n")
    out["thumb_base"] = thumb_bases(args.sample_s)
    print(table(out["thumb_base"]))
    print("\n### 3. Real hand video, constant-plane depth\n")
    vbag = video_bag()
    out["video"] = {name: video_metrics(*convert(vbag, cfg()))
                    for name, cfg in (("old (depth)", old_config), ("new (fit)", new_config),
                                      ("new, thumb_base: mcp", paper_thumb_config),
                                      ("new + lift.bone_samples: 3", bone_samples_config))}
    print(table(out["video"]))
    cost = fit_cost(bag)
    out["lift_cpu_ms_per_frame"] = cost
    print(f"\n### 4. Cost (CPU ms/frame, batches of 8, best of 5): fit_hands {cost['fit']:.3f}; with "
          f"lift.bone_samples: 3, their depth {cost['bone depth']:.3f} + fit {cost['fit with bones']:.3f}")
    if args.hard:
        out["hard"] = hard_cases()
    print(f"\nwritten {write_json('lifting', out)}")


if __name__ == "__main__":
    main()
