"""The ``handshadow`` teleoperator on real LeRobotDatasets: programme, ramp, safety, connect errors."""

from __future__ import annotations

from pathlib import Path

import draccus
import numpy as np
import pytest
from lerobot.teleoperators.utils import make_teleoperator_from_config
from lerobot.utils.errors import DeviceNotConnectedError
from replay_helpers import make_source_dataset

from lerobot_handshadow.robot.config_handshadow import HandshadowConfig
from lerobot_handshadow.robot.handshadow import Handshadow
from lerobot_handshadow.robot.so101 import ACTION_NAMES, action_limits

FPS = 30
REPO_ID = "local/handshadow_source"


@pytest.fixture(scope="module")
def two_episodes(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[np.ndarray]]:
    """A converted-style dataset (with its video) of two smooth episodes, 24 and 16 frames."""
    root = tmp_path_factory.mktemp("src") / "ds"
    episodes = make_source_dataset(root, episode_frames=(24, 16), fps=FPS)
    return root, [e.astype(np.float64) for e in episodes]


def _teleop(root: Path, tmp_path: Path, **overrides: object) -> Handshadow:
    config = HandshadowConfig(repo_id=REPO_ID, root=str(root), calibration_dir=tmp_path, **overrides)
    teleop = make_teleoperator_from_config(config)  # LeRobot's own factory finds the class
    assert isinstance(teleop, Handshadow)
    return teleop


def _play(teleop: Handshadow, n_calls: int) -> np.ndarray:
    actions = [teleop.get_action() for _ in range(n_calls)]
    assert all(list(a) == list(ACTION_NAMES) for a in actions)
    return np.array([[a[k] for k in ACTION_NAMES] for a in actions])


def test_plays_lead_in_then_the_episode_then_holds(
    two_episodes: tuple[Path, list[np.ndarray]], tmp_path: Path
) -> None:
    root, (ep0, _) = two_episodes
    teleop = _teleop(root, tmp_path, lead_in_s=0.5, start_action=ep0[0].tolist())
    teleop.connect()
    assert teleop.approach_frames == 0  # the arm stands at the first action already
    lead_in = teleop.lead_in_frames
    assert lead_in == 15
    assert teleop.duration_s == pytest.approx((lead_in + len(ep0)) / FPS)
    played = _play(teleop, lead_in + len(ep0) + 40)  # well past the end: it never returns {}
    np.testing.assert_allclose(played[:lead_in], np.repeat(ep0[:1], lead_in, 0))
    np.testing.assert_allclose(played[lead_in : lead_in + len(ep0)], ep0)
    np.testing.assert_allclose(played[lead_in + len(ep0) :], np.repeat(ep0[-1:], 40, 0))
    teleop.disconnect()
    assert not teleop.is_connected


def test_several_episodes_play_in_order_with_a_bounded_speed_ramp_between(
    two_episodes: tuple[Path, list[np.ndarray]], tmp_path: Path
) -> None:
    root, (ep0, ep1) = two_episodes
    speed = 40.0
    teleop = _teleop(
        root, tmp_path, episodes=[1, 0], lead_in_s=0.2, transition_speed=speed, start_action=ep1[0].tolist()
    )
    teleop.connect()
    lead_in = teleop.lead_in_frames
    programme = teleop.programme
    np.testing.assert_allclose(programme[lead_in : lead_in + len(ep1)], ep1)
    np.testing.assert_allclose(programme[-len(ep0) :], ep0)
    between = programme[lead_in + len(ep1) - 1 : len(programme) - len(ep0)]  # last of ep1 … first of ep0
    assert np.abs(np.diff(between, axis=0)).max() <= speed / FPS * 1.5 + 1e-9
    np.testing.assert_allclose(between[-lead_in - 1 :], np.repeat(ep0[:1], lead_in + 1, 0))  # arrived, held


