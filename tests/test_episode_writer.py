"""EpisodeWriter helpers against the real LeRobot: skipping the no-op image embedding changes nothing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_handshadow.convert.config import OutputConfig
from lerobot_handshadow.convert.dataset_writer import ROBOT_TYPE, dataset_features
from lerobot_handshadow.convert.episode_writer import without_image_embedding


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


def test_the_writer_can_see_lerobots_encoder_queues(tmp_path: Path) -> None:
    """The writer waits on LeRobot's streaming-encoder queues instead of letting LeRobot drop frames;
    this installed LeRobot must expose them where ``_wait_for_encoder_room`` looks."""
    from lerobot_handshadow.convert.episode_writer import _wait_for_encoder_room

    features = dataset_features(48, 64, OutputConfig())
    dataset = LeRobotDataset.create("t/queues", fps=30, features=features, root=tmp_path / "ds",
                                    robot_type=ROBOT_TYPE, streaming_encoding=True, encoder_queue_maxsize=4)
    action = np.zeros(6, dtype=np.float32)
    image = np.zeros((48, 64, 3), dtype=np.uint8)
    for _ in range(12):
        _wait_for_encoder_room(dataset)
        dataset.add_frame({"action": action, "observation.state": action,
                           "observation.images.egocentric": image, "task": "t"})
    (frame_queue,) = dataset.writer._streaming_encoder._frame_queues.values()
    assert frame_queue.maxsize == 4
    dataset.save_episode()
    dataset.finalize()
    assert dataset.meta.total_frames == 12
