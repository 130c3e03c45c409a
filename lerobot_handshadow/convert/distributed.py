"""Many recordings: sharded conversion on datatrove executors, merged with LeRobot's aggregation.

``python -m lerobot_handshadow.convert --bag recordings/ --repo-id user/ds --workers 2`` (local
processes) or ``--executor slurm`` (a cluster) cut the sorted recordings into ``shards`` contiguous
blocks. datatrove (what LeRobot itself ports large datasets with) runs one task per shard; each
task converts its block in a fresh Python process with the single-process pipeline, into
``<work>/shards/rank_NNNNN`` (a LeRobotDataset with our ``meta/handshadow``), and records its
result in ``rank_NNNNN.json``. Then :func:`aggregate_shards` merges the shards in rank order with
``lerobot.datasets.aggregate.aggregate_datasets`` (and renumbers our per-episode files) into
``--root``, atomically like a single-process run, and removes the work folder.

The work folder ``<root's parent>/.<root's name>.shards`` holds the manifest (recordings,
settings) and the finished shards, so re-running the same command after an interruption or a
failure converts only the shards not finished; datatrove's completion records (in the logs
folder) say the same for its own tasks. Episode order is the sorted recording list's, whatever
the number of workers.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import shutil
import subprocess
import sys
import threading
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from tqdm import tqdm

from lerobot_handshadow.convert import quality
from lerobot_handshadow.convert.config import ConvertConfig, dump_config
from lerobot_handshadow.convert.dataset.dataset_root import (
    OutputError,
    atomic_dataset_root,
    check_root,
    validate_repo_id,
)
from lerobot_handshadow.convert.errors import ConversionError, NoEpisodeError
from lerobot_handshadow.convert.pipeline import HANDSHADOW_META, ConversionResult, OnError, convert_recordings
from lerobot_handshadow.convert.reattach import EPISODES_FILE

logger = logging.getLogger(__name__)

MANIFEST = "manifest.json"
SHARDS = "shards"


@dataclass(frozen=True)
class SlurmOptions:
    """``sbatch`` settings of the shard tasks (the aggregation job takes one task of the same)."""

    partition: str | None = None
    """Slurm partition (a CPU partition; no GPU is used). ``None``: the cluster's default."""
    cpus_per_task: int = 2
    """CPU cores per shard task: MediaPipe uses one per detector (``observe.detect_workers``)."""
    mem_per_cpu_gb: int = 2
    time: str = "04:00:00"
    """Time limit of one shard task (HH:MM:SS)."""
    job_name: str = "handshadow"
    qos: str = "normal"
    sbatch_args: dict[str, str] = field(default_factory=dict)
    """Further ``#SBATCH`` options, e.g. ``{"account": "my_lab"}``."""


@dataclass(frozen=True)
class ShardJob:
    """Everything a shard task needs: written once to the work folder as its manifest."""

    bags: list[str]
    """Absolute paths of the recordings, sorted: episode ``k`` of the dataset is ``bags[k]``."""
    repo_id: str
    config_yaml: str
    on_error: OnError
    shards: int

    def recordings_of(self, rank: int) -> list[str]:
        """Shard ``rank``'s contiguous block of :attr:`bags` (blocks differ in size by at most one)."""
        blocks = np.array_split(np.arange(len(self.bags)), self.shards)
        return [self.bags[i] for i in blocks[rank]]


@dataclass
class ShardResult:
    """What one shard task wrote (``rank_NNNNN.json``)."""

    rank: int
    recordings: list[str]
    episodes: int
    frames: int
    skipped: list[quality.SkippedRecording]


def work_folder(root: Path) -> Path:
    """The hidden folder beside ``root`` that holds the manifest and the finished shards."""
    return root.parent / f".{root.name}.shards"


def default_logs_folder(root: Path) -> Path:
    """Per-shard logs and datatrove's completion records, kept beside ``root`` after the run."""
    return root.parent / f"{root.name}.logs"


def _shard_root(work: Path, rank: int) -> Path:
    return work / SHARDS / f"rank_{rank:05d}"


def _result_path(work: Path, rank: int) -> Path:
    return work / SHARDS / f"rank_{rank:05d}.json"


def load_result(work: Path, rank: int) -> ShardResult | None:
    path = _result_path(work, rank)
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    data["skipped"] = [quality.SkippedRecording(**s) for s in data["skipped"]]
    return ShardResult(**data)


