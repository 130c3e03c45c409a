"""Benchmark the landmark stage on a real hand video: detection rate, speed, jitter, lag.

Runs the MediaPipe detector (VIDEO mode) and the hand selector over every frame of the video
(read with OpenCV, optionally downscaled), then compares the smoothers of
``lerobot_handshadow.convert.retarget.filters`` on the followed hand's ``uv_px``:

* jitter on the stillest window of the video (found automatically: the window where the 21
  landmarks move least): RMS frame-to-frame step, and RMS deviation from a per-coordinate
  quadratic fit over the window (px);
* lag each smoother adds against the raw track over the whole video (frames; best time shift).

Usage: ``python benchmarks/landmarks_video.py [--video PATH] [--width 640]``.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from lerobot_handshadow.convert.hands.mediapipe_detector import MediaPipeDetectorConfig, MediaPipeHandDetector
from lerobot_handshadow.convert.hands.tracking import HandSelector
from lerobot_handshadow.convert.retarget.filters import SmoothingConfig, estimate_lag_frames, smooth
from lerobot_handshadow.types import NUM_LANDMARKS

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("HANDSHADOW_SHARED", REPO.parent / "shared"))
DEFAULT_VIDEO = SHARED / "data/hands/human_hand_video.mp4"

SMOOTHERS: dict[str, SmoothingConfig] = {
    "raw": SmoothingConfig("none"),
    "ema a=0.8 (paper)": SmoothingConfig("ema", ema_alpha=0.8),
    "ema a=0.5": SmoothingConfig("ema", ema_alpha=0.5),
    "zero_lag 6 Hz (default)": SmoothingConfig("zero_lag", cutoff_hz=6.0),
    "zero_lag 4 Hz": SmoothingConfig("zero_lag", cutoff_hz=4.0),
    "one_euro (default)": SmoothingConfig("one_euro"),
}


def read_frames(video: Path, width_px: int | None) -> Iterator[tuple[float, np.ndarray]]:
    capture = cv2.VideoCapture(str(video))
    if not capture.isOpened():
        raise FileNotFoundError(f"cannot open video {video}")
    fps = capture.get(cv2.CAP_PROP_FPS)
    index = 0
    while True:
        ok, bgr = capture.read()
        if not ok:
            break
        if width_px:
            height_px = round(bgr.shape[0] * width_px / bgr.shape[1])
            bgr = cv2.resize(bgr, (width_px, height_px), interpolation=cv2.INTER_AREA)
        yield index / fps, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        index += 1
    capture.release()


def stillest_window(uv_px: np.ndarray, valid: np.ndarray, length: int) -> slice:
    """The fully detected window of ``length`` frames where the landmarks move least (mean path)."""
    steps = np.linalg.norm(np.diff(uv_px, axis=0), axis=-1).mean(axis=-1)
    steps = np.where(valid[1:] & valid[:-1], steps, np.inf)
    path = np.convolve(steps, np.ones(length - 1), "valid")
    start = int(np.argmin(path))
    return slice(start, start + length)


def jitter_px(uv_px: np.ndarray) -> tuple[float, float]:
    """RMS frame-to-frame step and RMS deviation from a quadratic fit, over (L, 21, 2) px."""
    step = float(np.sqrt(np.mean(np.sum(np.diff(uv_px, axis=0) ** 2, axis=-1))))
    t = np.arange(len(uv_px), dtype=np.float64)
    flat = uv_px.reshape(len(uv_px), -1)
    fit = np.polynomial.polynomial.polyval(t, np.polynomial.polynomial.polyfit(t, flat, 2)).T
    deviation = float(np.sqrt(np.mean(np.sum((flat - fit).reshape(uv_px.shape) ** 2, axis=-1))))
    return step, deviation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--video", type=Path, default=DEFAULT_VIDEO)
    parser.add_argument("--width", type=int, default=640, help="downscale frames to this width (0: keep)")
    parser.add_argument("--still-window-s", type=float, default=0.5)
    args = parser.parse_args()

    selector = HandSelector()
    t_list, uv_list, any_hand = [], [], []
    detect_s = 0.0
    with MediaPipeHandDetector(MediaPipeDetectorConfig()) as detector:
        for t_s, rgb in read_frames(args.video, args.width or None):
            start = time.perf_counter()
            hands = detector.detect(rgb, t_s)
            detect_s += time.perf_counter() - start
            chosen = selector.update(hands, t_s)
            t_list.append(t_s)
            any_hand.append(bool(hands))
            uv_list.append(chosen.uv_px if chosen else np.full((NUM_LANDMARKS, 2), np.nan))
    t_s = np.array(t_list)
    uv_px = np.stack(uv_list)
    valid = np.isfinite(uv_px).all(axis=(1, 2))
    fps = 1.0 / float(np.median(np.diff(t_s)))
    print(f"video {args.video.name}: {len(t_s)} frames at {fps:.1f} fps, width {args.width or 'native'} px")
    print(f"detection rate (any hand): {np.mean(any_hand):.4f}; followed right hand: {valid.mean():.4f}")
    print(f"detector: {1000.0 * detect_s / len(t_s):.1f} ms/frame")

    window = stillest_window(uv_px, valid, round(args.still_window_s * fps))
    print(f"stillest window: frames {window.start}-{window.stop - 1}")
    print(f"{'smoother':26s} {'step RMS px':>12s} {'fit dev px':>11s} {'lag frames':>11s}")
    for name, config in SMOOTHERS.items():
        smoothed = smooth(uv_px, valid, t_s, config)
        step, deviation = jitter_px(smoothed[window])
        lag = estimate_lag_frames(uv_px, smoothed)
        print(f"{name:26s} {step:12.3f} {deviation:11.3f} {lag:11.2f}")


if __name__ == "__main__":
    main()
