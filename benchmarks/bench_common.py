"""Shared helpers of the benchmark scripts: machine description, cached inputs, tables, JSON output.

Inputs are generated once into ``outputs/bench/`` and reused:

* ``sample_<N>s.bag`` (+ ``.truth.npz``): the built-in rendered pick-and-place with ground truth
  (:func:`lerobot_handshadow.convert.sample.builtin.write_sample_recording`; rendering ≈ 0.3–0.5 s/frame);
* ``looped_<N>s.bag``: a long recording repeating the rendered sample's frames (it ends in the pose
  it starts in; no re-rendering), for memory against recording length;
* ``video_pingpong_<N>s.bag``: the real-video bag below played forwards and backwards;
* ``video_640x480.bag``: the real hand video ``human_hand_video.mp4`` (centre-cropped to 4:3, 640×480)
  with a constructed depth image: the table plane of the ``paper_stand`` camera, and inside the
  hand's silhouette (convex hull of MediaPipe's landmarks, grown by a margin) the plane
  ``hand_height_m`` above the table.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import os
import platform
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import cv2
import numpy as np

from lerobot_handshadow.camera.lens import pixel_rays
from lerobot_handshadow.convert.camera_pose.extrinsics import camera_to_base
from lerobot_handshadow.convert.recording.bag_reader import open_recording
from lerobot_handshadow.convert.recording.bag_writer import RealSenseBagWriter
from lerobot_handshadow.convert.sample.builtin import SampleConfig, truth_path, write_sample_recording
from lerobot_handshadow.types import Intrinsics, RigidTransform

logger = logging.getLogger(__name__)

REPO = Path(__file__).resolve().parents[1]
BENCH_DIR = Path(os.environ.get("HANDSHADOW_BENCH_DIR", REPO / "outputs" / "bench"))
SHARED = Path(os.environ.get("HANDSHADOW_SHARED", REPO.parent / "shared"))
HAND_VIDEO = SHARED / "data/hands/human_hand_video.mp4"
VIDEO_INTR = Intrinsics(width=640, height=480, fx=615.0, fy=615.0, cx=319.5, cy=239.5)
"""A D435's colour intrinsics at 640×480, used for the real-video bag (depth in the same grid)."""
DEPTH_UNITS_M = 0.001


