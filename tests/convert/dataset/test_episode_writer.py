"""EpisodeWriter against the real LeRobot: skipping the no-op image embedding and handing LeRobot a
finished video change nothing in the dataset; the writer process started early (warm) is used once."""

from __future__ import annotations

import json
import multiprocessing
from functools import partial
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from lerobot.configs.video import RGBEncoderConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_handshadow.convert.dataset.dataset_writer import ROBOT_TYPE, dataset_features
from lerobot_handshadow.convert.dataset.episode_writer import EpisodeWriter
from lerobot_handshadow.convert.dataset.output_config import OutputConfig
from lerobot_handshadow.convert.dataset.spec import DatasetSpec
from lerobot_handshadow.convert.dataset.video_encoder import (
    EncodedEpisode,
    FrameStats,
    VideoEncoder,
    rgb_encoding,
)
from lerobot_handshadow.convert.dataset.writer_child import (
    _DatasetWriter,
    never_drop_frames,
    without_image_embedding,
)
from lerobot_handshadow.convert.dataset.writer_process import take_warm, warm_writer


def _episode_table(root: Path, skip_embedding: bool) -> object:
    features = {k: v for k, v in dataset_features(48, 64, OutputConfig()).items() if v["dtype"] != "video"}
    dataset = LeRobotDataset.create("t/embed", fps=30, features=features, root=root, robot_type=ROBOT_TYPE)
    rng = np.random.default_rng(3)
    for action in rng.normal(size=(40, 6)).astype(np.float32):
        dataset.add_frame({"action": action, "observation.state": action[::-1].copy(), "task": "t"})
    if skip_embedding:
        import lerobot.datasets.dataset_writer as lerobot_writer

        original = lerobot_writer.embed_images
        with without_image_embedding(dataset):
            assert lerobot_writer.embed_images is not original  # the row-by-row pass is skipped
            dataset.save_episode()
    else:
        dataset.save_episode()
    dataset.finalize()
    (parquet,) = sorted((root / "data").rglob("*.parquet"))
    return pq.read_table(parquet)


def test_skipping_image_embedding_writes_the_same_table(tmp_path: Path) -> None:
    import lerobot.datasets.dataset_writer as lerobot_writer

    original = lerobot_writer.embed_images
    reference = _episode_table(tmp_path / "reference", skip_embedding=False)
    skipped = _episode_table(tmp_path / "skipped", skip_embedding=True)
    assert lerobot_writer.embed_images is original  # restored
    assert skipped.num_rows == 40
    assert skipped.equals(reference)


def _dataset(root: Path, frames: list[np.ndarray], actions: np.ndarray, ours: bool) -> LeRobotDataset:
    """One episode written by LeRobot's own streaming encoder, or with our finished video."""
    output = OutputConfig()
    h, w = frames[0].shape[:2]
    dataset = LeRobotDataset.create(
        "t/videos", fps=30, features=dataset_features(h, w, output), root=root, robot_type=ROBOT_TYPE,
        use_videos=True, video_backend="pyav", rgb_encoder=RGBEncoderConfig(**output.encoder_options()),
        streaming_encoding=True, encoder_queue_maxsize=len(frames) + 1,
        encoder_threads=output.encoder_threads,
    )
    key = f"observation.images.{output.camera_key}"
    images = dict.fromkeys([key], np.broadcast_to(np.zeros(1, np.uint8), frames[0].shape))
    if ours:
        encoder = VideoEncoder(key, root.parent / f"{root.name}.mp4" / "video.mp4", 30,
                               partial(rgb_encoding, output), FrameStats(3, 256), queue_frames=4)
        encoder.path.parent.mkdir()
        for frame in frames:
            encoder.put(frame)
        dataset.writer._streaming_encoder = EncodedEpisode({key: encoder.finish()}, len(frames))
    for t, action in enumerate(actions):
        image = images if ours else {key: frames[t]}
        dataset.add_frame({"action": action, "observation.state": -action, "task": "t", **image})
    with without_image_embedding(dataset):
        dataset.save_episode()
    dataset.finalize()
    return dataset


