"""Read a converted episode: its actions (LeRobot), its quality report and per-frame trajectory (ours).

    python examples/read_episode.py --root outputs/my_dataset [--episode 0]

``action`` is in the so101_follower's units (arm degrees, 0 = mid-range; gripper 0-100, 100 =
open). ``meta/handshadow/quality.json`` holds the report printed by the converter, and
``meta/handshadow/episode_NNNNNN.npz`` every per-frame result (landmarks, targets, IK errors).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_handshadow.convert.retarget.trajectory import Trajectory


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, required=True, help="the converted dataset's folder")
    parser.add_argument("--repo-id", default="local/my_dataset")
    parser.add_argument("--episode", type=int, default=0)
    args = parser.parse_args()

    dataset = LeRobotDataset(args.repo_id, root=args.root, episodes=[args.episode])
    actions = np.stack([np.asarray(row) for row in dataset.hf_dataset["action"]])
    names = dataset.features["action"]["names"]
    print(f"episode {args.episode}: {len(actions)} frames at {dataset.fps} fps")
    for k, name in enumerate(names):
        print(f"  {name:18s} min {actions[:, k].min():8.2f}  max {actions[:, k].max():8.2f}")

    meta = args.root / "meta" / "handshadow"
    report = json.loads((meta / "quality.json").read_text())[args.episode]
    print(f"valid-target rate {report['valid_target_rate']:.1%}, "
          f"IK position error mean {report['ik_position_error_mm_mean']:.2f} mm, "
          f"held frames {report['held_frames']}")

    traj = Trajectory.load(meta / f"episode_{args.episode:06d}.npz")
    kept = np.flatnonzero(traj.keep)
    tool_base_m = traj.target_pose_base[kept, :3, 3]
    print(f"requested tool point (base frame, m), first frame: {np.round(tool_base_m[0], 3).tolist()}")


if __name__ == "__main__":
    main()
