"""``python -m lerobot_handshadow.convert``: RealSense recordings of your hand → SO-101 LeRobotDataset."""

from __future__ import annotations

import argparse
import dataclasses
import logging
import tempfile
from pathlib import Path
from typing import Any

from lerobot_handshadow.console import configure_logging
from lerobot_handshadow.convert.dataset.dataset_root import validate_repo_id
from lerobot_handshadow.convert.dataset.fast_exit import exit_now
from lerobot_handshadow.convert.dataset.writer_process import warm_writer
from lerobot_handshadow.convert.errors import Interrupted, stop_signals_interrupt

logger = logging.getLogger("lerobot_handshadow.convert")

EPILOG = """\
examples:
  # one recording → one episode, stored under ~/.cache/huggingface/lerobot/user/pick_cube
  python -m lerobot_handshadow.convert --bag rec.bag --repo-id user/pick_cube --task "Pick up the cube"
  # every .bag in a folder, your own camera pose and IK settings, replace an earlier dataset
  python -m lerobot_handshadow.convert --bag recordings/ --repo-id user/pick_cube --root data/pick_cube \\
      --config configs/my_camera.yaml --overwrite
  # hundreds of recordings: 2 shard tasks at once on this machine, or on a Slurm cluster; re-running
  # the same command after an interruption converts only the shards not finished
  python -m lerobot_handshadow.convert --bag recordings/ --repo-id user/ds --workers 2 --on-error skip
  python -m lerobot_handshadow.convert --bag recordings/ --repo-id user/ds --executor slurm \
      --workers 64 --shards 200 --slurm-partition cpu --logs-dir /shared/logs/ds
  # a ROS 2 bag as realsense-ros records it (folder, .mcap or .db3), or a frame folder (camera.yaml,
  # color/, depth/): the same command; ROS 2 topics are found automatically (config: recording.ros2)
  python -m lerobot_handshadow.convert --bag rosbag2_2026_01_01 --repo-id user/pick_cube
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
        help="recording: RealSense .bag, ROS 2 bag (.mcap, .db3 or its folder) or frame folder, or a folder "
        "of them; repeat for several (one episode each)",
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
    out.add_argument("--repo-id", required=True, help="dataset id namespace/name, e.g. user/pick_cube")
    out.add_argument(
        "--root", type=Path, default=None, help="dataset folder (default: $HF_LEROBOT_HOME/<repo-id>)"
    )
    out.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the LeRobot dataset at --root (one holding none of the inputs) in one step once the "
        "new one is complete; anything else there is never replaced",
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
        "--fps",
        type=_positive_int,
        default=None,
        help="output frame rate, at most the colour stream's (default: the colour stream's)",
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
    opts.add_argument(
        "--on-error",
        choices=["fail", "skip"],
        default="fail",
        help="a recording that cannot be converted fails the run (default), or is left out and listed "
        "in the quality report",
    )
    many = parser.add_argument_group("many recordings (sharded over datatrove tasks, then aggregated)")
    many.add_argument(
        "--workers", type=int, default=1, help="shard tasks at once (default 1: one process, no shards)"
    )
    many.add_argument("--shards", type=int, default=None, help="shard tasks in all (default: --workers)")
    many.add_argument(
        "--executor", choices=["local", "slurm"], default="local", help="run shards here, or submit to Slurm"
    )
    many.add_argument(
        "--logs-dir", type=Path, default=None, help="per-shard logs (default: <root>.logs beside the dataset)"
    )
    many.add_argument("--slurm-partition", default=None, help="Slurm partition (default: the cluster's)")
    many.add_argument("--slurm-cpus-per-task", type=int, default=2, help="cores per shard task (default 2)")
    many.add_argument("--slurm-mem-per-cpu-gb", type=int, default=2, help="memory per core in GB (default 2)")
    many.add_argument("--slurm-time", default="04:00:00", help="time limit per shard task (default 04:00:00)")
    many.add_argument("--slurm-job-name", default="handshadow", help="Slurm job name (default handshadow)")
    opts.add_argument("--no-progress", action="store_true", help="no progress bars")
    opts.add_argument(
        "-v", "--verbose", action="store_true",
        help="debug logging, with the log lines of LeRobot, MediaPipe and other libraries",
    )
    return parser


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number of frames per second") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} fps: give a rate of at least 1 (or leave --fps out)")
    return value


def collect_bags(paths: list[Path]) -> list[Path]:
    """Each path as a recording, or a folder of recordings expanded (sorted); every path must exist."""
    from lerobot_handshadow.convert.recording.sources import find_recordings

    return find_recordings(paths)


def main(argv: list[str] | None = None) -> int:
    """The command line; SIGINT, SIGTERM and SIGHUP stop it cleanly (exit code 128 + signal)."""
    with stop_signals_interrupt():
        try:
            return _main(argv)
        except KeyboardInterrupt as err:  # before the conversion started: nothing exists yet
            by = str(err) or "SIGINT"
            logger.error("interrupted (%s) before the conversion started: nothing was written", by)
            return err.exit_code if isinstance(err, Interrupted) else 130


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(logging.DEBUG if args.verbose else logging.INFO)
    if bool(args.bag) == args.sample:
        parser.error("give --bag PATH (one or more) or --sample")
    if args.landmarks and (args.sample or len(args.bag) != 1):
        parser.error("--landmarks goes with exactly one --bag recording")
    try:
        validate_repo_id(args.repo_id)
    except ValueError as err:
        parser.error(str(err))
    with warm_writer(progress=not args.no_progress):  # the writer's LeRobot import overlaps all below
        return _convert(args)


def _convert(args: argparse.Namespace) -> int:
    """The conversion ``main`` asked for; the exit code."""
    import draccus

    from lerobot_handshadow.convert.config import load_config
    from lerobot_handshadow.convert.dataset.dataset_root import default_root
    from lerobot_handshadow.convert.pipeline import convert_recordings
    from lerobot_handshadow.convert.quality import format_skipped, format_table

    root: Path | None = None
    try:
        config = load_config(args.config)
        if args.task:
            config.task = args.task
        if args.fps is not None:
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
            if args.workers > 1 or args.executor == "slurm":
                result = _convert_sharded(args, bags, root, config)
                if result is None:
                    return 0  # submitted to Slurm
            else:
                result = convert_recordings(
                    bags,
                    args.repo_id,
                    root,
                    config,
                    overwrite=args.overwrite,
                    push_to_hub=args.push_to_hub,
                    progress=not args.no_progress,
                    detector=detector,
                    on_error=args.on_error,
                    inputs=[args.landmarks] if args.landmarks else [],
                    recording_names=names,
                )
    except KeyboardInterrupt as err:
        logger.error("%s", _interrupted_message(err, root, args.overwrite))
        return err.exit_code if isinstance(err, Interrupted) else 130
    except (OSError, ValueError, RuntimeError, draccus.utils.ParsingError) as err:
        logger.error("%s", err)
        return 1
    print(format_table(result.reports))
    if result.skipped:
        print(format_skipped(result.skipped))
    print(
        f"\ndataset written to {result.root} ({len(result.reports)} episode(s)); "
        f"quality report in {result.root / 'meta' / 'handshadow'}"
    )
    return 0


def _convert_sharded(args: argparse.Namespace, bags: list[Path], root: Path, config: Any) -> Any:
    """``--workers`` / ``--executor slurm``: the recordings over datatrove shard tasks."""
    from lerobot_handshadow.convert.distributed import SlurmOptions, convert_distributed

    if args.landmarks or args.push_to_hub:
        raise ValueError("--landmarks and --push-to-hub go with a single-process run (--workers 1)")
    slurm = SlurmOptions(
        partition=args.slurm_partition,
        cpus_per_task=args.slurm_cpus_per_task,
        mem_per_cpu_gb=args.slurm_mem_per_cpu_gb,
        time=args.slurm_time,
        job_name=args.slurm_job_name,
    )
    return convert_distributed(
        bags, args.repo_id, root, config, workers=args.workers, shards=args.shards, on_error=args.on_error,
        overwrite=args.overwrite, progress=not args.no_progress, logs=args.logs_dir, executor=args.executor,
        slurm=slurm, verbose=args.verbose,
    )


def _interrupted_message(err: KeyboardInterrupt, root: Path | None, overwrite: bool) -> str:
    """What an interruption left on disk."""
    by = f"interrupted ({err})" if isinstance(err, Interrupted) else "interrupted"
    if isinstance(err, Interrupted) and err.written is not None:
        return f"{by} after the dataset was complete: it is in place at {err.written}"
    if root is None:
        return f"{by}: nothing was written"
    kept = "an existing dataset there is unchanged" if overwrite else "nothing was created there"
    return f"{by}: no dataset was written to {root} ({kept}; this run's partial files were removed)"


if __name__ == "__main__":
    exit_now(main())
