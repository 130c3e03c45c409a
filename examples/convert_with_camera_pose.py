"""Convert a recording from Python with your own camera pose.

    python examples/convert_with_camera_pose.py REC.bag --root outputs/my_dataset

The camera pose is given as position + look-at point in the SO-101 base frame (x forward, y left,
z up, metres); every other setting keeps its default (``configs/default.yaml``). Without a
recording (``--sample``) it converts the built-in rendered sample.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from lerobot_handshadow.convert.camera_pose.extrinsics import CameraPoseConfig
from lerobot_handshadow.convert.config import ConvertConfig
from lerobot_handshadow.convert.pipeline import convert_recordings
from lerobot_handshadow.convert.quality import format_table
from lerobot_handshadow.convert.sample.builtin import SampleConfig, write_sample_recording


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path, nargs="?", help="RealSense .bag (omit with --sample)")
    parser.add_argument("--sample", action="store_true", help="convert a 2 s built-in sample instead")
    parser.add_argument("--root", type=Path, required=True, help="dataset folder to create")
    parser.add_argument("--repo-id", default="local/my_dataset")
    args = parser.parse_args()

    config = ConvertConfig(task="Pick up the cube and place it in the box")
    # The paper's stand: 47.5 cm above the table, 3.4 cm in front of and 15.6 cm left of the base,
    # looking forward and 50° down (REFERENCE §4). Measure yours, or use a camera YAML preset.
    config.camera = CameraPoseConfig(position_m=(0.034, 0.156, 0.475), look_at_m=(0.432, 0.156, 0.0))

    with tempfile.TemporaryDirectory() as tmp:
        if args.sample:
            bag = Path(tmp) / "sample.bag"
            write_sample_recording(bag, SampleConfig(duration_s=2.0))
        elif args.bag is None:
            parser.error("give a .bag or --sample")
        else:
            bag = args.bag
        result = convert_recordings([bag], args.repo_id, args.root, config, progress=False)
    print(format_table(result.reports))
    print(f"dataset written to {result.root}")


if __name__ == "__main__":
    main()
