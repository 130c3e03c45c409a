"""Many recordings: ``--workers`` / ``--executor slurm`` through datatrove, merged by LeRobot's aggregation.

Real processes throughout: the converter's command line, datatrove's executors, the real
MediaPipe model on rendered recordings, LeRobot's ``aggregate_datasets`` and dataset loader, and a
real single-node Slurm (``slurmctld`` + ``slurmd`` on localhost, started by the test).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lerobot_handshadow.convert.recording.bag_writer import write_prefix
from lerobot_handshadow.convert.sample.builtin import SampleConfig, write_sample_recording

DURATIONS_S = (1.0, 1.2, 1.4, 1.6, 1.8, 2.0)
"""Six recordings of different lengths, so that a wrong episode order shows in the frame counts."""

CONFIG = "observe: {detect_workers: 1}\n"
"""One MediaPipe tracker per conversion: the track is then the sequential one, so runs with any
number of workers must give the same actions bit for bit."""


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of six recordings: prefixes of one rendered 2 s sample (rendered once)."""
    work = tmp_path_factory.mktemp("many")
    full = work / "full.bag"
    write_sample_recording(full, SampleConfig(duration_s=max(DURATIONS_S)))
    folder = work / "recordings"
    folder.mkdir()
    for k, duration in enumerate(DURATIONS_S):
        write_prefix(full, folder / f"take_{k}.bag", duration)
    (work / "config.yaml").write_text(CONFIG)
    return folder


def _command(recordings: Path, root: Path, *args: str) -> list[str]:
    """The converter's command line on the folder ``recordings``, its config beside it."""
    config = recordings.parent / "config.yaml"
    return [
        sys.executable,
        "-m",
        "lerobot_handshadow.convert",
        "--bag",
        str(recordings),
        "--repo-id",
        "local/many",
        "--root",
        str(root),
        "--config",
        str(config),
        "--no-progress",
        *args,
    ]


