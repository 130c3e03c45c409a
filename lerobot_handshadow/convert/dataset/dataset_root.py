"""Where the dataset goes, and how it gets there without ever touching what is not ours.

* A repo id is ``namespace/name`` by the Hub's rules (:func:`validate_repo_id`): it cannot leave
  ``$HF_LEROBOT_HOME`` (no ``..``, no absolute path).
* Without ``overwrite`` nothing exists at the root, at the start and at the moment of the final move
  (``renameat2(RENAME_NOREPLACE)``): a dataset that appeared meanwhile is kept, this run fails.
* ``overwrite`` replaces only a LeRobot dataset (``meta/info.json``) that holds none of the inputs,
  checked at the start and again at the final move, which swaps the two folders in one step
  (``RENAME_EXCHANGE``): the root always holds one complete dataset, the old or the new one.
* A run writes everything in its own hidden work folder beside the root,
  ``.<name>.partial-<token>/`` (``dataset/`` for LeRobot, ``videos/`` for the encoders), on which it
  holds an exclusive ``flock`` for its whole life. A run that died without cleaning up (SIGKILL, a
  crash, power loss) holds no lock any more: the next run to the same root removes its folder.
  The folder of a live run is locked, so it is never removed.

Final moves of converters to the same parent folder are serialised by a ``flock`` on that folder.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import logging
import os
import re
import shutil
import sys
import time
import uuid
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from lerobot_handshadow.convert.errors import Interrupted, held_interrupts

logger = logging.getLogger(__name__)

INFO_JSON = Path("meta") / "info.json"
"""The file every LeRobot dataset has: what ``--overwrite`` requires of the folder it replaces."""
_RENAME_NOREPLACE, _RENAME_EXCHANGE = 1, 2
_AT_FDCWD = -100
_REPO_NAME = re.compile(r"^[A-Za-z0-9_.-]{1,96}$")
_FRESH_S = 10.0
"""A work folder without its owner file this young may be one a live run is just creating."""


class OutputError(RuntimeError):
    """The dataset root cannot be written (exists without --overwrite, not writable, ...)."""


def validate_repo_id(repo_id: str) -> str:
    """``repo_id`` if it is ``namespace/name`` by the Hub's rules (letters, digits, ``-_.``, no
    ``--`` or ``..``, not starting or ending with ``-`` or ``.``, ≤ 96 characters, no ``.git``
    ending), else ``ValueError`` saying why."""
    parts = repo_id.split("/")
    problem = None
    if len(parts) != 2:
        problem = "it must be exactly namespace/name (one '/')"
    elif not all(_REPO_NAME.match(part) for part in parts):
        problem = "each part may hold only letters, digits, '-', '_' and '.' (at most 96)"
    elif any(part[0] in "-." or part[-1] in "-." for part in parts):
        problem = "a part cannot start or end with '-' or '.'"
    elif "--" in repo_id or ".." in repo_id:
        problem = "'--' and '..' are not allowed"
    elif repo_id.endswith(".git") or len(repo_id) > 96:
        problem = "it cannot end with '.git' or be longer than 96 characters"
    if problem:
        raise ValueError(f"--repo-id {repo_id!r} is not a dataset id: {problem} (e.g. user/pick_cube)")
    return repo_id


def default_root(repo_id: str) -> Path:
    """Where LeRobot keeps dataset ``repo_id`` locally, ``$HF_LEROBOT_HOME/<repo_id>``
    (``lerobot.utils.constants.HF_LEROBOT_HOME``, which takes 2.6 s to import with torch)."""
    from huggingface_hub.constants import HF_HOME

    home = Path(os.getenv("HF_LEROBOT_HOME", Path(HF_HOME) / "lerobot")).expanduser()
    return home / validate_repo_id(repo_id)


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def check_root(root: Path, overwrite: bool, inputs: Sequence[Path] = ()) -> Path:
    """The absolute ``root``, if it can receive a dataset: absent, or with ``overwrite`` a LeRobot
    dataset holding none of ``inputs``, with a writable parent. Fails before any work; creates nothing."""
    root = Path(os.path.abspath(root))
    if not root.name or root.name in (".", ".."):
        raise OutputError(f"{root} cannot be a dataset folder: give a folder to create, e.g. {root / 'ds'}")
    if os.path.lexists(root):
        if not overwrite:
            raise OutputError(
                f"{root} already exists; pass --overwrite to replace it (it is kept untouched otherwise)"
            )
        _check_replaceable(root, inputs)
    parent = root.parent
    ancestor = parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputError(
            f"cannot create the dataset's parent folder {parent}: {ancestor} is not a directory"
        )
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputError(f"cannot create the dataset in {parent}: {ancestor} is not writable")
    return root


def _check_replaceable(root: Path, inputs: Sequence[Path]) -> None:
    """``--overwrite`` replaces ``root`` only if it is a LeRobot dataset that holds no input."""
    if root.is_symlink() or not root.is_dir():
        raise OutputError(f"{root} exists and is not a directory; --overwrite only replaces a dataset folder")
    if not (root / INFO_JSON).is_file():
        raise OutputError(
            f"{root} is not a LeRobot dataset (it has no {INFO_JSON}); --overwrite only replaces a "
            "dataset: choose another --root, or move that folder away yourself"
        )
    real = root.resolve()
    inside = [path for path in inputs if _inside(Path(os.path.realpath(path)), real)]
    if inside:
        raise OutputError(
            f"{root} holds an input of this conversion ({inside[0]}); --overwrite would delete it: "
            "choose another --root or move the input out"
        )


@dataclass(frozen=True)
class WorkFolder:
    """A run's own folder beside the root: LeRobot writes ``dataset``, the encoders ``scratch``."""

    path: Path
    dataset: Path
    """Where LeRobot creates the dataset (it must not exist yet)."""
    scratch: Path
    """Existing folder on the same file system for the videos being encoded."""


