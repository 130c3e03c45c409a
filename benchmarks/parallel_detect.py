"""Pass 1 with one vs several MediaPipe detectors: speed and agreement of the observations.

Runs ``observe_hand`` (decode, detection, selection, window alignment, deprojection) over a
recording with ``detect_workers`` = 1 (strictly sequential) and 2 (interleaved chunks, stitched
where the trackers agree, ``ObserveConfig``) for several chunk lengths, hand-off tolerances and back-offs,
``--repeats`` times each, and compares each parallel track with the sequential one frame by frame:
frames whose detection differs, and the pixel / 3-D differences of the followed hand where both
found it. On the rendered sample it also gives the landmarks' distance to the rendered skeleton
(ground truth). Recordings: the rendered 10 s sample and the real hand video with constructed depth.

    .venv/bin/python benchmarks/parallel_detect.py [--repeats 2]
"""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path

import numpy as np
from bench_common import (
    machine_info,
    machine_markdown,
    markdown_table,
    sample_bag,
    timed,
    video_bag,
    write_json,
)

from lerobot_handshadow.convert.config import ConvertConfig
from lerobot_handshadow.convert.hands.mediapipe_detector import MediaPipeHandDetector
from lerobot_handshadow.convert.hands.tracking import HandSelector
from lerobot_handshadow.convert.observe import HandObservations, ObserveConfig, observe_hand
from lerobot_handshadow.convert.recording.bag_reader import open_recording
from lerobot_handshadow.convert.sample.builtin import truth_path

LAYOUTS = {
    "1 detector (sequential)": ObserveConfig(detect_workers=1),
    "2 detectors (default: 60-frame chunks, 8 warm-up, 1 px hand-off, back-off ≤ 16 chunks)": ObserveConfig(),
    "2 detectors, no back-off": ObserveConfig(backoff_max_chunks=0),
    "2 detectors, 2 px hand-off": ObserveConfig(handoff_tolerance_px=2.0),
    "2 detectors, 90-frame chunks": ObserveConfig(chunk_frames=90),
    "2 detectors, tolerance ∞ (only a lost hand re-detected)": ObserveConfig(handoff_tolerance_px=math.inf),
}
"""Pass-1 layouts compared; the first is the reference."""


def run(bag: Path, layout: ObserveConfig, config: ConvertConfig) -> HandObservations:
    detectors = [MediaPipeHandDetector(config.detector) for _ in range(layout.detect_workers)]
    try:
        with open_recording(bag) as rec:
            return observe_hand(rec, detectors, HandSelector(config.selection), config.deproject,
                                rec.color_fps, False, layout)
    finally:
        for detector in detectors:
            detector.close()


def agreement(a: HandObservations, b: HandObservations) -> dict[str, float]:
    """How track ``b`` differs from the reference ``a``."""
    both = a.detected & b.detected
    uv_diff = np.abs(a.uv_px[both] - b.uv_px[both]).max(axis=(1, 2)) if both.any() else np.zeros(0)
    p_diff = np.linalg.norm(a.p_cam_m - b.p_cam_m, axis=-1)[both]
    p_diff = p_diff[np.isfinite(p_diff)]
    return {
        "frames_detection_differs": int((a.detected != b.detected).sum()),
        "uv_max_diff_px_median": float(np.median(uv_diff)) if uv_diff.size else 0.0,
        "uv_max_diff_px_max": float(uv_diff.max()) if uv_diff.size else 0.0,
        "p_cam_diff_mm_max": float(p_diff.max() * 1e3) if p_diff.size else 0.0,
    }


def truth_error(obs: HandObservations, bag: Path) -> dict[str, float]:
    """Landmarks against the rendered skeleton, where detected: pixels, and 3-D in the camera frame."""
    truth = np.load(truth_path(bag))
    uv = np.linalg.norm(obs.uv_px - truth["uv_px"], axis=-1)[obs.detected]
    p = np.linalg.norm(obs.p_cam_m - truth["p_cam_m"], axis=-1)[obs.detected]
    return {"uv_error_px_median": float(np.median(uv)), "p_cam_error_mm_median": float(np.nanmedian(p) * 1e3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    config = ConvertConfig()
    rows, out = [], {}
    for name, bag in (("synthetic", sample_bag(10.0)), ("real video", video_bag())):
        reference: HandObservations | None = None
        out[name] = {}
        for label, layout in LAYOUTS.items():
            timings = []
            for _ in range(args.repeats):
                obs, timing = timed(lambda b=bag, lay=layout: run(b, lay, config))
                timings.append(timing)
            n = len(obs.t_s)
            wall = float(np.median([t.wall_s for t in timings]))
            cpu = float(np.median([t.cpu_s for t in timings]))
            result: dict[str, float] = {"frames": n, "wall_s": wall, "cpu_s": cpu,
                                        "detected": int(obs.detected.sum())}
            seams = "—"
            if obs.chunks is not None:
                result.update(handoffs=obs.chunks.handoffs, continued=obs.chunks.continued,
                              skipped=obs.chunks.skipped)
                seams = f"{obs.chunks.handoffs} / {obs.chunks.continued} / {obs.chunks.skipped}"
            if name == "synthetic":
                result.update(truth_error(obs, bag))
            if reference is None:
                reference = obs
                diff = "—"
            else:
                result.update(agreement(reference, obs))
                diff = (f"{result['frames_detection_differs']} frames; uv Δ median "
                        f"{result['uv_max_diff_px_median']:.2f} / max {result['uv_max_diff_px_max']:.1f} px; "
                        f"3-D Δ max {result['p_cam_diff_mm_max']:.1f} mm")
            truth = (f"{result['uv_error_px_median']:.2f} px / {result['p_cam_error_mm_median']:.1f} mm"
                     if name == "synthetic" else "—")
            out[name][label] = result
            rows.append([name, label, f"{n / wall:.1f}", f"{cpu / n * 1e3:.1f}", seams,
                         str(result["detected"]), truth, diff])
    print(machine_markdown(machine_info()) + "\n")
    header = ["recording", "pass 1", "frames/s", "CPU ms/frame",
              "seams handed over / re-detected / not speculated on",
              "frames with hand", "error vs truth (median)", "difference to 1 detector"]
    print(markdown_table(header, rows))
    print(f"\nMedian of {args.repeats} runs.\nwritten {write_json('parallel_detect', out)}")


if __name__ == "__main__":
    main()
