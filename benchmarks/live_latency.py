"""Live shadowing latency on this machine: camera frame → follower action, per stage.

The rendered sample (default 10 s, 640×480 at 30 fps; ``--bag`` for another SDK-playable recording)
is played back by the RealSense SDK in real time into ``handshadow_live`` with MediaPipe (the
converter's default detector configuration, one hand), while ``get_action`` is called at 30 Hz as
``lerobot-record`` does. Reported: per-stage median and p90 (ms) from the frame's arrival on the host
to its action (``wait`` = the frame's age when the processing thread picks it up, ``total`` = arrival
→ action ready), frames processed and dropped, the achieved action rate (frames turned into actions
per second), and how long ``get_action`` blocked (at most half a period by design). Prints a markdown
table and writes ``outputs/bench/live_latency.json``.

    .venv/bin/python benchmarks/live_latency.py [--bag PATH] [--seconds 10]
"""

from __future__ import annotations

import argparse
import logging
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_common import machine_info, machine_markdown, markdown_table, sample_bag, write_json

from lerobot_handshadow.live.config_handshadow_live import HandshadowLiveConfig
from lerobot_handshadow.live.handshadow_live import HandshadowLive
from lerobot_handshadow.live.pipeline import STAGES

FPS = 30


def run(bag: Path, seconds: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        setup = Path(tmp) / "setup.yaml"
        setup.write_text("camera: {preset: paper_stand}\n")  # the sample's stand
        teleop = HandshadowLive(HandshadowLiveConfig(
            config=str(setup), bag=str(bag), fps=FPS, calibration_dir=Path(tmp), id="bench", log_every_s=0.0,
        ))
        teleop.connect()
        call_s, states = [], []
        try:
            start = time.perf_counter()
            for k in range(round(seconds * FPS)):
                t0 = time.perf_counter()
                teleop.get_action()
                call_s.append(time.perf_counter() - t0)
                states.append(teleop.state)
                time.sleep(max(0.0, (k + 1) / FPS - (time.perf_counter() - start)))
        finally:
            teleop.disconnect()
    latency = teleop.latency
    with_hand = sum(s.action is not None for s in teleop.samples)
    return {
        "bag": str(bag),
        "stages_ms": {k: {"median": m, "p90": p} for k, (m, p) in latency.summary().items()},
        "frames_processed": latency.processed,
        "frames_dropped": latency.dropped,
        "frames_with_action": with_hand,
        "action_rate_hz": latency.action_rate_hz,
        "get_action_ms": {q: float(np.percentile(call_s, p) * 1e3) for q, p in (("median", 50), ("p90", 90),
                                                                                ("max", 100))},
        "calls_engaged": states.count("engaged"),
        "calls": len(states),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bag", type=Path, default=None,
                        help="an SDK-playable .bag (default: the rendered sample)")
    parser.add_argument("--seconds", type=float, default=10.0, help="length of the sample / of the run")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    bag = args.bag or sample_bag(args.seconds)
    result = run(bag, args.seconds + 0.5)
    info = machine_info()
    rows = [[stage, f"{result['stages_ms'][stage]['median']:.1f}", f"{result['stages_ms'][stage]['p90']:.1f}"]
            for stage in STAGES if stage in result["stages_ms"]]
    print(machine_markdown(info))
    print(markdown_table(["stage", "median ms", "p90 ms"], rows))
    g = result["get_action_ms"]
    print(f"\n{result['frames_processed']} frames processed ({result['frames_with_action']} with a hand "
          f"action), {result['frames_dropped']} dropped; {result['action_rate_hz']:.1f} actions/s; "
          f"get_action blocked median {g['median']:.1f} / p90 {g['p90']:.1f} / max {g['max']:.1f} ms; "
          f"engaged in {result['calls_engaged']}/{result['calls']} calls")
    print("wrote", write_json("live_latency", result))


if __name__ == "__main__":
    main()