def _partial_prefix(root: Path) -> str:
    return f".{root.name}.partial-"


def _lock(path: Path, blocking: bool) -> int | None:
    """An open descriptor of ``path`` with an exclusive ``flock`` on it, or ``None`` if another
    process holds the lock (``blocking=False``)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
    except BlockingIOError:
        os.close(fd)
        return None
    except BaseException:
        os.close(fd)
        raise
    return fd


def remove_stale_partials(root: Path) -> list[Path]:
    """Remove the work folders of runs to ``root`` that are no longer alive (their lock is free);
    returns them. A live run's folder is locked and kept."""
    removed = []
    prefix = _partial_prefix(root)
    with contextlib.suppress(FileNotFoundError):
        for entry in os.scandir(root.parent):
            if not entry.name.startswith(prefix) or not entry.is_dir(follow_symlinks=False):
                continue
            path = Path(entry.path)
            try:
                fd = _lock(path, blocking=False)
            except OSError:
                continue  # gone meanwhile, or unreadable: not ours to judge
            if fd is None:
                logger.debug("%s belongs to a conversion still running; kept", path)
                continue
            try:
                owner = path / "owner"
                if not owner.exists() and time.time() - entry.stat().st_mtime < _FRESH_S:
                    continue  # a run may be between creating and locking it
                shutil.rmtree(path, ignore_errors=True)
            finally:
                os.close(fd)
            removed.append(path)
            logger.info("removed %s, left by an interrupted conversion", path)
    return removed