def test_a_finished_video_makes_the_dataset_lerobots_encoder_makes(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    frames = [rng.integers(0, 256, size=(240, 320, 3), dtype=np.uint8) for _ in range(20)]
    actions = rng.normal(size=(20, 6)).astype(np.float32)
    theirs = _dataset(tmp_path / "lerobot", frames, actions, ours=False)
    ours = _dataset(tmp_path / "ours", frames, actions, ours=True)
    assert not (tmp_path / "ours.mp4").exists()  # LeRobot moved the file and removed its folder
    for name in ("data", "videos"):
        assert sorted(p.relative_to(ours.root) for p in (ours.root / name).rglob("*.*")) == sorted(
            p.relative_to(theirs.root) for p in (theirs.root / name).rglob("*.*")
        )
    (table,) = (pq.read_table(p) for p in (ours.root / "data").rglob("*.parquet"))
    (reference,) = (pq.read_table(p) for p in (theirs.root / "data").rglob("*.parquet"))
    assert table.equals(reference)
    assert ours.meta.info == theirs.meta.info
    key = "observation.images.egocentric"
    for stat, value in ours.meta.stats[key].items():
        tolerance = 1 / 255 if stat.startswith("q") else 1e-4  # LeRobot interpolates quantile bins
        np.testing.assert_allclose(value, theirs.meta.stats[key][stat], atol=tolerance, err_msg=stat)
    for t in (0, 7, 19):
        np.testing.assert_array_equal(ours[t][key].numpy(), theirs[t][key].numpy())


def _writer_children() -> list[multiprocessing.Process]:
    return [p for p in multiprocessing.active_children() if p.name == "handshadow-writer"]


def test_a_warm_writer_goes_to_one_writer_with_its_settings_and_an_unused_one_is_stopped() -> None:
    with warm_writer(progress=False):
        (child,) = _writer_children()  # started before any dataset is known
        assert take_warm(progress=True) is None  # other settings: a writer would start its own
        warm = take_warm(progress=False)
        assert warm is not None and warm.process is child and child.is_alive()
        assert take_warm(progress=False) is None  # taken once
        warm.stop()
        assert not child.is_alive()
    with warm_writer(progress=False):
        (child,) = _writer_children()
    assert not child.is_alive() and _writer_children() == []  # never taken: stopped with the block


def test_a_writer_given_the_warm_process_writes_the_dataset(tmp_path: Path) -> None:
    output = OutputConfig()
    spec = DatasetSpec("t/warm", tmp_path / "ds", tmp_path, 30, 48, 64, output, "t")
    with warm_writer(progress=False):
        (warm,) = _writer_children()
        writer = EpisodeWriter(spec, progress=False)
        assert take_warm(progress=False) is None  # the writer took it
        writer.wait_created()
        writer.close()
    assert warm.exitcode == 0
    info = json.loads((tmp_path / "ds" / "meta" / "info.json").read_text())
    assert info["robot_type"] == ROBOT_TYPE and info["fps"] == 30
    assert info["features"]["observation.images.egocentric"]["shape"] == [48, 64, 3]


def test_the_writers_dataset_never_drops_frames(tmp_path: Path) -> None:
    """LeRobot 0.7's streaming encoder drops frames when its queue is full unless told not to;
    LeRobot 0.6 has no such option (and never drops)."""
    import inspect

    spec = DatasetSpec("t/nodrop", tmp_path / "ds", tmp_path, 30, 48, 64, OutputConfig(), "t")
    writer = _DatasetWriter(spec)
    writer.create()
    try:
        encoder = writer.dataset.writer._streaming_encoder
        if "encoder_drop_on_full" in inspect.signature(LeRobotDataset.create).parameters:
            assert never_drop_frames(LeRobotDataset.create) == {"encoder_drop_on_full": False}
            assert encoder.drop_on_full is False
        else:
            assert never_drop_frames(LeRobotDataset.create) == {}
            assert not hasattr(encoder, "drop_on_full")
    finally:
        writer.finalize(failed=False)
