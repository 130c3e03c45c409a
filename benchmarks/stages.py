"""Per-stage latency of the converter on this machine (median of several runs, ms per frame).

Each stage runs alone over every frame of a recording (default: the rendered 10 s sample,
640×480 at 30 fps; ``--bag`` for another) with the converter's default configuration:

* bag decode: colour + depth messages → arrays on the constant-rate timeline (``iter_frames``),
  with the first read of the colour pixels from the page cache;
* detection: MediaPipe VIDEO mode, ``num_hands`` 1 (default) and 2; hand selection;
* depth alignment in the 21 landmark windows, as pass 1 batches it (default) and one frame per call;
  for reference the hand's bounding box (with and without ``refine``) and the full frame;
* lifting as pass 1 does it (default ``fit``: the fit and the deprojection it falls back on; the
  bone samples' depth when ``lift.bone_samples`` is on), 8 frames per call; the paper's
  deprojection alone (window-median depth, MCP fallback, 50 % rule) for reference;
* offline retargeting: landmark bridging + smoothing, target pose, gripper, IK (warm-started),
  joint smoothing + limits, follower units (each timed over the whole track, divided by frames);
* the writer process's second decode of the colour frames;
* the colour video's image statistics (``FrameStats``, on the encoder thread), of 1 frame in
  ``output.stats_every_frames`` (default) and, for reference, of every frame;
* dataset writing as the writer process does it: ``create``, ``add_frame`` of action and state,
  ``save_episode`` taking the finished video (``EncodedEpisode``), ``finalize``;
* video encoding with the converter's encoder (``VideoEncoder``, statistics included) on its thread
  count: the default x264 settings, x264 veryfast, LeRobot's default AV1; and for reference
  LeRobot's own streaming encoder with the default settings (what the converter used before).

Wall time and process CPU time (all threads) are both reported: on a shared machine the CPU
time is the steadier number. Prints a markdown table and writes ``outputs/bench/stages.json``.

    .venv/bin/python benchmarks/stages.py [--repeats 3] [--bag PATH]
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import mmap
import shutil
import tempfile
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np
from bench_common import (
    Timing,
    machine_info,
    machine_markdown,
    markdown_table,
    sample_bag,
    timed,
    write_json,
)
from lerobot.configs.video import RGBEncoderConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.datasets.video_utils import StreamingVideoEncoder

from lerobot_handshadow.convert import actions as rt
from lerobot_handshadow.convert.camera_pose.extrinsics import camera_to_base
from lerobot_handshadow.convert.config import ConvertConfig
from lerobot_handshadow.convert.dataset.dataset_writer import ROBOT_TYPE, dataset_features
from lerobot_handshadow.convert.dataset.output_config import OutputConfig
from lerobot_handshadow.convert.dataset.video_encoder import (
    EncodedEpisode,
    FrameStats,
    VideoEncoder,
    rgb_encoding,
)
from lerobot_handshadow.convert.dataset.writer_child import without_image_embedding
from lerobot_handshadow.convert.depth.align import AlignConfig, DepthAligner
from lerobot_handshadow.convert.depth.deproject import deproject_landmarks
from lerobot_handshadow.convert.hands.mediapipe_detector import MediaPipeDetectorConfig, MediaPipeHandDetector
from lerobot_handshadow.convert.hands.tracking import HandSelector
from lerobot_handshadow.convert.lift.hands import bone_depths, lift_hands
from lerobot_handshadow.convert.observe import HandObservations
from lerobot_handshadow.convert.recording.bag_reader import open_recording
from lerobot_handshadow.convert.recording.frame_gate import episode_frames
from lerobot_handshadow.convert.retarget.gripper import gripper_angles, opening_angles
from lerobot_handshadow.convert.retarget.hand_pose import gripper_targets_from_landmarks
from lerobot_handshadow.convert.retarget.joint_smoothing import smooth_joints
from lerobot_handshadow.robot.ik import solve_ik_trajectory
from lerobot_handshadow.robot.kinematics import load_chain
from lerobot_handshadow.robot.so101 import joints_to_action
from lerobot_handshadow.types import NUM_LANDMARKS, HandDetection, RGBDFrame

logger = logging.getLogger(__name__)

BUDGET_MS = 2.0
"""Issue 8: every stage except detection and video encoding together ≤ 2 ms/frame."""


def median_timing(runs: list[Timing], n_frames: int) -> dict[str, float]:
    """Median over runs of the per-frame wall and CPU time (ms)."""
    return {
        "wall_ms": float(np.median([r.wall_s for r in runs])) * 1e3 / n_frames,
        "cpu_ms": float(np.median([r.cpu_s for r in runs])) * 1e3 / n_frames,
    }


def repeat(fn: Callable[[], object], repeats: int) -> list[Timing]:
    return [timed(fn)[1] for _ in range(repeats)]


def hand_roi_px(uv_px: np.ndarray, margin_px: int, width: int, height: int) -> tuple[int, int, int, int]:
    """Bounding box (u0, v0, u1, v1) of the landmarks grown by ``margin_px``, clipped to the image."""
    u0, v0 = np.floor(np.nanmin(uv_px, axis=0)).astype(int) - margin_px
    u1, v1 = np.ceil(np.nanmax(uv_px, axis=0)).astype(int) + margin_px + 1
    return max(u0, 0), max(v0, 0), min(u1, width), min(v1, height)


def load_frames(bag: Path, fps: float) -> list[RGBDFrame]:
    """The decoded frames, copied out of the memory-mapped recording: the stages timed on them do not
    pay for reading the file (the decode stage does)."""
    with open_recording(bag) as rec:
        return [
            dataclasses.replace(f, color_rgb=f.color_rgb.copy(), depth_raw=f.depth_raw.copy())
            for f in rec.iter_frames(fps=fps, with_depth=True, align=False)
        ]


PAGE_BYTES = mmap.PAGESIZE


def stream_frames(bag: Path, fps: float, with_depth: bool) -> int:
    """Decode every frame and drop it, as the converter's streaming passes do. Images are views of
    the memory-mapped recording, read when first touched: one byte of every page of the colour image
    is touched here, so that reading it from the page cache is counted in this stage, not in the
    detector's or encoder's copy (depth is only read in the landmark windows, by the alignment)."""
    with open_recording(bag) as rec:
        n = 0
        for frame in rec.iter_frames(fps=fps, with_depth=with_depth, align=False):
            frame.color_rgb.reshape(-1)[::PAGE_BYTES].max()
            n += 1
        return n


def detect_all(frames: list[RGBDFrame], num_hands: int) -> list[list[HandDetection]]:
    with MediaPipeHandDetector(MediaPipeDetectorConfig(num_hands=num_hands)) as detector:
        return [detector.detect(f.color_rgb, f.t_s) for f in frames]


def observations(
    frames: list[RGBDFrame], chosen: list[HandDetection | None], aligner: DepthAligner, config: ConvertConfig
) -> HandObservations:
    """What ``observe_hand`` returns, from already decoded frames and detections."""
    n = len(frames)
    uv = np.full((n, NUM_LANDMARKS, 2), np.nan)
    p_cam = np.full((n, NUM_LANDMARKS, 3), np.nan)
    ok = np.zeros((n, NUM_LANDMARKS), dtype=bool)
    accepted = np.zeros(n, dtype=bool)
    intr = aligner.color_intr
    for k, (frame, hand) in enumerate(zip(frames, chosen, strict=True)):
        if hand is None:
            continue
        uv[k] = hand.uv_px
        depth_m = aligner.align_window_stack(frame.depth_raw, hand.uv_px, config.deproject.window_px)
        p_cam[k], ok[k], accepted[k] = deproject_landmarks(hand.uv_px, depth_m, intr, config.deproject)
    t = np.array([f.t_s for f in frames])
    return HandObservations(t_s=t, t_color_s=t, t_depth_s=t, uv_px=uv, detected=np.isfinite(uv[:, 0, 0]),
                            p_cam_m=p_cam, landmark_valid=ok, hand_accepted=accepted)


def retarget_stages(obs: HandObservations, config: ConvertConfig, fps: float, repeats: int) -> dict:
    """Each offline retargeting stage of ``retarget.retarget`` timed on its own, in its order."""
    chain, cam_to_base = load_chain(), camera_to_base(config.camera)
    n = len(obs.t_s)
    p_cam, ok, _ = rt.bridge_and_smooth_landmarks(obs, config)
    p_base = cam_to_base.apply(p_cam)
    targets = gripper_targets_from_landmarks(p_base, ok, config.hand_pose)
    T_target, valid = targets.T_base_tool, targets.valid

    def gripper() -> np.ndarray:
        return gripper_angles(opening_angles(p_base, ok, config.gripper)[0], config.gripper)

    ik = solve_ik_trajectory(chain, T_target, valid, np.zeros(chain.n_joints), config.ik)
    q6_raw = np.concatenate([ik.q_rad, gripper()[:, None]], axis=1)
    q6_raw[~valid] = np.nan
    q6 = smooth_joints(q6_raw, valid, fps, config.joint_smoothing)
    q6_held = rt.hold_last(q6, valid)
    stages: dict[str, Callable[[], object]] = {
        "landmark bridging + smoothing": lambda: rt.bridge_and_smooth_landmarks(obs, config),
        "camera → base": lambda: cam_to_base.apply(p_cam),
        "target pose": lambda: gripper_targets_from_landmarks(p_base, ok, config.hand_pose),
        "IK (5 joints, warm-started)": lambda: solve_ik_trajectory(
            chain, T_target, valid, np.zeros(chain.n_joints), config.ik),
        "gripper": gripper,
        "joint smoothing + limits": lambda: smooth_joints(q6_raw, valid, fps, config.joint_smoothing),
        "hold/trim + units": lambda: (rt.hold_last(q6, valid),
                                      episode_frames(obs.hand_accepted, config.gaps.trim_ends),
                                      joints_to_action(q6_held[:, :5], q6_held[:, 5], config.output.units)),
    }
    out = {name: median_timing(repeat(fn, repeats), n) for name, fn in stages.items()}
    out["retarget() total"] = median_timing(
        repeat(lambda: rt.retarget(obs, config, chain, cam_to_base, fps), repeats), n)
    out["_ik_iterations_mean"] = float(np.mean(ik.iterations[valid])) if hasattr(ik, "iterations") else None
    return out


def encode(frames: list[RGBDFrame], fps: int, output: OutputConfig, path: Path) -> tuple[Path, dict | None]:
    """The converter's encoder (with statistics) on the colour frames, into ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    encoder = VideoEncoder("observation.images.egocentric", path, fps, partial(rgb_encoding, output),
                           FrameStats(3, 256, output.stats_every_frames), output.encoder_queue_frames)
    for f in frames:
        encoder.put(f.color_rgb)
    return encoder.finish()