@contextlib.contextmanager
def atomic_dataset_root(root: Path, overwrite: bool, inputs: Sequence[Path] = ()) -> Iterator[WorkFolder]:
    """Yield this run's locked :class:`WorkFolder` beside ``root``; on success move its dataset to
    ``root`` (see the module: never replacing anything without ``overwrite``, and then only a
    dataset without inputs, in one atomic swap).

    On any exception (or stop signal) the work folder (and any parent folder made for it) is
    deleted and an existing ``root`` is left exactly as it was. A stop signal during the final move
    is raised once the move is done, as :class:`Interrupted` with ``written=root``.
    """
    root = check_root(root, overwrite, inputs)
    remove_stale_partials(root)
    created = [folder for folder in (root.parent, *root.parent.parents) if not folder.exists()]
    root.parent.mkdir(parents=True, exist_ok=True)
    path = root.parent / f"{_partial_prefix(root)}{uuid.uuid4().hex[:8]}"
    fd = None
    made = False
    try:
        with held_interrupts():  # made, locked and known to be ours, or not made at all
            path.mkdir()
            made = True
            fd = _lock(path, blocking=True)
        (path / "owner").write_text(f"pid {os.getpid()}\nstarted {time.time():.3f}\n")
        work = WorkFolder(path, path / "dataset", path / "videos")
        work.scratch.mkdir()
        yield work
        if not work.dataset.is_dir():
            raise OutputError(f"no dataset was written to {work.dataset}")
        try:
            with held_interrupts():
                _install(work.dataset, root, overwrite, inputs)
                shutil.rmtree(path, ignore_errors=True)  # the old dataset too, after a swap
        except Interrupted as err:
            err.written = root
            raise
    except BaseException as err:
        if made and not (isinstance(err, Interrupted) and err.written):
            shutil.rmtree(path, ignore_errors=True)
            for folder in created:  # the parent folders this call made, innermost first, if still empty
                with contextlib.suppress(OSError):
                    folder.rmdir()
        raise
    finally:
        if fd is not None:
            os.close(fd)
        if made and path.exists():
            logger.warning("could not remove %s; the next conversion to %s removes it", path, root)


def _install(dataset: Path, root: Path, overwrite: bool, inputs: Sequence[Path]) -> None:
    """Move ``dataset`` to ``root`` in one step: onto nothing, or (``overwrite``) swapped with the
    dataset there, which then sits at ``dataset``. Serialised with other converters' moves."""
    parent_fd = _lock(root.parent, blocking=True)
    try:
        if os.path.lexists(root):
            if not overwrite:
                raise OutputError(
                    f"{root} appeared while this conversion ran (another conversion?); it is kept "
                    "untouched and this run's dataset was discarded: pass --overwrite to replace it"
                )
            _check_replaceable(root, inputs)
            _rename(dataset, root, _RENAME_EXCHANGE)
        else:
            _rename(dataset, root, _RENAME_NOREPLACE)
    finally:
        os.close(parent_fd)


def _renameat2() -> ctypes._CFuncPtr | None:
    if not sys.platform.startswith("linux"):
        return None
    libc = ctypes.CDLL(None, use_errno=True)
    function = getattr(libc, "renameat2", None)
    if function is not None:
        function.argtypes = (ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint)
    return function


def _rename(source: Path, target: Path, flags: int) -> None:
    """``renameat2(source, target, flags)``; where the kernel or file system lacks it, the same
    under the parent's lock with plain renames (other converters wait for that lock)."""
    function = _renameat2()
    if function is not None:
        if function(_AT_FDCWD, os.fsencode(source), _AT_FDCWD, os.fsencode(target), flags) == 0:
            return
        code = ctypes.get_errno()
        if code == errno.EEXIST:
            raise OutputError(f"{target} appeared while this conversion ran; it is kept untouched")
        if code not in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
            raise OSError(code, f"cannot move the dataset to {target}: {os.strerror(code)}")
    if flags == _RENAME_NOREPLACE:
        if os.path.lexists(target):
            raise OutputError(f"{target} appeared while this conversion ran; it is kept untouched")
        os.rename(source, target)
        return
    aside = source.with_name(source.name + ".old")
    os.rename(target, aside)
    try:
        os.rename(source, target)
    except BaseException:
        os.rename(aside, target)
        raise
    os.rename(aside, source)
