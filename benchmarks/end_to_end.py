"""End-to-end converter speed (frames/s) and peak memory against recording length.

Each run is a child process (``end_to_end.py --child BAG ROOT CONFIG.yaml WORKERS``) doing what
``python -m lerobot_handshadow.convert --bag BAG --repo-id bench/e2e --root ROOT --overwrite
--config CONFIG.yaml`` does (``convert_recordings``), with ``ObserveConfig(detect_workers=WORKERS)``;
its resource usage (``os.wait4``) gives wall time, CPU time (user + system, all threads) and peak
RSS. Recordings: the rendered 10 s sample (301 frames) and a 40 s recording looping its frames
(1201 frames), both 640×480 RGB-D at 30 fps. Configurations: ``CONFIGS`` below. The interpreter
start-up and imports (a child that only imports the converter) are reported separately; frames/s
is given with and without them. Each output dataset is checked: its video must hold as many
frames as its table (LeRobot's streaming encoder drops frames when its queue stays full).

    .venv/bin/python benchmarks/end_to_end.py [--repeats 3] [--long-repeats 1] [--configs default h264]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import av
import numpy as np
from bench_common import (
    BENCH_DIR,
    REPO,
    looped_bag,
    machine_info,
    machine_markdown,
    markdown_table,
    sample_bag,
    write_json,
)

from lerobot_handshadow.convert.bag_reader import open_recording

CONFIGS: dict[str, tuple[str, int]] = {
    "default": ("", 1),
    "2 detectors": ("", 2),
    "num_hands=1": ("detector: {num_hands: 1}\n", 1),
    "h264": ("output: {vcodec: h264}\n", 1),
    "num_hands=1 + h264 + 2 detectors": ("detector: {num_hands: 1}\noutput: {vcodec: h264}\n", 2),
}
"""Per benchmarked configuration: YAML overrides of ``ConvertConfig`` and detector workers."""
TARGET_FPS = 60.0
"""Issue 8: ≥ 60 frames/s end to end for 640×480 RGB-D at 30 fps (twice real time)."""
PAPER_FPS = 1000.0 / 213.0


def run_child(args: list[str]) -> dict[str, float]:
    """Run ``python args`` and return its wall time, CPU time and peak RSS."""
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, *args], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)
    assert proc.stdout is not None
    output = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        tail = output.decode(errors="replace")[-3000:]
        raise RuntimeError(f"python {' '.join(args)} failed ({proc.returncode}):\n{tail}")
    return {"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime, "peak_rss_mb": usage.ru_maxrss / 1024.0}


def child(bag: str, root: str, config_yaml: str, workers: str) -> None:
    """One conversion, as the CLI does it (``--child``); ``config_yaml`` "" = defaults."""
    from lerobot_handshadow.convert.config import load_config
    from lerobot_handshadow.convert.pipeline import convert_recordings

    config = load_config(config_yaml or None)
    config.observe.detect_workers = int(workers)
    convert_recordings([Path(bag)], "bench/e2e", Path(root), config, overwrite=True, progress=False)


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
    if sys.argv[1:2] == ["--child"]:
        child(*sys.argv[2:6])
        return
    if sys.argv[1:2] == ["--child-import"]:
        import lerobot_handshadow.convert.pipeline  # noqa: F401
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per configuration on the 10 s recording")
    parser.add_argument("--long-repeats", type=int, default=1, help="runs on the 40 s recording")
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    parser.add_argument("--long-configs", nargs="+", default=["default"], choices=list(CONFIGS))
    parser.add_argument("--name", default="end_to_end", help="JSON file name in outputs/bench/")
    args = parser.parse_args()
    bags = {"10 s": sample_bag(10.0), "40 s": looped_bag(40.0)}
    n_frames = {}
    for name, bag in bags.items():
        with open_recording(bag) as rec:
            n_frames[name] = int(rec.duration_s * rec.color_fps) + 1
    config_dir = BENCH_DIR / "configs"
    config_dir.mkdir(parents=True, exist_ok=True)
    root = BENCH_DIR / "e2e_dataset"
    script = str(Path(__file__).resolve())
    startup = [run_child([script, "--child-import"]) for _ in range(3)]
    startup_s = float(np.median([s["wall_s"] for s in startup]))
    startup_rss = float(np.median([s["peak_rss_mb"] for s in startup]))

    results = []
    plan = [(b, c, args.repeats) for b in ("10 s",) for c in args.configs]
    plan += [("40 s", c, args.long_repeats) for c in args.long_configs]
    for bag_name, config_name, repeats in plan:
        overrides, workers = CONFIGS[config_name]
        config_path = ""
        if overrides:
            path = config_dir / f"{config_name.replace(' ', '').replace('+', '_').replace('=', '')}.yaml"
            path.write_text(overrides)
            config_path = str(path)
        cli = [script, "--child", str(bags[bag_name]), str(root), config_path, str(workers)]
        runs = [run_child(cli) for _ in range(repeats)]
        table_frames, video_frames = video_frames_in(root)
        wall = float(np.median([r["wall_s"] for r in runs]))
        n = n_frames[bag_name]
        results.append({
            "recording": bag_name, "config": config_name, "frames": n, "runs": runs,
            "wall_s": wall, "cpu_s": float(np.median([r["cpu_s"] for r in runs])),
            "fps": n / wall, "fps_without_startup": n / max(wall - startup_s, 1e-9),
            "peak_rss_mb": float(np.median([r["peak_rss_mb"] for r in runs])),
            "dataset_frames": table_frames, "video_frames": video_frames,
            "config_yaml": overrides, "detect_workers": workers,
        })
    shutil.rmtree(root, ignore_errors=True)

    print(machine_markdown(machine_info()))
    print(f"\nStart-up (interpreter + imports): {startup_s:.2f} s, peak RSS {startup_rss:.0f} MB "
          "(median of 3)\n")
    rows = [[r["recording"], r["config"], str(r["frames"]), f"{r['wall_s']:.1f}",
             f"{r['cpu_s'] / r['wall_s']:.2f}", f"{r['fps']:.1f}", f"{r['fps_without_startup']:.1f}",
             f"{r['peak_rss_mb']:.0f}",
             f"{r['video_frames']}/{r['dataset_frames']}"] for r in results]
    print(markdown_table(["recording", "config", "frames", "wall s", "cores used", "frames/s",
                          "frames/s w/o start-up", "peak RSS MB", "video/table frames"], rows))
    print(f"\nTarget ≥ {TARGET_FPS:g} frames/s; paper ≈ {PAPER_FPS:.1f} frames/s (213 ms/frame).")
    path = write_json(args.name, {"startup_s": startup_s, "startup_peak_rss_mb": startup_rss,
                                     "results": results})
    print(f"written {path}")


if __name__ == "__main__":
    main()