def dataset_writing(
    frames: list[RGBDFrame], actions: np.ndarray, fps: int, config: ConvertConfig, repeats: int
) -> dict[str, float]:
    """``create`` + ``add_frame`` + ``save_episode`` (taking a finished video) + ``finalize``, as the
    converter's writer process does them; the video is encoded before each timed run."""
    features = dataset_features(480, 640, config.output)
    key = "observation.images.egocentric"
    template = np.broadcast_to(np.zeros(1, np.uint8), frames[0].color_rgb.shape)
    actions = actions.astype(np.float32)
    runs = []
    for _ in range(repeats):
        tmp = Path(tempfile.mkdtemp(prefix="handshadow-bench-"))
        video = encode(frames, fps, config.output, tmp / "video" / "video.mp4")

        def write(tmp: Path = tmp, video: tuple = video) -> None:
            ds = LeRobotDataset.create("bench/write", fps=fps, features=features, root=tmp / "ds",
                                       robot_type=ROBOT_TYPE, use_videos=True, video_backend="pyav",
                                       rgb_encoder=RGBEncoderConfig(**config.output.encoder_options()),
                                       streaming_encoding=True)
            ds.writer._streaming_encoder = EncodedEpisode({key: video}, len(actions))
            for a in actions:
                ds.add_frame({"action": a, "observation.state": a, "task": config.task, key: template})
            with without_image_embedding(ds):  # as the converter saves
                ds.save_episode()
            ds.finalize()

        try:
            runs.append(timed(write)[1])
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return median_timing(runs, len(actions))


