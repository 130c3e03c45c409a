"""Data safety of ``python -m lerobot_handshadow.convert``: it never deletes what is not its own,
never replaces a dataset without ``--overwrite`` (not even one that appears while it runs), and
every way it can end (error, SIGINT/SIGTERM/SIGHUP at any point, SIGKILL, a recording truncated
under it) leaves an earlier dataset intact, no hidden folders once a later run is done, and no
process behind.

The runs are real processes getting real signals; they convert the session's ground-truth
recording (``converted_dataset`` in conftest.py: 4 s at 15 fps) with its replayed landmarks, or
with MediaPipe where the start-up is what is interrupted.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_handshadow.convert.__main__ import main
from lerobot_handshadow.convert.dataset import dataset_root
from lerobot_handshadow.convert.dataset.dataset_root import remove_stale_partials, validate_repo_id

REPO = Path(__file__).resolve().parents[2]
ORPHAN_GRACE_S = 2.0
"""Every process a run started must be gone this long after it ended (the issue's bound)."""


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def _cli(args: list[str], env: dict[str, str] | None = None) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "lerobot_handshadow.convert", "--no-progress", *args]
    full_env = {**os.environ, "PYTHONPATH": str(REPO), "HF_HUB_OFFLINE": "1", **(env or {})}
    return subprocess.Popen(
        cmd, env=full_env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _descendants(pid: int) -> set[int]:
    """Live descendants of ``pid`` (Linux /proc)."""
    found: set[int] = set()
    todo = [pid]
    while todo:
        parent = todo.pop()
        try:
            tasks = os.listdir(f"/proc/{parent}/task")
        except FileNotFoundError:
            continue
        for task in tasks:
            try:
                children = Path(f"/proc/{parent}/task/{task}/children").read_text().split()
            except FileNotFoundError:
                continue
            for child in map(int, children):
                if child not in found:
                    found.add(child)
                    todo.append(child)
    return found


def _alive(pids: set[int]) -> set[int]:
    alive = set()
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except FileNotFoundError:
            continue
        if state != "Z":
            alive.add(pid)
    return alive


class Run:
    """A converter process, its descendants seen while it ran, and its outcome."""

    def __init__(self, args: list[str], env: dict[str, str] | None = None) -> None:
        self.proc = _cli(args, env)
        self.children: set[int] = set()
        self.stderr: list[str] = []
        self._reader = threading.Thread(target=lambda: self.stderr.extend(self.proc.stderr), daemon=True)
        self._reader.start()

    def wait_for(self, condition: Callable[[], bool], timeout_s: float = 240.0) -> bool:
        """Poll ``condition`` (recording descendants) until true; False if the run ended first."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.children |= _descendants(self.proc.pid)
            if condition():
                return True
            if self.proc.poll() is not None:
                return False
            time.sleep(0.01)
        raise AssertionError("timed out waiting for the run")

    def finish(self, timeout_s: float = 300.0) -> tuple[int, str]:
        self.children |= _descendants(self.proc.pid)
        self.proc.wait(timeout=timeout_s)
        self._reader.join(timeout=10)
        stderr = "".join(self.stderr)
        deadline = time.monotonic() + ORPHAN_GRACE_S
        while _alive(self.children) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(self.children), f"processes left behind: {_alive(self.children)}"
        return self.proc.returncode, stderr


def _errors(stderr: str) -> list[str]:
    """The converter's own error lines."""
    return [line for line in stderr.splitlines() if " ERROR lerobot_handshadow" in line]


def _load(root: Path, repo_id: str = "t/x") -> LeRobotDataset:
    dataset = LeRobotDataset(repo_id, root=root)
    assert len(dataset) == dataset.meta.total_frames > 0
    dataset[len(dataset) - 1]  # the last frame decodes: the video is complete
    return dataset


@pytest.fixture
def earlier(converted_dataset, tmp_path: Path) -> tuple[Path, str]:
    """An earlier dataset at ``tmp_path/out/ds`` (a copy of the session's) and its info.json."""
    root = tmp_path / "out" / "ds"
    shutil.copytree(converted_dataset.root, root)
    return root, (root / "meta" / "info.json").read_text()


# -- 1, 2: --overwrite and --repo-id cannot reach what is not a dataset -----------------------


def test_overwrite_never_replaces_a_folder_that_is_not_a_dataset_or_holds_an_input(
    converted_dataset, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    recs = tmp_path / "recs"
    recs.mkdir()
    shutil.copy(converted_dataset.bag, recs / "take1.bag")
    args = ["--bag", str(recs), "--landmarks", str(converted_dataset.landmarks), "--repo-id", "local/x",
            "--overwrite", "--no-progress"]
    assert main([*args, "--root", str(recs)]) == 1  # the reproduction
    assert "is not a LeRobot dataset (it has no meta/info.json)" in caplog.text
    assert (recs / "take1.bag").read_bytes() == converted_dataset.bag.read_bytes()
    # a real dataset that holds the recording being converted is not replaced either
    dataset = tmp_path / "ds"
    shutil.copytree(converted_dataset.root, dataset)
    shutil.copy(converted_dataset.bag, dataset / "take1.bag")
    caplog.clear()
    args[1] = str(dataset / "take1.bag")
    assert main([*args, "--root", str(dataset)]) == 1
    assert f"holds an input of this conversion ({dataset / 'take1.bag'})" in caplog.text
    assert (dataset / "take1.bag").exists() and (dataset / "meta" / "info.json").exists()
    assert _hidden(tmp_path) == []


def test_repo_id_cannot_leave_the_dataset_home(converted_dataset, tmp_path: Path, monkeypatch) -> None:
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "notes.txt").write_text("mine")
    monkeypatch.setenv("HF_LEROBOT_HOME", str(tmp_path / "home" / "a"))
    for repo_id in ("../../victim", str(victim), "victim", "a/b/c", "user/../x"):
        with pytest.raises(SystemExit) as exit_info:  # a usage error, before anything starts
            main(["--bag", str(converted_dataset.bag), "--repo-id", repo_id, "--overwrite", "--no-progress"])
        assert exit_info.value.code == 2
    assert (victim / "notes.txt").read_text() == "mine" and not (tmp_path / "home").exists()
    for good in ("user/pick_cube", "local/handshadow_sample", "a-b/c.d_e"):
        assert validate_repo_id(good) == good
    for bad in ("", "/", "u/", "/abs/path", "u/n.git", "u/--n", "u/.n", "u/n-", "u/n x", "u/" + "n" * 100):
        with pytest.raises(ValueError, match="is not a dataset id"):
            validate_repo_id(bad)


# -- 3: the final move refuses what appeared meanwhile; concurrent runs ------------------------


def _tasks(root: Path) -> tuple[list[str], str]:
    """The dataset's task texts (LeRobot's table) and the task in our config.yaml: one run's both."""
    dataset = _load(root)
    tasks = sorted(dataset.meta.tasks.index)
    config = (root / "meta" / "handshadow" / "config.yaml").read_text()
    task = next(line.split(":", 1)[1].strip() for line in config.splitlines() if line.startswith("task:"))
    return tasks, task


@pytest.mark.slow
def test_concurrent_conversions_to_one_root(converted_dataset, tmp_path: Path) -> None:
    """Two runs started together: without --overwrite exactly one succeeds and the other says the
    dataset appeared meanwhile; with --overwrite both succeed and the root holds one complete
    dataset, never a mix (each run has its own task text: table and config.yaml agree)."""
    common = ["--bag", str(converted_dataset.bag), "--landmarks", str(converted_dataset.landmarks),
              "--repo-id", "t/x"]
    plain, swapped = tmp_path / "plain" / "ds", tmp_path / "swapped" / "ds"
    shutil.copytree(converted_dataset.root, swapped)
    runs = [Run([*common, "--root", str(plain), "--task", f"plain {i}"]) for i in range(2)]
    runs += [Run([*common, "--root", str(swapped), "--task", f"swapped {i}", "--overwrite"])
             for i in range(2)]
    outcomes = [run.finish() for run in runs]
    codes = sorted(code for code, _ in outcomes[:2])
    assert codes == [0, 1], [err[-2000:] for _, err in outcomes[:2]]
    failed = next(err for code, err in outcomes[:2] if code == 1)
    assert len(_errors(failed)) == 1, failed[-2000:]
    assert f"{plain} appeared while this conversion ran" in failed, failed[-2000:]
    winner = next(i for i, (code, _) in enumerate(outcomes[:2]) if code == 0)
    assert _tasks(plain) == ([f"plain {winner}"], f"plain {winner}")
    assert [code for code, _ in outcomes[2:]] == [0, 0], [err[-2000:] for _, err in outcomes[2:]]
    tasks, config_task = _tasks(swapped)
    assert tasks == [config_task] and config_task in ("swapped 0", "swapped 1")
    assert _hidden(plain.parent) == [] and _hidden(swapped.parent) == []


def test_a_dataset_that_appears_during_the_run_is_not_replaced(
    converted_dataset, tmp_path: Path, caplog: pytest.LogCaptureFixture, monkeypatch
) -> None:
    """The check at the final move itself: a folder created at the root after the start is kept."""
    root = tmp_path / "ds"
    original = dataset_root._install

    def someone_else_writes_first(*args, **kwargs) -> None:
        root.mkdir()  # empty: a plain os.rename would silently replace it
        (root / "theirs.txt").write_text("theirs")
        original(*args, **kwargs)

    monkeypatch.setattr(dataset_root, "_install", someone_else_writes_first)
    args = ["--bag", str(converted_dataset.bag), "--landmarks", str(converted_dataset.landmarks),
            "--repo-id", "t/x", "--root", str(root), "--no-progress"]
    assert main(args) == 1
    assert f"{root} appeared while this conversion ran" in caplog.text
    assert sorted(p.name for p in root.iterdir()) == ["theirs.txt"] and _hidden(tmp_path) == []


# -- 4, 10: signals at several points, SIGKILL, stale work folders ------------------------------


def _partials(root: Path) -> list[Path]:
    return sorted(root.parent.glob(f".{root.name}.partial-*"))


POINTS: dict[str, Callable[[Run, Path], bool]] = {
    # the writer process exists: start-up (imports, MediaPipe loading next)
    "start-up": lambda run, root: bool(run.children),
    # this run's work folder exists: the recording is open, MediaPipe starting
    "work folder": lambda run, root: bool(_partials(root)),
    # MediaPipe's models are being loaded, or it detects (an interruption here once crashed it)
    "MediaPipe": lambda run, root: any("XNNPACK delegate" in line for line in run.stderr),
    # LeRobot has created the dataset in the work folder
    "LeRobot writing": lambda run, root: any((p / "dataset" / "meta" / "info.json").exists()
                                             for p in _partials(root)),
}


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=lambda s: s.name)
def test_stop_signals_at_any_point_leave_the_earlier_dataset_and_nothing_else(
    converted_dataset, earlier: tuple[Path, str], signum: signal.Signals
) -> None:
    """MediaPipe runs (no --landmarks): its start-up is one of the points interrupted (it finds no
    hand in this rendering, so an uninterrupted run would fail after pass 1). Runs go one point after
    the other, each over the same earlier dataset with --overwrite. ≈ 35 s per signal here."""
    root, info = earlier
    one_detector = root.parent / "one_detector.yaml"  # MediaPipe starts as usual, at half the CPU
    one_detector.write_text("observe: {detect_workers: 1}\n")
    for point, reached in POINTS.items():
        run = Run(["--bag", str(converted_dataset.bag), "--repo-id", "t/x", "--root", str(root),
                   "--overwrite", "--config", str(one_detector), "--verbose"])  # MediaPipe's log shown
        assert run.wait_for(partial(reached, run, root)), f"{point}: the run ended before it ({run.finish()})"
        run.proc.send_signal(signum)
        code, stderr = run.finish()
        assert code == 128 + signum, f"{point}: exit {code}\n{stderr[-3000:]}"
        errors = _errors(stderr)
        assert len(errors) == 1 and f"interrupted ({signum.name})" in errors[0], f"{point}: {stderr[-3000:]}"
        assert "an existing dataset there is unchanged" in errors[0] or "nothing was written" in errors[0]
        assert "Traceback" not in stderr, stderr[-3000:]
        assert (root / "meta" / "info.json").read_text() == info, point
        assert _hidden(root.parent) == [], f"{point}: {stderr[-3000:]}"
    _load(root)