def test_playback_rate_half_interpolates_between_source_frames(
    two_episodes: tuple[Path, list[np.ndarray]], tmp_path: Path
) -> None:
    root, (ep0, _) = two_episodes
    teleop = _teleop(root, tmp_path, lead_in_s=0.0, playback_rate=0.5, start_action=ep0[0].tolist())
    teleop.connect()
    programme = teleop.programme
    assert len(programme) == 2 * len(ep0) - 1
    np.testing.assert_allclose(programme[::2], ep0)
    np.testing.assert_allclose(programme[1::2], 0.5 * (ep0[:-1] + ep0[1:]))


def test_loop_ramps_back_and_replays(two_episodes: tuple[Path, list[np.ndarray]], tmp_path: Path) -> None:
    root, (ep0, _) = two_episodes
    teleop = _teleop(root, tmp_path, lead_in_s=0.1, after_end="loop", start_action=ep0[0].tolist())
    teleop.connect()
    n = len(teleop.programme)
    lead_in = teleop.lead_in_frames
    played = _play(teleop, 2 * n)
    np.testing.assert_allclose(played[lead_in : lead_in + len(ep0)], ep0)
    np.testing.assert_allclose(played[n : n + len(ep0)], ep0)  # second pass starts at the first source frame
    assert np.abs(np.diff(played, axis=0)).max() <= teleop.config.max_step


def test_every_goal_is_step_capped_the_first_one_too(tmp_path: Path) -> None:
    """No call, the first included, moves any value more than max_step from the previous goal
    (the first from start_action, where the arm is assumed to stand: it cannot be read)."""
    low, high = action_limits()
    jumpy = np.zeros((6, 6))
    jumpy[:] = [100.0, -90.0, 80.0, 0.0, 0.0, 100.0]  # far from the default start (zeros, gripper 50)
    jumpy[2:] = [-100.0, -20.0, 30.0, 0.0, 0.0, 0.0]  # then a jump
    make_source_dataset(tmp_path / "ds", fps=FPS, image_hw=None, actions=[jumpy])
    teleop = _teleop(tmp_path / "ds", tmp_path, lead_in_s=0.0, max_step=7.0)
    teleop.connect()
    played = _play(teleop, 200)
    start = np.array(teleop.config.start_action)
    steps = np.abs(np.diff(np.vstack([start, played]), axis=0))
    assert steps.max() <= 7.0 + 1e-9
    # the approach ramp runs at transition_speed (smoothstep: peak 1.5x its mean), well below max_step
    ramp = steps[: teleop.approach_frames]
    assert ramp.max() <= 1.5 * teleop.config.transition_speed / FPS + 1e-6
    assert np.all(played >= low) and np.all(played <= high)
    np.testing.assert_allclose(played[-1], jumpy[-1])  # it gets there, slowly


@pytest.mark.parametrize(
    ("value", "joint", "message"),
    [
        (1e6, 0, r"shoulder_pan.pos = 1e\+06 \(limits -110"),
        (-0.01, 5, r"gripper.pos = -0.01 \(limits 0"),
    ],
)
def test_actions_beyond_the_joint_limits_are_refused(
    tmp_path: Path, value: float, joint: int, message: str
) -> None:
    actions = np.zeros((5, 6), np.float32)
    actions[3, joint] = value
    make_source_dataset(tmp_path / "ds", fps=FPS, image_hw=None, actions=[actions])
    teleop = _teleop(tmp_path / "ds", tmp_path)
    prefix = r"episode 0: 1 action values are outside the joint limits, the first at frame 3: "
    with pytest.raises(ValueError, match=prefix + message):
        teleop.connect()
    assert not teleop.is_connected


def test_actions_on_the_limits_replay_without_a_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """float32 storage puts a limit a few 1e-6 beyond itself: that is no clamping worth a warning."""
    low, high = action_limits()
    below = np.nextafter(low.astype(np.float32), np.float32(-np.inf))
    above = np.nextafter(high.astype(np.float32), np.float32(np.inf))
    actions = np.vstack([below, above])
    assert np.all(actions[0] < low) and np.all(actions[1] > high)  # beyond by rounding only
    make_source_dataset(tmp_path / "ds", fps=FPS, image_hw=None, actions=[actions])
    start = np.clip(actions[0], low, high).tolist()
    teleop = _teleop(tmp_path / "ds", tmp_path, lead_in_s=0.0, start_action=start)
    teleop.connect()
    assert not [r for r in caplog.records if r.levelname == "WARNING" and "clamp" in r.getMessage()]
    played = _play(teleop, 60)
    assert np.all(played >= low) and np.all(played <= high)