def video_encoding(frames: list[RGBDFrame], fps: int, output: OutputConfig, repeats: int) -> dict:
    """The converter's encoder with ``output``'s codec settings, statistics included."""

    def run() -> None:
        tmp = Path(tempfile.mkdtemp(prefix="handshadow-bench-"))
        try:
            encode(frames, fps, output, tmp / "video.mp4")
        finally:
            shutil.rmtree(tmp, ignore_errors=True)

    return median_timing(repeat(run, repeats), len(frames))


def lerobot_video_encoding(frames: list[RGBDFrame], fps: int, output: OutputConfig, repeats: int) -> dict:
    """LeRobot's streaming encoder with the same codec settings (its PIL conversion and statistics)."""
    key = "observation.images.egocentric"

    def run() -> None:
        tmp = Path(tempfile.mkdtemp(prefix="handshadow-bench-"))
        try:
            enc = StreamingVideoEncoder(fps, rgb_encoder=RGBEncoderConfig(**output.encoder_options()),
                                        queue_maxsize=len(frames) + 1, encoder_threads=output.encoder_threads)
            enc.start_episode([key], tmp)
            for f in frames:
                enc.feed_frame(key, f.color_rgb)
            enc.finish_episode()
            enc.close()
        finally:
            shutil.rmtree(tmp, ignore_errors=True)

    return median_timing(repeat(run, repeats), len(frames))


