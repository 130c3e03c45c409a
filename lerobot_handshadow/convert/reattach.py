"""``python -m lerobot_handshadow.convert.reattach DATASET --from SOURCE``: put ``meta/handshadow/`` back.

LeRobot's dataset tools (``lerobot-edit-dataset`` merge / delete_episodes / split,
``aggregate_datasets``) write a new dataset from LeRobot's own files only, so our per-episode files
(trajectory ``.npz``, plot ``.png``, quality report) are left behind, and the episodes are renumbered.
A converted dataset lists its episodes in ``meta/handshadow/episodes.json`` with a fingerprint of
each episode's actions (SHA-256 of the ``float32`` action rows, which every one of those tools copies
unchanged). This command fingerprints each episode of ``DATASET`` and, for every one that matches an
episode of a ``SOURCE`` (the converted dataset the tool read, or the ``<root>_old`` backup an in-place
edit leaves), writes that episode's files under its new index. Episodes that match none (e.g. ones
``lerobot-record`` recorded on a robot) get no files. ``camera.json`` and ``config.yaml`` are the
first matched source's.

    python -m lerobot_handshadow.convert.reattach data/merged --from data/pick_cube [--from ...]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_handshadow.console import configure_logging
from lerobot_handshadow.convert.dataset.dataset_writer import HANDSHADOW_META

logger = logging.getLogger(__name__)

EPISODES_FILE = "episodes.json"
"""``meta/handshadow/episodes.json``: per episode its index, recording, frame count and action fingerprint."""
SHARED_FILES = ("camera.json", "config.yaml")
"""Files of ``meta/handshadow/`` that hold for the whole conversion, not one episode."""


def action_fingerprint(action: np.ndarray) -> str:
    """SHA-256 of an episode's ``(N, 6)`` actions as stored (``float32``, row by row)."""
    return hashlib.sha256(np.ascontiguousarray(action, dtype=np.float32).tobytes()).hexdigest()


def episode_records(recordings: list[str], actions: list[np.ndarray]) -> list[dict]:
    """The entries of ``episodes.json`` for episodes ``0..N-1``."""
    return [
        {"episode_index": index, "recording": recording, "frames": len(action),
         "action_sha256": action_fingerprint(action)}
        for index, (recording, action) in enumerate(zip(recordings, actions, strict=True))
    ]


def dataset_fingerprints(root: Path) -> dict[int, str]:
    """Episode index → :func:`action_fingerprint` of a LeRobotDataset (v3.0) read from its parquet files."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    files = sorted((root / "data").rglob("*.parquet"))
    if not files:
        raise FileNotFoundError(f"{root} is not a LeRobot dataset: no data/**/*.parquet files")
    rows: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
    for file in files:
        table = pq.read_table(file, columns=["episode_index", "frame_index", "action"])
        episodes = table["episode_index"].to_numpy()
        frames = table["frame_index"].to_numpy()
        action = pc.list_flatten(table["action"]).to_numpy().reshape(len(table), -1)
        for episode in np.unique(episodes):
            mine = episodes == episode
            rows.setdefault(int(episode), []).append((frames[mine], action[mine]))
    fingerprints = {}
    for episode, parts in rows.items():
        frames = np.concatenate([f for f, _ in parts])
        action = np.concatenate([a for _, a in parts])
        fingerprints[episode] = action_fingerprint(action[np.argsort(frames, kind="stable")])
    return fingerprints


@dataclass(frozen=True)
class SourceEpisode:
    meta: Path
    """The source's ``meta/handshadow`` folder."""
    record: dict
    """Its ``episodes.json`` entry."""
    report: dict | None
    """Its ``quality.json`` entry."""