def _convert(recordings: Path, root: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    done = subprocess.run(_command(recordings, root, *args), capture_output=True, text=True, timeout=900)
    if check:
        assert done.returncode == 0, done.stderr[-4000:]
    return done


def _episodes(root: Path) -> list[np.ndarray]:
    """Each episode's actions, loaded by LeRobot."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/many", root=root)
    index = np.asarray(dataset.hf_dataset["episode_index"])
    action = np.stack([np.asarray(a) for a in dataset.hf_dataset["action"]])
    return [action[index == e] for e in range(dataset.meta.total_episodes)]


@pytest.fixture(scope="module")
def one_worker(recordings: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("one") / "dataset"
    _convert(recordings, root)
    return root


def test_two_workers_give_the_same_dataset_as_one(recordings: Path, one_worker: Path, tmp_path: Path) -> None:
    root = tmp_path / "dataset"
    done = _convert(recordings, root, "--workers", "2")
    expected, got = _episodes(one_worker), _episodes(root)
    assert [len(e) for e in got] == [len(e) for e in expected]
    lengths = [len(e) for e in got]
    assert lengths == sorted(lengths) and len(set(lengths)) == len(DURATIONS_S)  # the sorted recording order
    for a, b in zip(expected, got, strict=True):
        assert np.array_equal(a, b)
    reports = json.loads((root / "meta" / "handshadow" / "quality.json").read_text())
    assert [r["recording"] for r in reports] == [f"take_{k}.bag" for k in range(len(DURATIONS_S))]
    assert len(list((root / "meta" / "handshadow").glob("episode_*.npz"))) == len(DURATIONS_S)
    assert not list(tmp_path.glob(".dataset*")), "the work folder is removed after the run"
    assert "datatrove" not in done.stderr and "INFO" not in done.stderr  # a quiet console


def test_a_killed_run_resumes_without_recomputing_finished_shards(
    recordings: Path, one_worker: Path, tmp_path: Path
) -> None:
    root = tmp_path / "dataset"
    args = ["--workers", "2", "--shards", str(len(DURATIONS_S))]
    run = subprocess.Popen(
        _command(recordings, root, *args),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    shards = tmp_path / ".dataset.shards" / "shards"
    deadline = time.monotonic() + 600
    while len(list(shards.glob("rank_*.json"))) < 2:
        assert run.poll() is None, "the run ended before it could be interrupted"
        assert time.monotonic() < deadline
        time.sleep(0.2)
    os.killpg(run.pid, signal.SIGKILL)
    run.wait()
    finished = {int(p.stem.split("_")[1]) for p in shards.glob("rank_*.json")}
    logs = tmp_path / "dataset.logs"
    marked = {int(p.name) for p in (logs / "convert" / "completions").glob("*")}
    assert 2 <= len(finished) < len(DURATIONS_S) and not root.exists()
    assert marked <= finished  # datatrove marks a task done only after our shard recorded its result

    _convert(recordings, root, *args)  # the same command again
    main_log = (logs / "main.log").read_text()
    if marked:
        assert f"Skipping {len(marked)} already completed tasks" in main_log
    for rank in finished - marked:  # converted, but killed before datatrove's mark: not converted again
        task_log = logs / "convert" / "logs" / f"task_{rank:05d}.log"
        assert f"shard {rank}: already converted" in task_log.read_text()
    for a, b in zip(_episodes(one_worker), _episodes(root), strict=True):
        assert np.array_equal(a, b)


@pytest.fixture(scope="module")
def with_corrupt(recordings: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three good recordings and, second in order, one cut off in the middle."""
    folder = tmp_path_factory.mktemp("corrupt") / "recordings"
    folder.mkdir()
    for k in (0, 2, 3):
        shutil.copy(recordings / f"take_{k}.bag", folder / f"take_{k}.bag")
    data = (recordings / "take_1.bag").read_bytes()
    (folder / "take_1.bag").write_bytes(data[: len(data) // 2])
    shutil.copy(recordings.parent / "config.yaml", folder.parent / "config.yaml")
    return folder


def test_a_corrupt_recording_fails_the_run_by_default(with_corrupt: Path, tmp_path: Path) -> None:
    root = tmp_path / "dataset"
    done = _convert(with_corrupt, root, "--workers", "2", check=False)
    assert done.returncode == 1
    assert "take_1.bag" in done.stderr
    assert not root.exists()


def test_a_corrupt_recording_is_skipped_and_reported(with_corrupt: Path, tmp_path: Path) -> None:
    root = tmp_path / "dataset"
    done = _convert(with_corrupt, root, "--workers", "2", "--on-error", "skip")
    assert "skipped take_1.bag:" in done.stdout
    skipped = json.loads((root / "meta" / "handshadow" / "skipped.json").read_text())
    assert [Path(s["recording"]).name for s in skipped] == ["take_1.bag"] and skipped[0]["error"]
    reports = json.loads((root / "meta" / "handshadow" / "quality.json").read_text())
    assert [r["recording"] for r in reports] == ["take_0.bag", "take_2.bag", "take_3.bag"]
    assert len(_episodes(root)) == 3


SLURM_COMMANDS = ("munged", "slurmctld", "slurmd", "sbatch", "sinfo", "squeue", "scancel")


def _command_path(name: str) -> str | None:
    """``name`` on PATH, or in /usr/sbin (Debian's daemons; not on every user's PATH)."""
    return shutil.which(name) or shutil.which(name, path="/usr/sbin:/usr/bin")


@pytest.fixture(scope="module")
def slurm(tmp_path_factory: pytest.TempPathFactory):
    """A single-node Slurm on localhost (Debian's slurm-wlm), started here and stopped afterwards."""
    paths = {name: _command_path(name) for name in SLURM_COMMANDS}
    missing = [name for name, path in paths.items() if path is None]
    if missing:
        pytest.skip(
            f"Slurm is not installed ({', '.join(missing)} missing): apt-get install slurmctld slurmd munge"
        )
    if os.geteuid() != 0:
        pytest.skip("starting slurmctld/slurmd on localhost needs root")
    folder = tmp_path_factory.mktemp("slurm")
    host = subprocess.run(["hostname", "-s"], capture_output=True, text=True, check=True).stdout.strip()
    for sub in ("state", "spool"):
        (folder / sub).mkdir()
    conf = folder / "slurm.conf"
    conf.write_text(
        "\n".join(
            [
                "ClusterName=handshadow_test",
                f"SlurmctldHost={host}(127.0.0.1)",
                "SlurmctldPort=16917",
                "SlurmdPort=16918",
                "AuthType=auth/munge",
                "ProctrackType=proctrack/linuxproc",
                "TaskPlugin=task/none",
                "SelectType=select/cons_tres",
                "SelectTypeParameters=CR_Core",
                "ReturnToService=2",
                f"StateSaveLocation={folder}/state",
                f"SlurmdSpoolDir={folder}/spool",
                f"SlurmctldPidFile={folder}/slurmctld.pid",
                f"SlurmdPidFile={folder}/slurmd.pid",
                f"SlurmctldLogFile={folder}/slurmctld.log",
                f"SlurmdLogFile={folder}/slurmd.log",
                "SlurmUser=root",
                "AccountingStorageType=accounting_storage/none",
                "JobCompType=jobcomp/none",
                "MpiDefault=none",
                f"NodeName={host} NodeAddr=127.0.0.1 CPUs={os.cpu_count()} RealMemory=4000 State=UNKNOWN",
                f"PartitionName=test Nodes={host} Default=YES MaxTime=INFINITE State=UP",
                "",
            ]
        )
    )
    env = {**os.environ, "SLURM_CONF": str(conf), "PATH": f"{os.environ.get('PATH', '')}:/usr/sbin:/usr/bin"}
    foreign_steps = _slurmstepd_pids()
    if subprocess.run(["pgrep", "-x", "munged"], capture_output=True).returncode != 0:
        Path("/run/munge").mkdir(parents=True, exist_ok=True)
        shutil.chown("/run/munge", "munge", "munge")
        subprocess.run([paths["munged"], "--force"], check=True, capture_output=True)
    subprocess.run([paths["slurmctld"], "-f", str(conf)], check=True, env=env)
    subprocess.run([paths["slurmd"], "-f", str(conf)], check=True, env=env)
    deadline = time.monotonic() + 60
    while (
        "idle"
        not in subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True, text=True, env=env).stdout
    ):
        assert time.monotonic() < deadline, (folder / "slurmctld.log").read_text()[-2000:]
        time.sleep(0.5)
    yield env
    subprocess.run(["scancel", "--user=root"], env=env, capture_output=True)
    for pid_file in ("slurmd.pid", "slurmctld.pid"):
        with_pid = folder / pid_file
        if with_pid.is_file():
            with contextlib.suppress(ProcessLookupError):
                os.kill(int(with_pid.read_text()), signal.SIGTERM)
    # A job step still finishing outlives the daemons and would report its job id to the next Slurm
    # started on this host ("job_complete: invalid JobId=3"), failing that Slurm's job of the same id.
    for pid in _slurmstepd_pids() - foreign_steps:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


def _slurmstepd_pids() -> set[int]:
    """The job-step daemons running on this host."""
    found = subprocess.run(["pgrep", "-x", "slurmstepd"], capture_output=True, text=True).stdout
    return {int(pid) for pid in found.split()}


def test_slurm_converts_and_aggregates(
    slurm: dict, recordings: Path, one_worker: Path, tmp_path: Path
) -> None:
    """The shard tasks and the dependent aggregation job run on a real Slurm and give the same dataset."""
    root = tmp_path / "dataset"
    done = subprocess.run(
        [
            *_command(
                recordings,
                root,
                "--executor",
                "slurm",
                "--workers",
                "2",
                "--slurm-cpus-per-task",
                "1",
                "--slurm-mem-per-cpu-gb",
                "1",
            )
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env=slurm,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "submitted 2 shard task(s)" in done.stderr
    deadline = time.monotonic() + 900
    while not (root / "meta" / "handshadow" / "quality.json").is_file():
        queue = subprocess.run(["squeue", "-h"], capture_output=True, text=True, env=slurm).stdout
        assert queue.strip() or root.exists(), "Slurm's queue emptied without a dataset: see the logs folder"
        assert time.monotonic() < deadline, queue
        time.sleep(2)
    for a, b in zip(_episodes(one_worker), _episodes(root), strict=True):
        assert np.array_equal(a, b)
