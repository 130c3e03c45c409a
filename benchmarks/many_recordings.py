"""Many recordings: ``--workers 1`` (one process) against ``--workers 2`` (datatrove shards), in one run.

Eight recordings, each a different prefix (4–7.5 s) of the rendered 10 s sample, 640×480 RGB-D at
30 fps. Each configuration is the command line itself in a child process:

- ``--workers 1``: today's single process (2 MediaPipe trackers, the converter's fixed cost once);
- ``--workers 2``: two shard tasks of four recordings at once (1 tracker each on this 2-core
  machine), then LeRobot's ``aggregate_datasets`` (the fixed cost once per shard);
- ``--workers 2 --shards 8``: one shard task per recording (the fixed cost once per recording:
  the finest resume granularity).

The fixed cost per process (interpreter, imports, MediaPipe's start, the writer's LeRobot import,
finalising) is the intercept of wall time against frames, from one process converting one and two
of the recordings. Configurations alternate within each repeat, so a change of the host's speed
hits all of them.

    .venv/bin/python benchmarks/many_recordings.py [--repeats 2]
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from bench_common import (
    BENCH_DIR,
    REPO,
    host_speed_ms,
    machine_info,
    machine_markdown,
    markdown_table,
    sample_bag,
)
from bench_common import write_json as save

from lerobot_handshadow.convert.recording.bag_writer import write_prefix

DURATIONS_S = (4.0, 4.5, 5.0, 5.5, 6.0, 6.5, 7.0, 7.5)
CONFIGS = {
    "--workers 1": ["--workers", "1"],
    "--workers 2": ["--workers", "2"],
    "--workers 2 --shards 8": ["--workers", "2", "--shards", "8"],
}


def recordings() -> Path:
    folder = BENCH_DIR / "many_recordings"
    if len(list(folder.glob("*.bag"))) != len(DURATIONS_S):
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir(parents=True)
        source = sample_bag(10.0)
        for k, duration in enumerate(DURATIONS_S):
            write_prefix(source, folder / f"take_{k}.bag", duration)
    return folder


def convert(bags: list[Path], args: list[str], root: Path) -> tuple[float, int]:
    """Wall seconds of one conversion, and the frames it wrote."""
    shutil.rmtree(root, ignore_errors=True)
    shutil.rmtree(root.parent / f"{root.name}.logs", ignore_errors=True)
    cmd = [
        sys.executable,
        "-m",
        "lerobot_handshadow.convert",
        "--repo-id",
        "bench/many",
        "--root",
        str(root),
        "--no-progress",
        *[a for b in bags for a in ("--bag", str(b))],
        *args,
    ]
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, check=False)
    wall_s = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed:\n{done.stderr[-3000:]}")
    info = json.loads((root / "meta" / "info.json").read_text())
    return wall_s, int(info["total_frames"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    folder = recordings()
    bags = sorted(folder.glob("*.bag"))
    out = BENCH_DIR / "many_out"
    host_before = host_speed_ms()
    walls: dict[str, list[float]] = {name: [] for name in [*CONFIGS, "1 recording", "2 recordings"]}
    frames: dict[str, int] = {}
    for _ in range(args.repeats):
        for name, extra in CONFIGS.items():
            wall_s, frames[name] = convert(bags, extra, out / "all")
            walls[name].append(wall_s)
        for name, subset in (("1 recording", bags[:1]), ("2 recordings", bags[:2])):
            wall_s, frames[name] = convert(subset, [], out / "few")
            walls[name].append(wall_s)
    host_after = host_speed_ms()
    median = {name: float(np.median(v)) for name, v in walls.items()}
    per_frame_s = (median["2 recordings"] - median["1 recording"]) / (
        frames["2 recordings"] - frames["1 recording"]
    )
    fixed_s = median["1 recording"] - per_frame_s * frames["1 recording"]
    rows = []
    for name in CONFIGS:
        shards = 1 if name == "--workers 1" else (8 if "--shards 8" in name else 2)
        rows.append(
            [
                name,
                str(frames[name]),
                f"{median[name]:.1f} s",
                f"{frames[name] / median[name]:.1f}",
                f"{shards} × ≈ {fixed_s:.1f} s",
            ]
        )
    table = markdown_table(["configuration", "frames", "wall (median)", "frames/s", "fixed cost paid"], rows)
    print(machine_markdown(machine_info()))
    print(f"host MediaPipe speed before / after: {host_before:.1f} / {host_after:.1f} ms/frame")
    print(f"fixed cost of one conversion process: {fixed_s:.1f} s (from 1 and 2 recordings in one process)\n")
    print(table)
    save(
        "many_recordings",
        {"walls_s": walls, "frames": frames, "fixed_s": fixed_s, "host_ms": [host_before, host_after]},
    )
    shutil.rmtree(out, ignore_errors=True)


if __name__ == "__main__":
    main()
