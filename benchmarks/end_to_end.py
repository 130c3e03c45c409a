"""End-to-end converter speed (frames/s) and peak memory against recording length.

Each run is the command line itself, ``python -m lerobot_handshadow.convert --bag BAG --repo-id
bench/e2e --root ROOT --overwrite --no-progress [--config CONFIG.yaml]``, in a child process.
Wall time and CPU time (user + system of the converter and its writer process, from ``os.wait4``)
are measured; peak memory is the largest sum of the resident sizes of the converter's process
tree, sampled every 50 ms. Two pairs of recordings, all 640×480 RGB-D at 30 fps: the real hand
video with constructed depth (20.7 s, 621 frames) and 40 s of it played forwards and backwards
(1201 frames); the rendered 10 s sample (301 frames) and 40 s looping its frames (1201 frames).
frames/s counts every second from the command's start (interpreter, imports, dataset creation and
finalising included); the *marginal* rate (frames_long − frames_short) / (t_long − t_short) is the
speed on a longer recording with those fixed costs removed. Each output dataset is checked: its
video must hold as many frames as its table.

    .venv/bin/python benchmarks/end_to_end.py [--repeats 3] [--configs default ...] [--recordings real]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import av
import numpy as np
import psutil
from bench_common import (
    BENCH_DIR,
    REPO,
    host_speed_ms,
    looped_bag,
    machine_info,
    machine_markdown,
    markdown_table,
    pingpong_video_bag,
    sample_bag,
    video_bag,
    write_json,
)

from lerobot_handshadow.convert.recording.bag_reader import open_recording

CONFIGS: dict[str, str] = {
    "default (2 detectors, h264 ultrafast crf 26)": "",
    "1 detector": "observe: {detect_workers: 1}\n",
    "writer niceness 0": "output: {writer_niceness: 0}\n",
    "h264 veryfast crf 23": "output: {preset: veryfast, crf: 23}\n",
    "AV1 (LeRobot's codec, 1 thread)": "output: {vcodec: libsvtav1, preset: null, crf: null}\n",
    "num_hands: 2": "detector: {num_hands: 2}\n",
}
"""Per benchmarked configuration: YAML overrides of ``ConvertConfig``."""
RECORDINGS: dict[str, dict[str, Callable[[], Path]]] = {
    "real": {"20.7 s": video_bag, "40 s": partial(pingpong_video_bag, 40.0)},
    "rendered": {"10 s": partial(sample_bag, 10.0), "40 s": partial(looped_bag, 40.0)},
}
"""Per recording kind: its short and long recording (built on first use)."""
TARGET_FPS = 60.0
"""Issue 8: ≥ 60 frames/s end to end for 640×480 RGB-D at 30 fps (twice real time)."""
PAPER_FPS = 1000.0 / 213.0


def run_child(args: list[str]) -> dict[str, float]:
    """Run ``python args``; its wall time, CPU time (with its reaped children) and peak tree RSS."""
    start = time.perf_counter()
    log = BENCH_DIR / "e2e_child.log"
    with log.open("wb") as sink:
        proc = subprocess.Popen([sys.executable, *args], cwd=REPO, stdout=sink, stderr=subprocess.STDOUT)
        tree = psutil.Process(proc.pid)
        peak_rss = 0
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            with contextlib.suppress(psutil.Error):  # a process of the tree just ended
                processes = [tree, *tree.children(recursive=True)]
                peak_rss = max(peak_rss, sum(p.memory_info().rss for p in processes))
            time.sleep(0.05)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        tail = log.read_text(errors="replace")[-3000:]
        raise RuntimeError(f"python {' '.join(args)} failed ({proc.returncode}):\n{tail}")
    return {"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime, "peak_rss_mb": peak_rss / 2**20}


def video_frames_in(root: Path) -> tuple[int, int]:
    """(frames in the dataset table, frames in its colour video) of a one-episode dataset."""
    info = json.loads((root / "meta" / "info.json").read_text())
    videos = sorted((root / "videos").rglob("*.mp4"))
    if len(videos) != 1:
        raise RuntimeError(f"{root}: expected one video file, found {len(videos)}")
    with av.open(str(videos[0])) as container:
        decoded = sum(1 for _ in container.decode(video=0))
    return int(info["total_frames"]), decoded


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per configuration and recording")
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    parser.add_argument("--recordings", nargs="+", default=list(RECORDINGS), choices=list(RECORDINGS))
    parser.add_argument("--name", default="end_to_end", help="JSON file name in outputs/bench/")
    args = parser.parse_args()
    bags = {kind: {name: build() for name, build in RECORDINGS[kind].items()} for kind in args.recordings}
    n_frames = {}
    for pair in bags.values():
        for bag in pair.values():
            with open_recording(bag) as rec:
                n_frames[bag] = int(rec.duration_s * rec.color_fps) + 1
    config_dir = BENCH_DIR / "configs"
    config_dir.mkdir(parents=True, exist_ok=True)
    root = BENCH_DIR / "e2e_dataset"

    host_before = host_speed_ms()
    results = []
    for config_name in args.configs:
        overrides = CONFIGS[config_name]
        config_path = ""
        if overrides:
            path = config_dir / f"{''.join(c for c in config_name if c.isalnum())}.yaml"
            path.write_text(overrides)
            config_path = str(path)
        for kind, pair in bags.items():
            per_bag = {}
            for bag_name, bag in pair.items():
                cli = ["-m", "lerobot_handshadow.convert", "--bag", str(bag), "--repo-id", "bench/e2e",
                       "--root", str(root), "--overwrite", "--no-progress"]
                cli += ["--config", config_path] if config_path else []
                runs = [run_child(cli) for _ in range(args.repeats)]
                table_frames, video_frames = video_frames_in(root)
                per_bag[bag_name] = {
                    "bag": bag.name, "frames": n_frames[bag], "runs": runs,
                    "wall_s": float(np.median([r["wall_s"] for r in runs])),
                    "cpu_s": float(np.median([r["cpu_s"] for r in runs])),
                    "peak_rss_mb": float(np.median([r["peak_rss_mb"] for r in runs])),
                    "dataset_frames": table_frames, "video_frames": video_frames,
                }
            short, long = per_bag.values()
            marginal = (long["frames"] - short["frames"]) / max(long["wall_s"] - short["wall_s"], 1e-9)
            results.append({"config": config_name, "config_yaml": overrides, "recordings": kind,
                            "runs": per_bag, "marginal_fps": marginal})
    shutil.rmtree(root, ignore_errors=True)
    host = {"before": host_before, "after": host_speed_ms()}

    print(machine_markdown(machine_info()))
    print(f"Host speed: MediaPipe alone {host['before']:.1f} ms/frame before the runs, "
          f"{host['after']:.1f} after (11.9 on this project's VM in a quiet spell).")
    rows = []
    for r in results:
        (short_name, short), (long_name, long) = r["runs"].items()
        rows.append([
            r["config"], r["recordings"],
            f"{short_name}: {short['frames'] / short['wall_s']:.1f} ({short['wall_s']:.1f} s)",
            f"{long_name}: {long['frames'] / long['wall_s']:.1f} ({long['wall_s']:.1f} s)",
            f"**{r['marginal_fps']:.1f}**",
            f"{long['cpu_s'] / long['wall_s']:.2f}",
            f"{short['peak_rss_mb']:.0f} / {long['peak_rss_mb']:.0f}",
            f"{short['video_frames']}/{short['dataset_frames']}, "
            f"{long['video_frames']}/{long['dataset_frames']}",
        ])
    print(markdown_table(["configuration", "recordings", "short: frames/s (wall)", "long: frames/s (wall)",
                          "marginal frames/s", "cores used (long)", "peak RSS MB short / long",
                          "video/table frames"], rows))
    print(f"\nMedian of {args.repeats} runs. Target ≥ {TARGET_FPS:g} frames/s; paper ≈ {PAPER_FPS:.1f} "
          "frames/s (213 ms/frame).")
    path = write_json(args.name, {"repeats": args.repeats, "host_mediapipe_ms": host, "results": results})
    print(f"written {path}")


if __name__ == "__main__":
    main()