def prepare_work_folder(work: Path, job: ShardJob) -> None:
    """Create ``work`` with ``job``'s manifest, or keep an earlier run's for the same job (resume).

    An earlier run's shards for other recordings or settings are removed: only its manifest tells
    the folder is ours, and nothing else is ever removed.
    """
    manifest = work / MANIFEST
    if manifest.is_file():
        if json.loads(manifest.read_text()) == asdict(job):
            done = sum(load_result(work, rank) is not None for rank in range(job.shards))
            logger.info("resuming %s: %d of %d shards already converted", work, done, job.shards)
            return
        logger.warning("%s: an interrupted conversion of other recordings or settings; starting over", work)
        shutil.rmtree(work / SHARDS, ignore_errors=True)
        manifest.unlink()
    elif work.exists() and any(work.iterdir()):
        raise OutputError(f"{work} exists but is not a conversion's work folder (no {MANIFEST}); remove it")
    (work / SHARDS).mkdir(parents=True, exist_ok=True)
    tmp = manifest.with_suffix(".tmp")
    tmp.write_text(json.dumps(asdict(job), indent=2))
    tmp.rename(manifest)


def run_shard(work: Path, rank: int) -> ShardResult:
    """Convert shard ``rank`` of the job in ``work`` (in this process), unless it is already done."""
    from lerobot_handshadow.convert.config import load_config_text

    done = load_result(work, rank)
    if done is not None:
        logger.info("shard %d: already converted (%d episodes)", rank, done.episodes)
        return done
    job = ShardJob(**json.loads((work / MANIFEST).read_text()))
    bags = job.recordings_of(rank)
    out = _shard_root(work, rank)
    # A killed earlier attempt's partial folder is removed by the conversion itself; a dataset it
    # finished but did not record is converted again (overwrite: replaced only once complete).
    result = ShardResult(rank, bags, 0, 0, [])
    if bags:
        try:
            converted = convert_recordings(
                [Path(b) for b in bags],
                f"{job.repo_id}_shard_{rank:05d}",
                out,
                load_config_text(job.config_yaml),
                overwrite=out.exists(),
                progress=False,
                on_error=job.on_error,
            )
            result.episodes = len(converted.reports)
            result.frames = sum(r.frames_kept for r in converted.reports)
            result.skipped = converted.skipped
        except NoEpisodeError as err:
            if job.on_error == "fail":
                raise
            result.skipped = err.skipped  # every recording of this shard was left out
    tmp = _result_path(work, rank).with_suffix(".tmp")
    tmp.write_text(json.dumps(asdict(result), indent=2))
    tmp.rename(_result_path(work, rank))
    return result


def _shard_step(work: Path, logs: Path) -> Any:
    """The datatrove ``PipelineStep`` of one shard task: :func:`run_shard` in a fresh interpreter.

    A fresh process, not the executor's own worker, because datatrove's pool workers are daemonic
    and the converter starts its dataset writer as a child process.
    """
    from datatrove.pipeline.base import PipelineStep

    class ConvertShard(PipelineStep):
        name = "handshadow shard"
        type = "CONVERT"

        def __init__(self, work: str, logs: str) -> None:
            super().__init__()
            self.work, self.logs = work, logs

        def run(self, data: Any = None, rank: int = 0, world_size: int = 1) -> None:
            from loguru import logger as task_log

            # datatrove's task logger also writes to the console: keep only its file (same path)
            task_log.remove()
            task_log.add(Path(self.logs) / "logs" / f"task_{rank:05d}.log", level="DEBUG")

            entry = "lerobot_handshadow.convert.distributed"
            cmd = [sys.executable, "-m", entry, "shard", self.work, str(rank)]
            done = subprocess.run(cmd, capture_output=True, text=True, check=False)
            for line in (done.stdout + done.stderr).splitlines():
                task_log.info(line)
            if done.returncode != 0:
                errors = [line for line in done.stderr.splitlines() if " ERROR " in line]
                raise ConversionError(f"shard {rank} failed: {errors[-1] if errors else done.stderr[-500:]}")

    return ConvertShard(str(work), str(logs))


