"""Converted datasets mix with robot recordings: ``--camera-key`` names the camera like the follower's,
LeRobot's ``lerobot-edit-dataset`` merges a converted dataset with one the real ``lerobot-record``
recorded on the (mocked) so101_follower, and ``reattach`` puts ``meta/handshadow/`` back after merge
and delete_episodes, under the new episode indices."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_handshadow.convert.__main__ import main as convert_main
from lerobot_handshadow.convert.dataset.dataset_writer import HANDSHADOW_META
from lerobot_handshadow.convert.reattach import dataset_fingerprints, reattach
from lerobot_handshadow.convert.reattach import main as reattach_main
from lerobot_handshadow.convert.retarget.trajectory import Trajectory

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
ROBOT_FRAMES = 15


def _run(cmd: list[str], work: Path, **extra_env: str) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(PYTHONPATH=str(REPO), HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1", **extra_env,
               HF_LEROBOT_HOME=str(work / "hf"), HF_LEROBOT_CALIBRATION=str(work / "calibration"))
    proc = subprocess.run(cmd, cwd=work, env=env, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, f"{' '.join(cmd[:3])} failed:\n{proc.stderr[-4000:]}"


@pytest.fixture(scope="module")
def mixed(converted_dataset, tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """A converted dataset with camera ``front`` in lerobot-record's codec (AV1: LeRobot merges only
    videos of one codec), a lerobot-record dataset of the mocked follower with a ``front`` camera of
    the same size, and their merge (robot episode first)."""
    work = tmp_path_factory.mktemp("mixed")
    human, robot, merged = work / "human", work / "robot", work / "merged"
    assert convert_main(["--bag", str(converted_dataset.bag), "--landmarks", str(converted_dataset.landmarks),
                         "--repo-id", "t/human", "--root", str(human), "--camera-key", "front",
                         "--vcodec", "libsvtav1", "--no-progress"]) == 0
    first_action = LeRobotDataset("t/human", root=human).hf_dataset.with_format("numpy")["action"][0]
    _run([sys.executable, str(REPO / "tests" / "launchers" / "record_mock_follower.py"),
          "--robot.type=so101_follower", "--robot.port=/dev/null", "--robot.id=mix_arm",
          "--robot.cameras={front: {type: handshadow_fake, width: 640, height: 480, fps: 15}}",
          "--teleop.type=handshadow", "--teleop.repo_id=t/human", f"--teleop.root={human}",
          "--teleop.lead_in_s=0", "--teleop.fps=15",
          "--dataset.repo_id=local/robot", f"--dataset.root={robot}", "--dataset.fps=15",
          f"--dataset.episode_time_s={ROBOT_FRAMES / 15}", "--dataset.num_episodes=1",
          "--dataset.push_to_hub=false", "--dataset.single_task=pick on the robot", "--play_sounds=false"],
         work, HANDSHADOW_BUS_LOG=str(work / "bus.jsonl"),
         HANDSHADOW_BUS_START=json.dumps([float(v) for v in first_action]))
    _run([str(BIN / "lerobot-edit-dataset"), "--new_repo_id=local/merged", f"--new_root={merged}",
          "--operation.type=merge", "--operation.repo_ids=['local/robot', 't/human']",
          f"--operation.roots=['{robot}', '{human}']"], work)
    return SimpleNamespace(work=work, human=human, robot=robot, merged=merged)


def test_a_converted_dataset_merges_with_a_lerobot_record_dataset(mixed: SimpleNamespace) -> None:
    human = LeRobotDataset("t/human", root=mixed.human)
    robot = LeRobotDataset("local/robot", root=mixed.robot)
    merged = LeRobotDataset("local/merged", root=mixed.merged)
    assert set(human.meta.features) == set(robot.meta.features)
    assert "observation.images.front" in merged.meta.features
    assert merged.meta.robot_type == "so_follower" and merged.meta.total_episodes == 2
    assert merged.meta.total_frames == len(human) + len(robot)
    ours = merged[len(robot) + len(human) // 2]  # the converted episode comes second
    np.testing.assert_array_equal(ours["action"].numpy(), human[len(human) // 2]["action"].numpy())
    assert tuple(ours["observation.images.front"].shape) == (3, 480, 640)
    assert not (mixed.merged / HANDSHADOW_META).exists(), "LeRobot's merge leaves our files behind"


def test_reattach_after_merge_puts_the_files_under_the_new_index(
    mixed: SimpleNamespace, converted_dataset, tmp_path: Path
) -> None:
    merged = tmp_path / "merged"
    shutil.copytree(mixed.merged, merged)
    assert reattach_main([str(merged), "--from", str(mixed.human)]) == 0
    meta, source = merged / HANDSHADOW_META, mixed.human / HANDSHADOW_META
    assert sorted(p.name for p in meta.glob("episode_*")) == ["episode_000001.npz", "episode_000001.png"]
    assert (meta / "episode_000001.npz").read_bytes() == (source / "episode_000000.npz").read_bytes()
    (record,) = json.loads((meta / "episodes.json").read_text())
    assert record["episode_index"] == 1 and record["recording"] == str(converted_dataset.bag.resolve())
    (report,) = json.loads((meta / "quality.json").read_text())
    assert report["episode_index"] == 1 and report["recording"] == "gt.bag"
    for name in ("camera.json", "config.yaml"):
        assert (meta / name).read_bytes() == (source / name).read_bytes()
    kept = Trajectory.load(meta / "episode_000001.npz").keep
    assert int(kept.sum()) == LeRobotDataset("local/merged", root=merged).meta.episodes["length"][1]


def test_reattach_after_delete_episodes_in_place(mixed: SimpleNamespace, tmp_path: Path) -> None:
    """Deleting the robot episode in place renumbers ours to 0; LeRobot keeps the original as
    ``<root>_old``, and the files come from the converted source."""
    merged = tmp_path / "merged"
    shutil.copytree(mixed.merged, merged)
    _run([str(BIN / "lerobot-edit-dataset"), "--repo_id=local/merged", f"--root={merged}",
          "--new_repo_id=local/merged", f"--new_root={merged}",
          "--operation.type=delete_episodes", "--operation.episode_indices=[0]"], tmp_path)
    assert (tmp_path / "merged_old").is_dir() and not (merged / HANDSHADOW_META).exists()
    assert len(dataset_fingerprints(merged)) == 1
    matched = reattach(merged, [mixed.human])
    assert matched == {0: (mixed.human, 0)}
    meta = merged / HANDSHADOW_META
    assert sorted(p.name for p in meta.glob("episode_*")) == ["episode_000000.npz", "episode_000000.png"]
    assert (meta / "recordings.txt").read_text().strip().endswith("gt.bag")


def test_reattach_refuses_a_source_that_is_not_a_converted_dataset(mixed: SimpleNamespace) -> None:
    with pytest.raises(FileNotFoundError, match=r"robot: no meta/handshadow/episodes\.json"):
        reattach(mixed.merged, [mixed.robot])