def machine_info() -> dict[str, str]:
    """CPU model, cores, load and the versions the numbers depend on."""
    cpu = platform.processor() or "unknown"
    with open("/proc/cpuinfo") as stream:
        for line in stream:
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    info = {
        "cpu": cpu,
        "cores": str(os.cpu_count()),
        "load_avg_1_5_15": " ".join(f"{x:.2f}" for x in os.getloadavg()),
        "python": platform.python_version(),
    }
    for package in ("numpy", "mediapipe", "lerobot", "av", "opencv-python-headless", "rosbags"):
        try:
            info[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            info[package] = "absent"
    return info


def machine_markdown(info: dict[str, str]) -> str:
    return "Machine: " + ", ".join(f"{k} {v}" for k, v in info.items())


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def write_json(name: str, payload: dict) -> Path:
    """Write ``payload`` (plus the machine) to ``outputs/bench/<name>.json``."""
    BENCH_DIR.mkdir(parents=True, exist_ok=True)
    path = BENCH_DIR / f"{name}.json"
    path.write_text(json.dumps({"machine": machine_info(), **payload}, indent=2, default=float))
    return path


def host_speed_ms(frames: int = 120) -> float:
    """MediaPipe's ms/frame (one hand, VIDEO mode) on the rendered sample's first ``frames`` frames,
    after 20 of warm-up: a yardstick of how fast the (shared) host is right now. 11.9 ms on this
    project's VM in a quiet spell, 14–25 ms while other tenants loaded its host."""
    from lerobot_handshadow.convert.hands.mediapipe_detector import (
        MediaPipeDetectorConfig,
        MediaPipeHandDetector,
    )
    from lerobot_handshadow.convert.recording.bag_reader import open_recording

    with open_recording(sample_bag(10.0)) as rec:
        decoded = itertools.islice(rec.iter_frames(with_depth=False), frames + 20)
        images = [(f.color_rgb, f.t_s) for f in decoded]
    with MediaPipeHandDetector(MediaPipeDetectorConfig(num_hands=1)) as detector:
        for rgb, t_s in images[:20]:
            detector.detect(rgb, t_s)
        start = time.perf_counter()
        for rgb, t_s in images[20:]:
            detector.detect(rgb, t_s)
        return (time.perf_counter() - start) / (len(images) - 20) * 1e3


@dataclass
class Timing:
    """Wall-clock and process CPU time of one call (seconds)."""

    wall_s: float
    cpu_s: float


def timed[T](fn: Callable[[], T]) -> tuple[T, Timing]:
    wall0, cpu0 = time.perf_counter(), time.process_time()
    result = fn()
    return result, Timing(time.perf_counter() - wall0, time.process_time() - cpu0)


def rendered_bag(stem: str, config: SampleConfig) -> Path:
    """``config`` rendered (with ``.truth.npz``) on first use. The file name carries a digest of the
    whole configuration (the synthetic hand's conventions included), so a changed sample is rendered
    anew instead of read stale from the cache."""
    digest = hashlib.sha1(repr(config).encode()).hexdigest()[:8]
    path = BENCH_DIR / f"{stem}_{digest}.bag"
    if not (path.is_file() and truth_path(path).is_file()):
        logger.info("rendering %s (≈ 0.4–1.5 s per frame, once)", path)
        write_sample_recording(path, config, overwrite=True)
    return path


def sample_bag(duration_s: float) -> Path:
    """The rendered sample of ``duration_s`` (with ``.truth.npz``), rendered on first use."""
    return rendered_bag(f"sample_{duration_s:g}s", SampleConfig(duration_s=duration_s))


def looped_bag(duration_s: float, source_s: float = 10.0) -> Path:
    """A ``duration_s`` recording that repeats the rendered ``source_s`` sample's frames cyclically.

    The sample starts and ends in the same pose, so the loop is seamless; its last frame is skipped
    to avoid a repeated frame. Written streaming (one source pass per loop): memory stays flat.
    """
    source = sample_bag(source_s)
    path = BENCH_DIR / f"looped_{duration_s:g}s_from_{source.stem}.bag"
    if path.is_file():
        return path
    partial = path.with_suffix(".partial")
    partial.unlink(missing_ok=True)
    with open_recording(source) as rec:
        fps = rec.color_fps
        n_out = round(duration_s * fps) + 1
        with RealSenseBagWriter(partial, rec.color_intrinsics, rec.depth_intrinsics, rec.depth_to_color,
                                rec.depth_units_m, color_fps=fps, depth_fps=fps) as writer:
            k = 0
            while k < n_out:
                for frame in rec.iter_frames(with_depth=True, align=False):
                    if frame.index == rec.n_color_frames - 1 or k >= n_out:
                        break
                    writer.add_depth(k / fps, frame.depth_raw)
                    writer.add_color(k / fps, frame.color_rgb)
                    k += 1
    partial.rename(path)
    return path


def pingpong_video_bag(duration_s: float) -> Path:
    """A ``duration_s`` recording of the real hand video bag (:func:`video_bag`) played forwards,
    backwards, forwards …: no jump at the turns, so a tracker sees a continuous hand throughout.
    Built once, holding the source's frames in memory (≈ 1 GB)."""
    path = BENCH_DIR / f"video_pingpong_{duration_s:g}s.bag"
    if path.is_file():
        return path
    partial = path.with_suffix(".partial")
    partial.unlink(missing_ok=True)
    with open_recording(video_bag()) as rec:
        fps = rec.color_fps
        frames = [(f.color_rgb, f.depth_raw) for f in rec.iter_frames(with_depth=True, align=False)]
        cycle = [*range(len(frames)), *range(len(frames) - 2, 0, -1)]
        with RealSenseBagWriter(partial, rec.color_intrinsics, rec.depth_intrinsics, rec.depth_to_color,
                                rec.depth_units_m, color_fps=fps, depth_fps=fps) as writer:
            for k, source in zip(range(round(duration_s * fps) + 1), itertools.cycle(cycle)):
                color_rgb, depth_raw = frames[source]
                writer.add_depth(k / fps, depth_raw)
                writer.add_color(k / fps, color_rgb)
    partial.rename(path)
    return path


def _crop_4_3(bgr: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Centre-crop to 4:3 and resize to the intrinsics' size, as RGB."""
    h, w = bgr.shape[:2]
    crop_w = min(w, round(h * 4 / 3))
    x0 = (w - crop_w) // 2
    small = cv2.resize(bgr[:, x0 : x0 + crop_w], (intr.width, intr.height), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(small, cv2.COLOR_BGR2RGB)


def video_frames(video: Path, intr: Intrinsics = VIDEO_INTR) -> Iterator[np.ndarray]:
    """RGB frames of ``video`` cropped and resized to ``intr``."""
    capture = cv2.VideoCapture(str(video))
    if not capture.isOpened():
        raise FileNotFoundError(f"cannot open video {video}")
    try:
        while True:
            ok, bgr = capture.read()
            if not ok:
                return
            yield _crop_4_3(bgr, intr)
    finally:
        capture.release()


def plane_depth_m(intr: Intrinsics, cam_to_base: RigidTransform, height_m: float) -> np.ndarray:
    """(H, W) depth (m, along the optical axis) of the horizontal plane ``z_base = height_m``; 0 where the
    ray misses it."""
    v, u = np.mgrid[0 : intr.height, 0 : intr.width]
    uv = np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64)
    rays_cam = pixel_rays(intr, uv)
    rays_z_base = rays_cam @ cam_to_base.R.T[:, 2]
    with np.errstate(divide="ignore"):
        depth = (height_m - cam_to_base.t_m[2]) / rays_z_base
    return np.where(depth > 0, depth, 0.0).reshape(intr.height, intr.width)


def video_bag(hand_height_m: float = 0.10, margin_px: int = 12) -> Path:
    """The real hand video as a 640×480 RGB-D bag with constructed depth (see the module docstring)."""
    from lerobot_handshadow.convert.hands.mediapipe_detector import (
        MediaPipeDetectorConfig,
        MediaPipeHandDetector,
    )

    path = BENCH_DIR / "video_640x480.bag"
    if path.is_file():
        return path
    if not HAND_VIDEO.is_file():
        raise FileNotFoundError(f"{HAND_VIDEO} is missing; set HANDSHADOW_SHARED to the shared data folder")
    intr = VIDEO_INTR
    cam_to_base = camera_to_base()
    table = plane_depth_m(intr, cam_to_base, 0.0)
    hand = plane_depth_m(intr, cam_to_base, hand_height_m)
    capture = cv2.VideoCapture(str(HAND_VIDEO))
    fps = capture.get(cv2.CAP_PROP_FPS) or 30.0
    capture.release()
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin_px + 1, 2 * margin_px + 1))
    partial = path.with_suffix(".partial")
    partial.unlink(missing_ok=True)
    with (
        MediaPipeHandDetector(MediaPipeDetectorConfig(num_hands=1)) as detector,
        RealSenseBagWriter(partial, intr, intr, RigidTransform.identity(), DEPTH_UNITS_M,
                           color_fps=fps, depth_fps=fps) as writer,
    ):
        for k, rgb in enumerate(video_frames(HAND_VIDEO, intr)):
            t_s = k / fps
            mask = np.zeros((intr.height, intr.width), dtype=np.uint8)
            for det in detector.detect(rgb, t_s):
                hull = cv2.convexHull(np.rint(det.uv_px).astype(np.int32))
                cv2.fillConvexPoly(mask, hull, 1)
            mask = cv2.dilate(mask, kernel).astype(bool)
            depth_m = np.where(mask, hand, table)
            depth_u16 = np.clip(np.rint(depth_m / DEPTH_UNITS_M), 0, 65535).astype(np.uint16)
            writer.add_depth(t_s, depth_u16)
            writer.add_color(t_s, rgb)
    partial.rename(path)
    return path