def _aggregate_step(work: Path, root: Path, overwrite: bool) -> Any:
    """The datatrove ``PipelineStep`` of the aggregation job (Slurm: runs after every shard task)."""
    from datatrove.pipeline.base import PipelineStep

    class AggregateShards(PipelineStep):
        name = "handshadow aggregate"
        type = "AGGREGATE"

        def __init__(self, work: str, root: str, overwrite: bool) -> None:
            super().__init__()
            self.work, self.root, self.overwrite = work, root, overwrite

        def run(self, data: Any = None, rank: int = 0, world_size: int = 1) -> None:
            aggregate_shards(Path(self.work), Path(self.root), self.overwrite, log=None)

    return AggregateShards(str(work), str(root), overwrite)


@contextlib.contextmanager
def _quiet_third_party(verbose: bool, logs: Path) -> Iterator[None]:
    """datatrove logs through loguru to stderr: into ``logs/main.log`` instead (and stderr if verbose)."""
    from loguru import logger as loguru_logger

    loguru_logger.remove()
    logs.mkdir(parents=True, exist_ok=True)
    sink = loguru_logger.add(logs / "main.log", level="DEBUG")
    if verbose:
        loguru_logger.add(sys.stderr, level="INFO")
    try:
        yield
    finally:
        with contextlib.suppress(ValueError):  # datatrove may have replaced the handlers
            loguru_logger.remove(sink)