def _source_episodes(source: Path) -> list[SourceEpisode]:
    meta = source / HANDSHADOW_META
    listing = meta / EPISODES_FILE
    if not listing.is_file():
        raise FileNotFoundError(
            f"{source}: no {HANDSHADOW_META / EPISODES_FILE}; give the folder of a dataset the converter "
            "wrote (or the <root>_old backup lerobot-edit-dataset leaves)"
        )
    records = json.loads(listing.read_text())
    quality = meta / "quality.json"
    reports = {r.get("episode_index", k): r for k, r in enumerate(json.loads(quality.read_text()))} \
        if quality.is_file() else {}
    return [SourceEpisode(meta, record, reports.get(record["episode_index"])) for record in records]


def reattach(dataset: Path, sources: list[Path]) -> dict[int, tuple[Path, int]]:
    """Rewrite ``dataset``'s ``meta/handshadow/`` from ``sources``.

    Returns each matched episode → (its source dataset, its index there)."""
    by_fingerprint: dict[str, SourceEpisode] = {}
    for source in sources:
        for episode in _source_episodes(source):
            by_fingerprint.setdefault(episode.record["action_sha256"], episode)
    matched = {
        index: by_fingerprint[fingerprint]
        for index, fingerprint in sorted(dataset_fingerprints(dataset).items())
        if fingerprint in by_fingerprint
    }
    target = dataset / HANDSHADOW_META
    staging = Path(tempfile.mkdtemp(prefix=".handshadow-", dir=dataset / "meta"))
    try:
        records, reports = [], []
        for index, episode in matched.items():
            old = episode.record["episode_index"]
            for suffix in (".npz", ".png"):
                src = episode.meta / f"episode_{old:06d}{suffix}"
                if src.is_file():
                    shutil.copy2(src, staging / f"episode_{index:06d}{suffix}")
            records.append({**episode.record, "episode_index": index})
            if episode.report is not None:
                reports.append({**episode.report, "episode_index": index})
        if matched:
            first = next(iter(matched.values())).meta
            for name in SHARED_FILES:
                if (first / name).is_file():
                    shutil.copy2(first / name, staging / name)
            differing = sorted({str(e.meta) for e in matched.values()
                                if any(_differs(first / n, e.meta / n) for n in SHARED_FILES)})
            if differing:
                logger.warning("%s differ in %s; %s keeps those of %s",
                               ", ".join(differing), " / ".join(SHARED_FILES), target, first)
        (staging / EPISODES_FILE).write_text(json.dumps(records, indent=2))
        (staging / "quality.json").write_text(json.dumps(reports, indent=2))
        (staging / "recordings.txt").write_text("".join(f"{r['recording']}\n" for r in records))
        if target.exists():
            shutil.rmtree(target)
        staging.rename(target)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return {index: (e.meta.parent.parent, e.record["episode_index"]) for index, e in matched.items()}


def _differs(a: Path, b: Path) -> bool:
    return a.is_file() != b.is_file() or (a.is_file() and a.read_bytes() != b.read_bytes())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m lerobot_handshadow.convert.reattach",
        description="Put meta/handshadow/ back into a dataset LeRobot's tools made from converted ones.",
        epilog="example: lerobot-edit-dataset --new_repo_id=user/mixed --new_root=data/mixed "
        "--operation.type=merge --operation.repo_ids=\"['user/pick_cube', 'user/pick_cube_so101']\" && "
        "python -m lerobot_handshadow.convert.reattach data/mixed --from data/pick_cube",
    )
    parser.add_argument("dataset", type=Path, help="the dataset LeRobot's tool wrote")
    parser.add_argument("--from", dest="sources", type=Path, action="append", required=True, metavar="SOURCE",
                        help="a converted dataset it was made from; repeat for several")
    args = parser.parse_args(argv)
    configure_logging(logging.INFO)
    try:
        matched = reattach(args.dataset, args.sources)
    except (OSError, ValueError, KeyError) as err:
        logger.error("%s", err)
        return 1
    for index, (source, old) in matched.items():
        logger.info("episode %d ← %s episode %d", index, source, old)
    total = len(dataset_fingerprints(args.dataset))
    logger.info("%d of %d episodes have hand-shadowing data in %s", len(matched), total,
                args.dataset / HANDSHADOW_META)
    return 0


if __name__ == "__main__":
    sys.exit(main())
