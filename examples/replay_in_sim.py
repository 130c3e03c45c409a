"""Replay one converted episode on the simulated SO-101 (PyBullet) from Python, no LeRobot CLI.

    python examples/replay_in_sim.py --root outputs/my_dataset [--episode 0]

The same two plugins ``lerobot-record --robot.type=so101_sim --teleop.type=handshadow`` uses: the
teleoperator hands out the converted actions (after its lead-in), the simulated follower executes
them. The simulated arm starts at the episode's first action (a real arm does not: there the
teleoperator's lead-in and ``--robot.max_relative_target`` bring it there slowly). It prints how
far the simulated joints are from the commanded ones.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from lerobot_handshadow.robot.config_handshadow import HandshadowConfig
from lerobot_handshadow.robot.config_so101_sim import SO101SimConfig
from lerobot_handshadow.robot.handshadow import Handshadow
from lerobot_handshadow.robot.so101_sim import SO101Sim


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, required=True, help="the converted dataset's folder")
    parser.add_argument("--repo-id", default="local/my_dataset")
    parser.add_argument("--episode", type=int, default=0)
    parser.add_argument("--fps", type=int, default=30, help="the converted dataset's fps")
    args = parser.parse_args()

    teleop = Handshadow(HandshadowConfig(repo_id=args.repo_id, root=str(args.root),
                                         episodes=[args.episode], fps=args.fps, lead_in_s=0.5))
    teleop.connect()
    first_action = [float(v) for v in teleop.programme[0]]
    robot = SO101Sim(SO101SimConfig(fps=args.fps, cameras={}, initial_action=first_action))
    robot.connect()
    try:
        errors_deg = []
        for _ in range(len(teleop.programme)):
            sent = robot.send_action(teleop.get_action())
            observed = robot.get_observation()
            errors_deg.append([abs(observed[key] - sent[key]) for key in sent if key != "gripper.pos"])
        errors_deg = np.asarray(errors_deg)
        print(f"{len(errors_deg)} frames replayed in so101_sim ({teleop.duration_s:.1f} s); "
              f"arm joints within {np.median(errors_deg):.3f}° (median), {errors_deg.max():.3f}° (max) "
              "of the commanded ones one frame later")
    finally:
        robot.disconnect()
        teleop.disconnect()


if __name__ == "__main__":
    main()
