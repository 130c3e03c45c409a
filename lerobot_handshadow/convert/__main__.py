"""``python -m lerobot_handshadow.convert``: RealSense recordings of your hand → SO-101 LeRobotDataset."""

from __future__ import annotations

import argparse
import dataclasses
import logging
import tempfile
from pathlib import Path

from lerobot_handshadow.console import configure_logging
from lerobot_handshadow.convert.dataset.fast_exit import exit_now
from lerobot_handshadow.convert.dataset.writer_process import warm_writer

logger = logging.getLogger("lerobot_handshadow.convert")

EPILOG = """\
examples:
  # one recording → one episode, stored under ~/.cache/huggingface/lerobot/user/pick_cube
  python -m lerobot_handshadow.convert --bag rec.bag --repo-id user/pick_cube --task "Pick up the cube"
  # every .bag in a folder, your own camera pose and IK settings, replace an earlier dataset
  python -m lerobot_handshadow.convert --bag recordings/ --repo-id user/pick_cube --root data/pick_cube \\
      --config configs/my_camera.yaml --overwrite
  # the built-in sample (a rendered hand doing a pick-and-place), no recording needed
  python -m lerobot_handshadow.convert --sample --repo-id local/handshadow_sample --root outputs/sample

  # camera named and encoded like a follower's lerobot-record datasets, to merge with them
  python -m lerobot_handshadow.convert --bag recordings/ --repo-id user/pick_cube --camera-key front \
      --vcodec libsvtav1

The dataset gets `action` and `observation.state` in the so101_follower's units (arm in degrees,
gripper 0-100), the colour video as observation.images.egocentric (or --camera-key), and
meta/handshadow/ with a quality report (quality.json, one PNG per episode), the per-frame
trajectories and the config used. observation.state is the previous action: the position a follower
replaying the actions stands at. LeRobot's dataset tools (lerobot-edit-dataset, aggregate_datasets)
leave meta/handshadow/ behind: python -m lerobot_handshadow.convert.reattach puts it back.
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m lerobot_handshadow.convert",
        description=__doc__.split(": ", 1)[1],
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    source = parser.add_argument_group("input")
    source.add_argument(
        "--bag",
        action="append",
        type=Path,
        default=[],
        metavar="PATH",
        help="RealSense SDK .bag file or a folder of them; repeat for several (one episode each)",
    )
    source.add_argument(
        "--landmarks",
        type=Path,
        default=None,
        metavar="FILE",
        help="use these landmarks (replay file, JSON or npz) instead of running MediaPipe; one --bag only",
    )
    source.add_argument(
        "--sample",
        action="store_true",
        help="convert the built-in sample recording (generated deterministically) instead",
    )
    out = parser.add_argument_group("output")
    out.add_argument("--repo-id", required=True, help="dataset id, e.g. user/pick_cube")
    out.add_argument(
        "--root", type=Path, default=None, help="dataset folder (default: $HF_LEROBOT_HOME/<repo-id>)"
    )
    out.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing dataset at --root once the new one is complete",
    )
    out.add_argument("--push-to-hub", action="store_true", help="upload with LeRobot's push_to_hub when done")
    opts = parser.add_argument_group("conversion")
    opts.add_argument(
        "--config",
        type=Path,
        default=None,
        help="YAML overriding any stage setting (see configs/default.yaml)",
    )
    opts.add_argument("--task", default=None, help="task text stored with every frame")
    opts.add_argument(
        "--fps", type=int, default=None, help="output frame rate (default: the colour stream's)"
    )
    opts.add_argument(
        "--camera-key",
        default=None,
        metavar="NAME",
        help="store the colour video as observation.images.NAME (default: egocentric); use your "
        "follower's camera name (e.g. front) to merge with lerobot-record datasets",
    )
    opts.add_argument(
        "--vcodec",
        default=None,
        metavar="CODEC",
        help="video codec: h264 (default), hevc or libsvtav1; another codec than the config's gets "
        "LeRobot's own quality and speed settings. LeRobot merges only datasets of one codec, and "
        "lerobot-record writes libsvtav1",
    )
    opts.add_argument(
        "--depth-video", action="store_true", help="also store the aligned depth as a LeRobot depth video"
    )
    opts.add_argument("--no-progress", action="store_true", help="no progress bars")
    opts.add_argument(
        "-v", "--verbose", action="store_true",
        help="debug logging, with the log lines of LeRobot, MediaPipe and other libraries",
    )
    return parser


def collect_bags(paths: list[Path]) -> list[Path]:
    """Expand folders into their ``*.bag`` files (sorted); every path must exist."""
    from lerobot_handshadow.convert.recording.bag_reader import RecordingError

    bags: list[Path] = []
    for path in paths:
        if path.is_dir():
            found = sorted(path.glob("*.bag"))
            if not found:
                raise RecordingError(f"{path}: folder contains no .bag files")
            bags.extend(found)
        elif path.exists():
            bags.append(path)
        else:
            raise RecordingError(f"{path}: no such file or folder")
    return bags


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    configure_logging(logging.DEBUG if args.verbose else logging.INFO)
    if bool(args.bag) == args.sample:
        build_parser().error("give --bag PATH (one or more) or --sample")
    if args.landmarks and (args.sample or len(args.bag) != 1):
        build_parser().error("--landmarks goes with exactly one --bag recording")
    with warm_writer(progress=not args.no_progress):  # the writer's LeRobot import overlaps all below
        return _convert(args)


def _convert(args: argparse.Namespace) -> int:
    """The conversion ``main`` asked for; the exit code."""
    import draccus

    from lerobot_handshadow.convert.config import load_config
    from lerobot_handshadow.convert.dataset.dataset_writer import default_root
    from lerobot_handshadow.convert.pipeline import convert_recordings
    from lerobot_handshadow.convert.quality import format_table

    try:
        config = load_config(args.config)
        if args.task:
            config.task = args.task
        if args.fps:
            config.fps = args.fps
        if args.depth_video:
            config.output.depth_video = True
        if args.camera_key:
            config.output = dataclasses.replace(config.output, camera_key=args.camera_key)  # validates
        if args.vcodec and args.vcodec != config.output.vcodec:
            config.output = dataclasses.replace(config.output, vcodec=args.vcodec, preset=None, crf=None)
        root = args.root or default_root(args.repo_id)
        with tempfile.TemporaryDirectory(prefix="handshadow-sample-") as tmp:
            if args.sample:
                from lerobot_handshadow.convert.sample.builtin import SampleConfig, write_sample_recording

                bags = [Path(tmp) / "handshadow_sample.bag"]
                logger.info("writing the built-in sample recording to %s", bags[0])
                sample = SampleConfig()
                write_sample_recording(bags[0], sample)
                names = [  # the temporary file is gone afterwards: say how to make it again
                    f"built-in sample (python -m lerobot_handshadow.convert.sample handshadow_sample.bag "
                    f"--duration-s {sample.duration_s:g})"
                ]
            else:
                bags = collect_bags(args.bag)
                names = None
                if args.landmarks and len(bags) != 1:
                    raise ValueError(
                        f"--landmarks {args.landmarks} is for one recording, got {len(bags)} bags"
                    )
            detector = None
            if args.landmarks:
                from lerobot_handshadow.convert.hands.replay_detector import ReplayDetector

                detector = ReplayDetector(args.landmarks)
            result = convert_recordings(
                bags,
                args.repo_id,
                root,
                config,
                overwrite=args.overwrite,
                push_to_hub=args.push_to_hub,
                progress=not args.no_progress,
                detector=detector,
                recording_names=names,
            )
    except KeyboardInterrupt:
        logger.error("interrupted: nothing was written")
        return 130
    except (OSError, ValueError, RuntimeError, draccus.utils.ParsingError) as err:
        logger.error("%s", err)
        return 1
    print(format_table(result.reports))
    print(
        f"\ndataset written to {result.root} ({len(result.reports)} episode(s)); "
        f"quality report in {result.root / 'meta' / 'handshadow'}"
    )
    return 0


if __name__ == "__main__":
    exit_now(main())