def test_sigkill_leaves_a_work_folder_the_next_run_removes(
    converted_dataset, earlier: tuple[Path, str]
) -> None:
    root, info = earlier
    args = ["--bag", str(converted_dataset.bag), "--landmarks", str(converted_dataset.landmarks),
            "--repo-id", "t/x", "--root", str(root), "--overwrite"]
    run = Run(args)
    assert run.wait_for(lambda: bool(_partials(root)))
    run.proc.kill()
    code, _ = run.finish()  # and the writer process died with it (PR_SET_PDEATHSIG)
    assert code == -signal.SIGKILL
    assert len(_partials(root)) == 1 and (root / "meta" / "info.json").read_text() == info
    code, stderr = Run(args).finish()
    assert code == 0, stderr[-3000:]
    assert "left by an interrupted conversion" in stderr
    assert _hidden(root.parent) == []
    _load(root)


def test_a_live_runs_work_folder_is_never_removed(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    stale, live = tmp_path / ".ds.partial-00000000", tmp_path / ".ds.partial-11111111"
    for folder in (stale, live):
        folder.mkdir()
        (folder / "owner").write_text("pid 1\n")
    holder = subprocess.Popen(  # another process holds live's lock, as a running conversion does
        [sys.executable, "-c", "import fcntl, os, sys, time; fd = os.open(sys.argv[1], os.O_RDONLY); "
         "fcntl.flock(fd, fcntl.LOCK_EX); print(flush=True); time.sleep(60)", str(live)],
        stdout=subprocess.PIPE, text=True,
    )
    try:
        holder.stdout.readline()
        assert remove_stale_partials(root) == [stale]
        assert live.exists() and not stale.exists()
    finally:
        holder.kill()
        holder.wait()
    assert remove_stale_partials(root) == [live]


def test_a_signal_during_the_final_move_is_held_until_it_is_done(
    converted_dataset, earlier: tuple[Path, str], caplog: pytest.LogCaptureFixture, monkeypatch
) -> None:
    """SIGINT while the new dataset is being swapped in: the swap completes, the old one is
    removed, and the message says the new dataset is in place."""
    root, _ = earlier
    original = dataset_root._rename

    def interrupted_rename(*args, **kwargs) -> None:
        os.kill(os.getpid(), signal.SIGINT)  # a real signal, delivered in the middle of the move
        time.sleep(0.05)
        original(*args, **kwargs)

    monkeypatch.setattr(dataset_root, "_rename", interrupted_rename)
    args = ["--bag", str(converted_dataset.bag), "--landmarks", str(converted_dataset.landmarks),
            "--repo-id", "t/x", "--root", str(root), "--overwrite", "--task", "the new one", "--no-progress"]
    assert main(args) == 130
    assert f"interrupted (SIGINT) after the dataset was complete: it is in place at {root}" in caplog.text
    assert _hidden(root.parent) == []
    assert _tasks(root) == (["the new one"], "the new one")  # the new dataset, complete


def test_an_interrupted_pass_1_stops_its_detection_threads_before_it_returns(
    converted_dataset, tmp_path: Path
) -> None:
    """Ctrl-C in pass 1 must not return while a detector thread is still detecting: the caller
    closes the detectors next, and MediaPipe crashes (SIGSEGV) when closed during a detection."""
    from lerobot_handshadow.convert.config import ConvertConfig
    from lerobot_handshadow.convert.hands.replay_detector import ReplayDetector
    from lerobot_handshadow.convert.hands.tracking import HandSelector
    from lerobot_handshadow.convert.observe import observe_hand
    from lerobot_handshadow.convert.recording.bag_reader import open_recording

    busy = threading.Event()
    running = []

    class SlowDetector(ReplayDetector):
        def detect(self, color_rgb: np.ndarray, t_s: float) -> list:
            running.append(1)
            busy.set()
            time.sleep(0.2)
            running.pop()
            return super().detect(color_rgb, t_s)

    def ctrl_c(index: int, accepted: bool) -> None:
        busy.wait()
        raise KeyboardInterrupt

    config = ConvertConfig()
    for workers in (1, 2):  # prefetch thread, chunked detection threads
        observe = dataclasses.replace(config.observe, detect_workers=workers, chunk_frames=20)
        detectors = [SlowDetector(converted_dataset.landmarks) for _ in range(workers)]
        with open_recording(converted_dataset.bag) as recording, pytest.raises(KeyboardInterrupt):
            observe_hand(recording, detectors, HandSelector(config.selection), config.deproject, 15.0, False,
                         observe, ctrl_c)
        assert not running, f"{workers} detector(s): a detection was still running after the interrupt"


# -- 5: a recording truncated while it is read -------------------------------------------------


def test_a_recording_truncated_during_the_conversion_is_a_clear_error(
    converted_dataset, tmp_path: Path
) -> None:
    """Truncating the bag while the converter has it mapped: the converter fails with one error line
    naming the file, removes its work folder and leaves no process; the truncation waits (lease) until
    the converter let go of the file, so no page of it vanishes under the converter (no SIGBUS)."""
    bag = tmp_path / "rec.bag"
    shutil.copy(converted_dataset.bag, bag)
    root = tmp_path / "out" / "ds"
    run = Run(["--bag", str(bag), "--landmarks", str(converted_dataset.landmarks), "--repo-id", "t/x",
               "--root", str(root)])

    def maps_it(pid: int) -> bool:
        try:
            return str(bag) in Path(f"/proc/{pid}/maps").read_text()
        except FileNotFoundError:
            return False

    # both processes read it: pass 1 in this one, the video in the writer (old code: SIGBUS, exit 135)
    assert run.wait_for(lambda: maps_it(run.proc.pid) and any(maps_it(pid) for pid in run.children))
    truncated = threading.Thread(target=os.truncate, args=(bag, bag.stat().st_size // 2))
    truncated.start()
    code, stderr = run.finish()
    truncated.join(timeout=60)
    assert not truncated.is_alive() and bag.stat().st_size < converted_dataset.bag.stat().st_size
    assert code == 1, f"exit {code}\n{stderr[-3000:]}"
    errors = _errors(stderr)
    assert len(errors) == 1, stderr[-3000:]
    assert f"{bag}: the file changed while it was being read" in errors[0], stderr[-3000:]
    assert not root.exists() and _hidden(root.parent if root.parent.exists() else tmp_path) == []


# -- 9: bad configuration, before any work -----------------------------------------------------


def test_bad_rates_and_settings_fail_before_any_work(
    converted_dataset, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    base = ["--bag", str(converted_dataset.bag), "--landmarks", str(converted_dataset.landmarks),
            "--repo-id", "t/x", "--root", str(tmp_path / "ds"), "--no-progress"]
    for fps in ("0", "-3", "1.5"):
        with pytest.raises(SystemExit) as exit_info:
            main([*base, "--fps", fps])
        assert exit_info.value.code == 2
    assert main([*base, "--fps", "1000"]) == 1
    assert "--fps 1000 is above the 15 fps of" in caplog.text
    cutoff = tmp_path / "cutoff.yaml"
    cutoff.write_text("joint_smoothing: {cutoff_hz: 10}\n")  # above the 7.5 Hz Nyquist rate of 15 fps
    caplog.clear()
    assert main([*base, "--config", str(cutoff)]) == 1
    assert "joint_smoothing.cutoff_hz at 15 fps: cutoff_hz must be in (0, fps/2)" in caplog.text
    assert not (tmp_path / "ds").exists() and _hidden(tmp_path) == []