def image_statistics(frames: list[RGBDFrame], every_frames: int) -> None:
    stats = FrameStats(3, 256, every_frames)
    for f in frames:
        stats.update(f.color_rgb)
    stats.result()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bag", type=Path, default=None, help="default: the rendered 10 s sample")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--detect-frames", type=int, default=150, help="frames used for the detector timing")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    bag = args.bag or sample_bag(10.0)
    config = ConvertConfig()
    with open_recording(bag) as rec:
        fps = config.fps or rec.color_fps
        aligner = rec.aligner
        intr = rec.color_intrinsics
    frames = load_frames(bag, fps)
    n = len(frames)
    results: dict[str, dict[str, float]] = {}
    results["bag decode, pass 1 (colour + depth)"] = median_timing(
        repeat(lambda: stream_frames(bag, fps, with_depth=True), args.repeats), n)
    results["bag decode, writer (colour)"] = median_timing(
        repeat(lambda: stream_frames(bag, fps, with_depth=False), args.repeats), n)

    few = frames[: args.detect_frames]
    detections = detect_all(frames, config.detector.num_hands)
    for hands in (2, 1):
        results[f"detection (MediaPipe, num_hands={hands})"] = median_timing(
            repeat(lambda h=hands: detect_all(few, h), args.repeats), len(few))

    def select() -> list[HandDetection | None]:
        selector = HandSelector(config.selection)
        return [selector.update(d, f.t_s) for d, f in zip(detections, frames, strict=True)]

    results["hand selection"] = median_timing(repeat(select, args.repeats), n)
    chosen = select()
    seen = [(f, h) for f, h in zip(frames, chosen, strict=True) if h is not None]
    if not seen:
        raise SystemExit(f"{bag}: MediaPipe found no hand; cannot time alignment and deprojection")
    rois = [hand_roi_px(h.uv_px, config.deproject.window_px, intr.width, intr.height) for _, h in seen]
    window = config.deproject.window_px
    batch = config.observe.align_batch_frames

    def align_batches(frames_per_call: int) -> list[np.ndarray]:
        parts = (seen[k : k + frames_per_call] for k in range(0, len(seen), frames_per_call))
        return [aligner.align_window_stacks([f.depth_raw for f, _ in part],
                                            np.stack([h.uv_px for _, h in part]), window) for part in parts]

    results[f"depth alignment in the 21 landmark windows, {batch} frames per call (default)"] = median_timing(
        repeat(lambda: align_batches(batch), args.repeats), len(seen))
    results["depth alignment in the 21 landmark windows, 1 frame per call (reference)"] = median_timing(
        repeat(lambda: align_batches(1), args.repeats), len(seen))
    fast = DepthAligner(aligner.depth_intr, aligner.color_intr, aligner.depth_to_color, aligner.depth_units_m,
                        AlignConfig(refine=False))
    for name, al, full in (("ROI depth alignment, hand box (reference)", aligner, False),
                           ("ROI depth alignment, refine=False (reference)", fast, False),
                           ("full-frame alignment (reference)", aligner, True)):
        def align(al: DepthAligner = al, full: bool = full) -> list[np.ndarray]:
            return [al.align(f.depth_raw, roi_px=None if full else roi)
                    for (f, _), roi in zip(seen, rois, strict=True)]
        results[name] = median_timing(repeat(align, args.repeats), len(seen))
    depths = [aligner.align_window_stack(f.depth_raw, h.uv_px, window) for f, h in seen]
    results["deprojection alone, the paper's method (reference)"] = median_timing(repeat(lambda: [
        deproject_landmarks(h.uv_px, d, intr, config.deproject)
        for (_, h), d in zip(seen, depths, strict=True)
    ], args.repeats), len(seen))

    def lift_batches() -> None:
        for k in range(0, len(seen), batch):
            part = seen[k : k + batch]
            uv = np.stack([h.uv_px for _, h in part])
            bones = bone_depths(aligner, [f.depth_raw for f, _ in part], uv, config.deproject, config.lift)
            lift_hands(uv, [h.p_world_m for _, h in part], np.stack(depths[k : k + batch]), intr,
                       config.deproject, config.lift, bones)

    results[f"lifting as configured (fit, deprojection fallback, bone samples if on), {batch} per call"] = (
        median_timing(repeat(lift_batches, args.repeats), len(seen)))
    roi_px = float(np.median([(r[2] - r[0]) * (r[3] - r[1]) for r in rois]))

    obs = observations(frames, chosen, aligner, config)
    retarget_times = retarget_stages(obs, config, fps, args.repeats)
    ik_iterations = retarget_times.pop("_ik_iterations_mean")
    results.update(retarget_times)
    traj = rt.retarget(obs, config, load_chain(), camera_to_base(config.camera), fps)
    every = config.output.stats_every_frames
    results[f"image statistics (colour video), 1 frame in {every} (default)"] = median_timing(
        repeat(lambda: image_statistics(frames, every), args.repeats), n)
    results["image statistics (colour video), every frame (reference)"] = median_timing(
        repeat(lambda: image_statistics(frames, 1), args.repeats), n)
    kept = [frames[k] for k in np.flatnonzero(traj.keep)]
    results["dataset writing (video already encoded)"] = dataset_writing(
        kept, traj.action[traj.keep], int(fps), config, args.repeats)
    default = config.output
    for label, output in (
        (f"video encoding, default: {default.vcodec} {default.preset} crf {default.crf}", default),
        ("video encoding, h264 veryfast crf 23", OutputConfig(crf=23, preset="veryfast")),
        ("video encoding, AV1 (LeRobot's default, libsvtav1 12 crf 30)",
         OutputConfig(vcodec="libsvtav1", crf=None, preset=None)),
    ):
        results[label] = video_encoding(frames, int(fps), output, args.repeats)
    results["video encoding, default, by LeRobot's streaming encoder (reference)"] = lerobot_video_encoding(
        frames, int(fps), default, args.repeats)

    excluded = ("detection", "video encoding", "(reference)", "retarget() total", "hand selection")
    budget_rows = [k for k in results if not any(x in k for x in excluded)] + ["hand selection"]
    budget = {k: sum(results[r][k] for r in budget_rows) for k in ("wall_ms", "cpu_ms")}
    info = machine_info()
    rows = [[name, f"{v['wall_ms']:.3f}", f"{v['cpu_ms']:.3f}"] for name, v in results.items()]
    rows.append([f"**sum of the budgeted stages** (target ≤ {BUDGET_MS:g} ms)",
                 f"**{budget['wall_ms']:.3f}**", f"**{budget['cpu_ms']:.3f}**"])
    print(machine_markdown(info))
    print(f"\nInput: {bag.name}, {n} frames at {fps:g} fps, {intr.width}×{intr.height}; hand found in "
          f"{len(seen)} frames; median ROI {roi_px:.0f} px²; IK iterations mean {ik_iterations}; "
          f"median of {args.repeats} runs\n")
    print(markdown_table(["stage", "wall ms/frame", "CPU ms/frame"], rows))
    print("\nPaper (REFERENCE §1): 213 ms/frame total; MediaPipe 23, RGB/depth overlay 110, "
          "PyBullet IK 80 ms/frame.")
    path = write_json("stages", {"bag": str(bag), "frames": n, "fps": fps, "repeats": args.repeats,
                                  "frames_with_hand": len(seen), "median_roi_px2": roi_px,
                                  "budgeted_stages": budget_rows, "budget_sum": budget, "stages": results})
    print(f"\nwritten {path}")


if __name__ == "__main__":
    main()