def test_dataset_units_must_be_the_teleoperators(
    two_episodes: tuple[Path, list[np.ndarray]], tmp_path: Path
) -> None:
    import shutil

    root = tmp_path / "ds"
    shutil.copytree(two_episodes[0], root)
    (root / "meta" / "handshadow").mkdir()
    (root / "meta" / "handshadow" / "config.yaml").write_text("fps: null\noutput:\n  units: range_m100_100\n")
    with pytest.raises(ValueError, match=r"converted with units: range_m100_100 .* replays degrees: pass "
                       r"--teleop.use_degrees=false --robot.use_degrees=false"):
        _teleop(root, tmp_path).connect()
    (root / "meta" / "handshadow" / "config.yaml").write_text("output:\n  units: degrees\n")
    _teleop(root, tmp_path).connect()  # the same units: accepted


def test_nan_action_is_refused_at_connect(tmp_path: Path) -> None:
    actions = np.zeros((5, 6))
    actions[3, 2] = np.nan
    make_source_dataset(tmp_path / "ds", fps=FPS, image_hw=None, actions=[actions])
    with pytest.raises(ValueError, match=r"episode 0: non-finite action at frame 3"):
        _teleop(tmp_path / "ds", tmp_path).connect()


def test_missing_dataset_is_a_clear_error_and_creates_nothing(tmp_path: Path) -> None:
    missing = tmp_path / "no_such_dataset"
    with pytest.raises(FileNotFoundError, match=r"meta/info.json is missing.*lerobot_handshadow.convert"):
        _teleop(missing, tmp_path).connect()
    assert not missing.exists()


@pytest.mark.parametrize(
    ("kwargs", "overrides", "message"),
    [
        ({"robot_type": "koch_follower"}, {}, r"robot_type 'koch_follower', expected one of"),
        ({"action_names": tuple(f"j{i}.pos" for i in range(6))}, {}, r"not an SO-101 action dataset"),
        ({}, {"fps": 15}, r"runs at 30 fps but --teleop.fps=15"),
        ({}, {"episodes": [0, 3]}, r"has episodes 0…0; --teleop.episodes asks for \[3\]"),
    ],
)
def test_incompatible_dataset_is_a_clear_error_at_connect(
    tmp_path: Path, kwargs: dict, overrides: dict, message: str
) -> None:
    make_source_dataset(tmp_path / "ds", episode_frames=(4,), fps=FPS, image_hw=None, **kwargs)
    teleop = _teleop(tmp_path / "ds", tmp_path, **overrides)
    with pytest.raises(ValueError, match=message):
        teleop.connect()
    assert not teleop.is_connected


def test_bad_configuration_and_use_before_connect(
    two_episodes: tuple[Path, list[np.ndarray]], tmp_path: Path
) -> None:
    with pytest.raises(ValueError, match=r"--teleop\.repo_id is required"):
        HandshadowConfig()
    with pytest.raises(ValueError, match="playback_rate"):
        HandshadowConfig(repo_id=REPO_ID, playback_rate=0.0)
    with pytest.raises(ValueError, match="'bounce' is not a valid AfterEnd"):
        HandshadowConfig(repo_id=REPO_ID, after_end="bounce")
    teleop = _teleop(two_episodes[0], tmp_path)
    with pytest.raises(DeviceNotConnectedError):
        teleop.get_action()


def test_command_line_flags_parse_as_lerobot_passes_them() -> None:
    args = ["--repo_id=user/ds", "--episodes=[2, 0]", "--after_end=loop", "--fps=30", "--playback_rate=0.5"]
    config = draccus.parse(config_class=HandshadowConfig, args=args)
    assert (config.episodes, config.after_end, config.fps, config.playback_rate) == ([2, 0], "loop", 30, 0.5)