def convert_distributed(
    bags: list[Path],
    repo_id: str,
    root: Path,
    config: ConvertConfig,
    workers: int,
    shards: int | None = None,
    on_error: OnError = "fail",
    overwrite: bool = False,
    progress: bool = True,
    logs: Path | None = None,
    executor: str = "local",
    slurm: SlurmOptions | None = None,
    verbose: bool = False,
) -> ConversionResult | None:
    """Convert ``bags`` over ``shards`` datatrove tasks (default: one per worker) into ``root``.

    ``executor="local"`` runs ``workers`` tasks at a time on this machine and returns the result;
    ``"slurm"`` submits the shard tasks and a dependent aggregation job, and returns ``None`` (the
    dataset appears at ``root`` when the aggregation job ends).
    """
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    bags = sorted(Path(b).resolve() for b in bags)
    shards = min(shards or workers, len(bags))
    if shards < 1:
        raise ValueError(f"--shards must be >= 1, got {shards}")
    validate_repo_id(repo_id)
    root = check_root(root, overwrite, bags)
    logs = logs or default_logs_folder(root)
    if executor == "local" and workers > 1:  # the tasks share this machine's cores
        cores = os.cpu_count() or 1
        detect_workers = max(1, min(config.observe.detect_workers, cores // workers))
        if detect_workers != config.observe.detect_workers:
            from dataclasses import replace

            logger.info("%d workers on %d cores: %d detector(s) per shard", workers, cores, detect_workers)
            config.observe = replace(config.observe, detect_workers=detect_workers)
    work = work_folder(root)
    job = ShardJob([str(b) for b in bags], repo_id, dump_config(config), on_error, shards)
    with _locked(work):
        prepare_work_folder(work, job)
        return _run(work, root, job, workers, overwrite, progress, logs, executor, slurm, verbose)


@contextlib.contextmanager
def _locked(work: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``work`` (created if needed): one conversion per work folder."""
    import fcntl

    work.mkdir(parents=True, exist_ok=True)
    fd = os.open(work, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputError(f"another conversion is using {work}; wait for it to end") from None
        yield
    finally:
        os.close(fd)


def _run(
    work: Path,
    root: Path,
    job: ShardJob,
    workers: int,
    overwrite: bool,
    progress: bool,
    logs: Path,
    executor: str,
    slurm: SlurmOptions | None,
    verbose: bool,
) -> ConversionResult | None:
    """Run (local) or submit (Slurm) the shard tasks and the aggregation of ``job``."""
    with _quiet_third_party(verbose, logs):
        if executor == "slurm":
            with _stderr_to(None if verbose else logs / "main.log"):
                ids = _submit_slurm(work, root, overwrite, job, workers, logs, slurm or SlurmOptions())
            logger.info(
                "submitted %d shard task(s) (job %s) and the aggregation (job %s); the dataset appears at "
                "%s when it ends; logs in %s",
                job.shards,
                *ids,
                root,
                logs,
            )
            return None
        if executor != "local":
            raise ValueError(f"--executor must be local or slurm, got {executor!r}")
        quiet = None if verbose else logs / "main.log"
        _run_local(work, job, workers, logs, progress, quiet)
        return aggregate_shards(work, root, overwrite, quiet)


def _run_local(
    work: Path, job: ShardJob, workers: int, logs: Path, progress: bool, quiet: Path | None
) -> None:
    from datatrove.executor import LocalPipelineExecutor

    executor = LocalPipelineExecutor(
        pipeline=[_shard_step(work, logs / "convert")],
        tasks=job.shards,
        workers=min(workers, job.shards),
        logging_dir=str(logs / "convert"),
        skip_completed=True,
    )
    failure: list[BaseException] = []

    def run() -> None:
        try:
            executor.run()
        except BaseException as err:  # reported by the caller's thread
            failure.append(err)

    with _stderr_to(quiet) as console:
        thread = threading.Thread(target=run, name="handshadow-shards", daemon=True)
        thread.start()
        _follow(thread, work, job, console, progress)
    if failure:
        err = failure[0]
        raise ConversionError(
            f"{err} (per-shard logs in {logs / 'convert' / 'logs'}; re-run the same "
            "command to convert only the shards not finished)"
        ) from None


def _follow(thread: threading.Thread, work: Path, job: ShardJob, console: TextIO, progress: bool) -> None:
    """One bar over the recordings (and frames) of finished shards, until ``thread`` ends."""
    with tqdm(total=len(job.bags), desc="recordings", unit="rec", disable=not progress, file=console) as bar:
        while thread.is_alive():
            thread.join(1.0)
            done = [r for r in (load_result(work, rank) for rank in range(job.shards)) if r is not None]
            bar.n = sum(len(r.recordings) for r in done)
            bar.set_postfix(frames=sum(r.frames for r in done), shards=f"{len(done)}/{job.shards}")
            bar.refresh()


def _submit_slurm(
    work: Path, root: Path, overwrite: bool, job: ShardJob, workers: int, logs: Path, options: SlurmOptions
) -> tuple[str, str]:
    """Submit the shard tasks and the dependent aggregation job; their Slurm job ids."""
    from datatrove.executor.slurm import SlurmPipelineExecutor

    common = dict(
        time=options.time,
        partition=options.partition or _default_partition(),
        cpus_per_task=options.cpus_per_task,
        mem_per_cpu_gb=options.mem_per_cpu_gb,
        qos=options.qos,
        sbatch_args=dict(options.sbatch_args),
        env_command=f"export PATH={Path(sys.executable).parent}:$PATH",
        mail_type="NONE",
    )
    shards = SlurmPipelineExecutor(
        pipeline=[_shard_step(work, logs / "convert")],
        tasks=job.shards,
        workers=workers,
        job_name=options.job_name,
        logging_dir=str(logs / "convert"),
        **common,
    )
    aggregate = SlurmPipelineExecutor(
        pipeline=[_aggregate_step(work, root, overwrite)],
        tasks=1,
        job_name=f"{options.job_name}_aggregate",
        logging_dir=str(logs / "aggregate"),
        depends=shards,
        **common,
    )
    aggregate.run()  # submits its dependency first
    return shards.job_id, aggregate.job_id


def _default_partition() -> str:
    """The cluster's default partition (``sinfo`` marks it with ``*``)."""
    try:
        names = subprocess.run(["sinfo", "-h", "-o", "%P"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as err:
        raise ConversionError(f"sinfo failed ({err}): give --slurm-partition") from None
    default = [name.rstrip("*") for name in names.split() if name.endswith("*")]
    if not default:
        raise ConversionError(f"Slurm has no default partition ({names.split()}): give --slurm-partition")
    return default[0]


def aggregate_shards(work: Path, root: Path, overwrite: bool, log: Path | None = None) -> ConversionResult:
    """Merge the finished shards of ``work`` in rank order into ``root`` (atomically); remove ``work``.

    ``log``: a file for what LeRobot and FFmpeg print meanwhile (``None``: the console).
    """
    from lerobot.datasets.aggregate import aggregate_datasets

    job = ShardJob(**json.loads((work / MANIFEST).read_text()))
    results = [load_result(work, rank) for rank in range(job.shards)]
    missing = [rank for rank, r in enumerate(results) if r is None]
    if missing:
        raise ConversionError(f"shards {missing} of {work} are not converted; re-run the conversion")
    finished = [r for r in results if r is not None]
    skipped = [s for r in finished for s in r.skipped]
    with_episodes = [r for r in finished if r.episodes]
    if not with_episodes:
        raise NoEpisodeError(f"none of the {len(job.bags)} recordings gave an episode", skipped)
    quiet = contextlib.ExitStack()
    quiet.enter_context(_stderr_to(log))
    quiet.enter_context(_logger_level("lerobot", logging.WARNING))
    with atomic_dataset_root(root, overwrite, [Path(b) for b in job.bags]) as folder, quiet:
        staging = folder.dataset
        aggregate_datasets(
            [f"{job.repo_id}_shard_{r.rank:05d}" for r in with_episodes],
            job.repo_id,
            roots=[_shard_root(work, r.rank) for r in with_episodes],
            aggr_root=staging,
        )
        reports = _merge_metadata([_shard_root(work, r.rank) for r in with_episodes], staging, skipped)
    shutil.rmtree(work, ignore_errors=True)
    return ConversionResult(root=root, reports=reports, skipped=skipped)


@contextlib.contextmanager
def _logger_level(name: str, level: int) -> Iterator[None]:
    log = logging.getLogger(name)
    previous = log.level
    log.setLevel(max(level, log.getEffectiveLevel()))
    try:
        yield
    finally:
        log.setLevel(previous)


@contextlib.contextmanager
def _stderr_to(log: Path | None) -> Iterator[TextIO]:
    """File descriptor 2 appended to ``log`` (``None``: unchanged) for the block, which gets a stream
    to the real stderr for our own progress bar.

    The executor's worker processes, LeRobot's aggregation bars and FFmpeg's muxer all write to fd 2
    directly, whatever Python's logging says.
    """
    if log is None:
        yield sys.stderr
        return
    sys.stderr.flush()
    saved = os.dup(2)
    target = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    console = os.fdopen(os.dup(saved), "w")
    os.dup2(target, 2)
    os.close(target)
    try:
        yield console
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)
        console.close()


def _merge_metadata(
    shard_roots: list[Path], staging: Path, skipped: list[quality.SkippedRecording]
) -> list[quality.EpisodeQuality]:
    """Our ``meta/handshadow`` of the shards, episodes renumbered in shard order (per-episode files,
    ``quality.json`` and ``episodes.json`` entries)."""
    meta = staging / HANDSHADOW_META
    meta.mkdir(parents=True, exist_ok=True)
    reports: list[dict] = []
    episodes: list[dict] = []
    recordings: list[str] = []
    for shard in shard_roots:
        source = shard / HANDSHADOW_META
        shard_reports = json.loads((source / "quality.json").read_text())
        for j, entry in enumerate(shard_reports):
            k = len(reports)
            for suffix in (".npz", ".png"):
                if (source / f"episode_{j:06d}{suffix}").is_file():
                    shutil.copy2(source / f"episode_{j:06d}{suffix}", meta / f"episode_{k:06d}{suffix}")
            reports.append({**entry, "episode_index": k})
        offset = len(episodes)
        episodes += [
            {**entry, "episode_index": offset + j}
            for j, entry in enumerate(json.loads((source / EPISODES_FILE).read_text()))
        ]
        recordings += (source / "recordings.txt").read_text().splitlines()
    first = shard_roots[0] / HANDSHADOW_META
    for name in ("camera.json", "config.yaml"):
        shutil.copy2(first / name, meta / name)
    (meta / "quality.json").write_text(json.dumps(reports, indent=2))
    (meta / EPISODES_FILE).write_text(json.dumps(episodes, indent=2))
    (meta / "recordings.txt").write_text("\n".join(recordings) + "\n")
    quality.save_skipped(skipped, meta / "skipped.json")
    return quality.load_reports(meta / "quality.json")


def main(argv: list[str] | None = None) -> int:
    """``python -m lerobot_handshadow.convert.distributed shard WORK RANK``: one shard task."""
    parser = argparse.ArgumentParser(prog="python -m lerobot_handshadow.convert.distributed")
    parser.add_argument("what", choices=["shard"])
    parser.add_argument("work", type=Path)
    parser.add_argument("rank", type=int)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        result = run_shard(args.work, args.rank)
    except (OSError, ValueError, RuntimeError) as err:
        logger.error("%s", err)
        return 1
    logger.info(
        "shard %d: %d episode(s), %d frames, %d skipped",
        args.rank,
        result.episodes,
        result.frames,
        len(result.skipped),
    )
    return 0


if __name__ == "__main__":
    from lerobot_handshadow.convert.dataset.fast_exit import exit_now

    exit_now(main())
