"""End to end: recordings → ``python -m lerobot_handshadow.convert`` → a LeRobotDataset LeRobot accepts."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import hand_video_bag
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.motors import MotorNormMode
from lerobot_units import lerobot_actions
from replay_helpers import dataset_columns
from synthetic_recordings import skin_depth_m

from lerobot_handshadow.camera.model import load_camera_model
from lerobot_handshadow.convert.__main__ import collect_bags, main
from lerobot_handshadow.convert.config import ConvertConfig
from lerobot_handshadow.convert.pipeline import convert_recordings
from lerobot_handshadow.convert.retarget.trajectory import Trajectory
from lerobot_handshadow.robot.so101 import ACTION_NAMES, action_limits

REPO = Path(__file__).resolve().parents[2]


def test_actions_match_the_ground_truth_trajectory(converted_dataset) -> None:
    traj, truth = converted_dataset.trajectory, converted_dataset.truth
    _, action, state = dataset_columns(converted_dataset.root, converted_dataset.repo_id)
    expected = lerobot_actions(truth.q_rad, truth.gripper_rad)[traj.keep]  # LeRobot's _normalize
    assert traj.keep.mean() > 0.95  # the scripted hand stays in view
    error = np.abs(action - expected)
    # degrees; measured 0.01–0.51 (wrist_flex: the thumb's CMC, the start of its direction, lifts
    # 0.8 mm off; 0.43 with the paper's MCP start, 0.4 mm off but on a baseline 0.6× as long)
    assert np.all(np.median(error[:, :5], axis=0) < 0.65), np.median(error, axis=0)
    assert np.median(error[:, 5]) < 2.0  # gripper units (0-100)
    assert np.all(error[:, :5].max(axis=0) < 3.0), error.max(axis=0)
    # observation.state is the previous action (what a replaying follower stands at)
    np.testing.assert_allclose(state[1:], action[:-1], atol=1e-4)
    np.testing.assert_allclose(state[0], action[0], atol=1e-4)
    # the frames without a hand (20, 21) were bridged, not invented nor dropped
    assert traj.bridged[20] and traj.bridged[21] and traj.keep[20:22].all()


def test_dataset_is_complete_and_valid(converted_dataset) -> None:
    dataset, action, _ = dataset_columns(converted_dataset.root, converted_dataset.repo_id)
    meta = dataset.meta
    assert meta.robot_type == "so_follower" and meta.fps == converted_dataset.fps
    assert meta.total_episodes == 1 and meta.total_frames == int(converted_dataset.trajectory.keep.sum())
    assert meta.features["action"]["names"] == list(ACTION_NAMES)
    assert np.isfinite(action).all()
    low, high = action_limits()
    assert np.all(action >= low - 1e-3) and np.all(action <= high + 1e-3)
    for key in ("action", "observation.state", "observation.images.egocentric"):
        assert key in meta.stats and "mean" in meta.stats[key]
    frame = dataset[len(dataset) // 2]
    assert tuple(frame["observation.images.egocentric"].shape) == (3, 480, 640)
    assert frame["task"] == ConvertConfig().task
    extra = converted_dataset.root / "meta" / "handshadow"
    report = json.loads((extra / "quality.json").read_text())[0]
    assert report["frames_kept"] == meta.total_frames and report["bridged_frames"] == 2
    assert report["ik_position_error_mm_mean"] < 1.0
    assert (extra / "episode_000000.png").stat().st_size > 10_000
    assert (extra / "camera.json").exists() and (extra / "config.yaml").exists()


def test_features_match_a_dataset_lerobot_record_writes(converted_dataset, tmp_path: Path) -> None:
    """Replay our dataset through the real lerobot-record on a mocked so101_follower and compare."""
    out = tmp_path / "recorded"
    first = dataset_columns(converted_dataset.root, converted_dataset.repo_id)[1][0]
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    n = int(converted_dataset.trajectory.keep.sum())
    env.update(
        HANDSHADOW_BUS_LOG=str(tmp_path / "bus.jsonl"),
        HF_LEROBOT_HOME=str(tmp_path / "hf"),
        HF_LEROBOT_CALIBRATION=str(tmp_path / "calibration"),
        HANDSHADOW_BUS_START=json.dumps(list(map(float, first))),
    )
    cmd = [
        sys.executable,
        str(REPO / "tests" / "launchers" / "record_mock_follower.py"),
        "--robot.type=so101_follower",
        "--robot.port=/dev/null",
        "--robot.id=test_follower",
        "--robot.cameras={}",
        "--teleop.type=handshadow",
        f"--teleop.repo_id={converted_dataset.repo_id}",
        f"--teleop.root={converted_dataset.root}",
        "--teleop.lead_in_s=0",
        "--teleop.max_step=20",  # the 15 fps source moves up to 11 units per frame
        f"--teleop.start_action=[{', '.join(repr(float(v)) for v in first)}]",  # no approach ramp
        "--dataset.repo_id=local/recorded",
        f"--dataset.root={out}",
        f"--dataset.fps={converted_dataset.fps}",
        f"--dataset.episode_time_s={n / converted_dataset.fps}",
        "--dataset.num_episodes=1",
        "--dataset.push_to_hub=false",
        "--dataset.single_task=replay",
        "--play_sounds=false",
    ]
    proc = subprocess.run(
        cmd, cwd=tmp_path, env=env, stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    ours = LeRobotDataset(converted_dataset.repo_id, root=converted_dataset.root).meta
    theirs = LeRobotDataset("local/recorded", root=out).meta
    assert ours.robot_type == theirs.robot_type
    for key in ("action", "observation.state"):
        for field in ("dtype", "shape", "names"):
            assert ours.features[key][field] == theirs.features[key][field], (key, field)
    for key in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        assert ours.features[key] == theirs.features[key], key
    recorded = np.asarray(
        LeRobotDataset("local/recorded", root=out).hf_dataset.with_format("numpy")["action"]
    )
    _, action, _ = dataset_columns(converted_dataset.root, converted_dataset.repo_id)
    np.testing.assert_allclose(recorded[: len(action)], action[: len(recorded)], atol=1e-3)


def no_tracking_flag() -> str:
    """``lerobot-train``'s flag that turns run tracking off: Trackio since LeRobot 0.7 (on by default,
    uploading to a Hugging Face Space), wandb before."""
    import dataclasses

    from lerobot.configs.train import TrainPipelineConfig

    fields = {field.name for field in dataclasses.fields(TrainPipelineConfig)}
    return "--trackio.enable=false" if "trackio" in fields else "--wandb.enable=false"


def test_lerobot_train_act_runs_on_a_converted_dataset(converted_dataset, tmp_path: Path) -> None:
    """The README's ACT command, offline (tracking off, policy not pushed, backbone not downloaded)."""
    out = tmp_path / "train"
    cmd = [
        str(Path(sys.executable).with_name("lerobot-train")),
        f"--dataset.repo_id={converted_dataset.repo_id}",
        f"--dataset.root={converted_dataset.root}",
        "--policy.type=act",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--policy.pretrained_backbone_weights=null",
        no_tracking_flag(),
        "--num_workers=0",
        "--batch_size=2",
        "--steps=2",
        "--save_freq=2",
        "--log_freq=1",
        f"--output_dir={out}",
    ]
    proc = subprocess.run(
        cmd,
        capture_output=True,
        text=True,
        timeout=900,
        stdin=subprocess.DEVNULL,
        env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (out / "checkpoints" / "000002" / "pretrained_model" / "model.safetensors").stat().st_size > 1e6


def test_real_hand_video_through_mediapipe(hand_video: Path, hand_model_path: Path, tmp_path: Path) -> None:
    bag = tmp_path / "hand_video.bag"
    hand_video_bag(hand_video, bag, n_frames=90)
    root = tmp_path / "dataset"
    config = ConvertConfig()
    config.detector.model_path = str(hand_model_path)
    (report,) = convert_recordings([bag], "local/hand_video", root, config, progress=False).reports
    assert report.detection_rate > 0.97
    assert report.valid_target_rate > 0.9
    _, action, _ = dataset_columns(root, "local/hand_video")
    assert len(action) >= 0.9 * 90 and np.isfinite(action).all()
    assert np.ptp(action[:, 5]) > 10.0  # the hand goes from open palm to pinch: the gripper moves
    # The pose, against the detected hand in the image. Measured on the first 90 frames: tool point
    # inside the landmarks' box ± 20 px in 100 % of frames; the projected jaw axis (tool x) on the
    # little-finger side of the index knuckle, at median 34.5°, max 52.6° from the image's knuckle line
    # 5 → 17 (the axis is that line made ⟂ the fingers' direction in 3-D, which a projection does not
    # keep); the open palm opens the gripper (71.7).
    traj = Trajectory.load(root / "meta" / "handshadow" / "episode_000000.npz")
    camera = load_camera_model(root / "meta" / "handshadow" / "camera.json")
    ok = traj.target_valid & traj.keep
    T, uv = traj.target_pose_base[ok], traj.uv_px[ok]
    origin = camera.project(T[:, :3, 3])
    inside = np.all((origin >= uv.min(axis=1) - 20) & (origin <= uv.max(axis=1) + 20), axis=1)
    assert inside.mean() > 0.9, inside.mean()
    jaw = camera.project(T[:, :3, 3] + 0.05 * T[:, :3, 0]) - origin
    knuckles = uv[:, 17] - uv[:, 5]
    cos = np.sum(jaw * knuckles, 1) / np.linalg.norm(jaw, axis=1) / np.linalg.norm(knuckles, axis=1)
    angle_deg = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    assert np.median(angle_deg) < 60.0 and angle_deg.max() < 80.0, (np.median(angle_deg), angle_deg.max())
    assert np.median(traj.action[ok][:45, 5]) > 60.0  # open palm: gripper open


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_bad_inputs_exit_nonzero_and_leave_nothing(
    sdk_bag: Path, hand_model_path: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    not_a_bag = tmp_path / "notes.bag"
    not_a_bag.write_text("this is not a ROS bag")
    root = tmp_path / "out"
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    cases = (  # (bag, dataset root, the problem, the file the message names)
        (not_a_bag, root, "not a ros1 bag", not_a_bag),
        (tmp_path / "missing.bag", root, "no such file", tmp_path / "missing.bag"),
        (sdk_bag, root, "no hand was detected in any of its 1 frames", sdk_bag),
        (sdk_bag, blocker / "ds", "cannot create the dataset's parent folder", blocker),
    )
    six_fps = tmp_path / "six_fps.yaml"  # the SDK bag runs at 6 fps: cutoffs below its 3 Hz Nyquist rate
    six_fps.write_text("landmark_smoothing: {cutoff_hz: 2.0}\njoint_smoothing: {cutoff_hz: 2.0}\n")
    for bag, out, problem, named in cases:
        caplog.clear()
        args = ["--bag", str(bag), "--repo-id", "t/x", "--root", str(out), "--config", str(six_fps)]
        assert main([*args, "--no-progress"]) == 1
        errors = " ".join(r.getMessage() for r in caplog.records if r.levelname == "ERROR")
        assert problem in errors.lower() and str(named) in errors, errors
        assert not root.exists() and _leftovers(tmp_path) == []


def test_existing_dataset_is_kept_without_overwrite_and_after_failures(
    converted_dataset, tmp_path: Path
) -> None:
    root = tmp_path / "ds"
    root.mkdir()
    (root / "precious.txt").write_text("earlier dataset")
    args = ["--bag", str(converted_dataset.bag), "--repo-id", "t/x", "--root", str(root), "--no-progress"]
    assert main(args) == 1  # exists, no --overwrite: refused before any work
    assert (root / "precious.txt").read_text() == "earlier dataset"


def test_interrupted_conversion_leaves_the_old_dataset(converted_dataset, tmp_path: Path) -> None:
    from lerobot_handshadow.convert.hands.replay_detector import ReplayDetector

    root = tmp_path / "ds"
    shutil.copytree(converted_dataset.root, root)  # --overwrite replaces only a LeRobot dataset
    (root / "precious.txt").write_text("earlier dataset")
    before = sorted(p.name for p in root.iterdir())

    class CtrlC(ReplayDetector):  # Ctrl-C halfway through pass 1, while the writer streams the video
        def detect(self, color_rgb: np.ndarray, t_s: float) -> list:
            if t_s > 1.0:
                raise KeyboardInterrupt
            return super().detect(color_rgb, t_s)

    def convert(detector: ReplayDetector) -> None:
        convert_recordings(
            [converted_dataset.bag], "t/x", root, ConvertConfig(), overwrite=True, detector=detector,
            progress=False,
        )

    with pytest.raises(KeyboardInterrupt):
        convert(CtrlC(converted_dataset.landmarks))
    assert sorted(p.name for p in root.iterdir()) == before
    assert _leftovers(tmp_path) == []
    convert(ReplayDetector(converted_dataset.landmarks))
    assert not (root / "precious.txt").exists() and (root / "meta" / "info.json").exists()
    assert _leftovers(tmp_path) == []


def test_a_failing_writer_stops_the_conversion_and_leaves_nothing(
    converted_dataset, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    config = tmp_path / "bad_preset.yaml"
    config.write_text("output: {preset: no_such_preset}\n")  # x264 refuses it when it opens
    args = ["--bag", str(converted_dataset.bag), "--repo-id", "t/x", "--root", str(tmp_path / "out" / "ds"),
            "--landmarks", str(converted_dataset.landmarks), "--config", str(config), "--no-progress"]
    assert main(args) == 1
    errors = " ".join(r.getMessage() for r in caplog.records if r.levelname == "ERROR")
    assert "writing the dataset failed" in errors and "no_such_preset" in errors, errors
    assert not (tmp_path / "out").exists() and _leftovers(tmp_path) == []


def test_cli_replays_landmarks_with_the_paper_config(converted_dataset, tmp_path: Path, capsys) -> None:
    root = tmp_path / "paper"
    args = [
        "--bag",
        str(converted_dataset.bag),
        "--landmarks",
        str(converted_dataset.landmarks),
        "--repo-id",
        "t/paper",
        "--root",
        str(root),
        "--config",
        str(REPO / "configs" / "paper.yaml"),
        "--no-progress",
    ]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "IK pos. error mean/max (mm)" in printed and str(root) in printed
    _, action, _ = dataset_columns(root, "t/paper")
    assert np.isfinite(action).all() and np.abs(action).max() <= 100.0 + 1e-3
    traj = Trajectory.load(root / "meta" / "handshadow" / "episode_000000.npz")
    expected = lerobot_actions(traj.q_rad, traj.gripper_rad, MotorNormMode.RANGE_M100_100)[traj.keep]
    np.testing.assert_allclose(action, expected, atol=0.1)  # the paper's [-100, 100] units, ±1 tick
    assert "units: range_m100_100" in (root / "meta" / "handshadow" / "config.yaml").read_text()


def test_a_folder_of_recordings_gives_one_episode_each(converted_dataset, tmp_path: Path) -> None:
    from lerobot_handshadow.convert.hands.replay_detector import ReplayDetector

    folder = tmp_path / "recordings"
    folder.mkdir()
    for name in ("a.bag", "b.bag"):
        (folder / name).symlink_to(converted_dataset.bag)
    assert (
        main(
            [
                "--bag",
                str(folder),
                "--landmarks",
                str(converted_dataset.landmarks),
                "--repo-id",
                "t/two",
                "--root",
                str(tmp_path / "two"),
                "--no-progress",
            ]
        )
        == 1
    )  # replayed landmarks fit one bag
    convert_recordings(
        collect_bags([folder]),
        "t/two",
        tmp_path / "two",
        ConvertConfig(),
        detector=ReplayDetector(converted_dataset.landmarks),
        progress=False,
    )
    meta = LeRobotDataset("t/two", root=tmp_path / "two").meta
    assert meta.total_episodes == 2 and meta.total_frames == 2 * int(converted_dataset.trajectory.keep.sum())


def test_the_cli_converts_with_progress_bars_and_exits_cleanly(converted_dataset, tmp_path: Path) -> None:
    """The command a user runs, in its own interpreter: progress bars in both processes, and the
    writer process's fast exit leaves nothing for the resource tracker to warn about."""
    root = tmp_path / "cli"
    cmd = [sys.executable, "-m", "lerobot_handshadow.convert", "--bag", str(converted_dataset.bag),
           "--landmarks", str(converted_dataset.landmarks), "--repo-id", "t/cli", "--root", str(root)]
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    proc = subprocess.run(cmd, env=env, stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "write gt.bag" in proc.stderr and "detect gt.bag" in proc.stderr  # both processes' bars
    for problem in ("leaked", "Traceback", "Exception ignored"):
        assert problem not in proc.stderr, proc.stderr[-3000:]
    assert f"dataset written to {root}" in proc.stdout
    _, action, _ = dataset_columns(root, "t/cli")
    _, reference, _ = dataset_columns(converted_dataset.root, converted_dataset.repo_id)
    np.testing.assert_array_equal(action, reference)


def test_help_reads_well() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "lerobot_handshadow.convert", "--help"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    for flag in (
        "--bag",
        "--repo-id",
        "--root",
        "--task",
        "--config",
        "--fps",
        "--push-to-hub",
        "--overwrite",
        "--sample",
        "--landmarks",
        "examples:",
    ):
        assert flag in out


def test_depth_video_and_simulated_view(converted_dataset, tmp_path: Path) -> None:
    from lerobot_handshadow.convert.hands.replay_detector import ReplayDetector

    config = ConvertConfig()
    config.output.depth_video = True
    config.output.sim_view = True
    config.output.sim_camera.width, config.output.sim_camera.height = 96, 64
    root = tmp_path / "rich"
    convert_recordings(
        [converted_dataset.bag],
        "t/rich",
        root,
        config,
        detector=ReplayDetector(converted_dataset.landmarks),
        progress=False,
    )
    dataset = LeRobotDataset("t/rich", root=root)
    depth_key, sim_key = "observation.images.egocentric_depth", "observation.images.sim"
    assert dataset.meta.features[depth_key]["info"]["is_depth_map"] is True
    assert dataset.meta.features[sim_key]["shape"] == (64, 96, 3)
    traj, truth = converted_dataset.trajectory, converted_dataset.truth
    kept = np.flatnonzero(traj.keep)
    row = len(kept) // 2
    frame = dataset[row]
    depth_m = frame[depth_key].numpy().squeeze() / 1000.0  # LeRobot decodes depth in millimetres
    u, v = np.rint(truth.uv_px[kept[row], 0]).astype(int)  # the wrist
    skin_m = skin_depth_m(truth.p_cam_m[kept[row]])[0]  # the fixture's depth is the skin's
    assert depth_m[v, u] == pytest.approx(skin_m, abs=0.005)
    sim_first, sim_mid = dataset[0][sim_key].numpy(), frame[sim_key].numpy()
    assert sim_first.std() > 0.01 and np.abs(sim_first - sim_mid).mean() > 0.002  # the arm moved


def test_the_sample_is_named_by_how_to_make_it_again(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``--sample`` converts a temporary recording, deleted afterwards: ``meta/handshadow/`` names the
    command that writes it again instead (a 1 s sample here, to keep the test short)."""
    from functools import partial

    from lerobot_handshadow.convert.sample import builtin

    monkeypatch.setattr(builtin, "SampleConfig", partial(builtin.SampleConfig, duration_s=1.0))
    root = tmp_path / "sample"
    assert main(["--sample", "--repo-id", "t/sample", "--root", str(root), "--no-progress"]) == 0
    meta = root / "meta" / "handshadow"
    (line,) = (meta / "recordings.txt").read_text().splitlines()
    command = "python -m lerobot_handshadow.convert.sample handshadow_sample.bag --duration-s 1"
    assert line == f"built-in sample ({command})"
    (record,) = json.loads((meta / "episodes.json").read_text())
    assert record["recording"] == line
    assert record["frames"] == LeRobotDataset("t/sample", root=root).meta.total_frames
