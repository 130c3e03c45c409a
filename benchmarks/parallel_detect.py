"""Pass 1 with one vs several MediaPipe detectors: speed and agreement of the observations.

Runs ``observe_hand`` (decode, detection, selection, ROI alignment, deprojection) over a recording
with ``detect_workers`` = 1 (strictly sequential) and 2 (interleaved chunks, ``ObserveConfig``),
``--repeats`` times each, and compares the two tracks frame by frame: frames whose detection
differs, and the pixel / 3-D differences of the followed hand where both found it. Recordings:
the rendered 10 s sample and the real hand video with constructed depth.

    .venv/bin/python benchmarks/parallel_detect.py [--repeats 2]
"""

from __future__ import annotations

import argparse
import logging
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

from lerobot_handshadow.convert.bag_reader import open_recording
from lerobot_handshadow.convert.config import ConvertConfig
from lerobot_handshadow.convert.hands.mediapipe_detector import MediaPipeHandDetector
from lerobot_handshadow.convert.hands.tracking import HandSelector
from lerobot_handshadow.convert.observe import HandObservations, ObserveConfig, observe_hand


def run(bag: Path, workers: int, config: ConvertConfig) -> HandObservations:
    detectors = [MediaPipeHandDetector(config.detector) for _ in range(workers)]
    try:
        with open_recording(bag) as rec:
            return observe_hand(rec, detectors, HandSelector(config.selection), config.deproject,
                                rec.color_fps, False, ObserveConfig(detect_workers=workers))
    finally:
        for detector in detectors:
            detector.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    config = ConvertConfig()
    rows, out = [], {}
    for name, bag in (("synthetic", sample_bag(10.0)), ("real video", video_bag())):
        obs, walls = {}, {}
        for workers in (1, 2):
            timings = []
            for _ in range(args.repeats):
                obs[workers], timing = timed(lambda w=workers, b=bag: run(b, w, config))
                timings.append(timing)
            walls[workers] = (float(np.median([t.wall_s for t in timings])),
                              float(np.median([t.cpu_s for t in timings])))
        a, b = obs[1], obs[2]
        n = len(a.t_s)
        both = a.detected & b.detected
        uv_diff = np.abs(a.uv_px[both] - b.uv_px[both]).max(axis=(1, 2)) if both.any() else np.zeros(0)
        p_diff = np.linalg.norm(a.p_cam_m - b.p_cam_m, axis=-1)[both]
        p_diff = p_diff[np.isfinite(p_diff)]
        result = {
            "frames": n,
            "wall_s": {str(k): v[0] for k, v in walls.items()},
            "cpu_s": {str(k): v[1] for k, v in walls.items()},
            "detected": {"1": int(a.detected.sum()), "2": int(b.detected.sum())},
            "frames_detection_differs": int((a.detected != b.detected).sum()),
            "uv_max_diff_px_median": float(np.median(uv_diff)) if uv_diff.size else 0.0,
            "uv_max_diff_px_max": float(uv_diff.max()) if uv_diff.size else 0.0,
            "p_cam_diff_mm_max": float(p_diff.max() * 1e3) if p_diff.size else 0.0,
        }
        out[name] = result
        diff = (f"{result['frames_detection_differs']} frames; uv Δ median "
                f"{result['uv_max_diff_px_median']:.3f} / max {result['uv_max_diff_px_max']:.2f} px; "
                f"3-D Δ max {result['p_cam_diff_mm_max']:.1f} mm")
        for workers in (1, 2):
            rows.append([name, str(workers), f"{n / walls[workers][0]:.1f}",
                         f"{walls[workers][1] / n * 1e3:.1f}", str(result["detected"][str(workers)]),
                         "—" if workers == 1 else diff])
    print(machine_markdown(machine_info()) + "\n")
    print(markdown_table(["recording", "detectors", "pass-1 frames/s", "CPU ms/frame", "frames with hand",
                          "difference to 1 detector"], rows))
    print(f"\nwritten {write_json('parallel_detect', out)}")


if __name__ == "__main__":
    main()
