"""The shared PyBullet scene: kinematics of both URDFs, 240 Hz position control, markers, rendering."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lerobot_handshadow.robot.sim_config import SimCameraConfig, SimPhysicsConfig, SimSceneConfig
from lerobot_handshadow.robot.sim_scene import SimScene
from lerobot_handshadow.robot.so101 import JointLimits

CAMERA = SimCameraConfig(width=96, height=72)


@pytest.fixture
def scene() -> SimScene:
    with SimScene() as s:
        yield s


def test_tool_frame_at_zero_matches_the_official_geometry(scene: SimScene) -> None:
    T = scene.tool_pose()
    np.testing.assert_allclose(T[:3, 3], [0.3914, 0.0, 0.2265], atol=1e-3)  # REFERENCE §3
    assert T[:3, 2] @ [1.0, 0.0, 0.0] > 0.99  # approach axis along base +x
    assert T[:3, 0] @ [0.0, 0.0, -1.0] > 0.99


def test_builtin_and_official_urdf_have_the_same_kinematics(scene: SimScene, official_urdf: Path) -> None:
    rng = np.random.default_rng(0)
    limits = JointLimits()
    with SimScene(SimSceneConfig(urdf_path=str(official_urdf))) as official:
        np.testing.assert_allclose(official.lower_rad, limits.lower_rad, atol=1e-5)
        np.testing.assert_allclose(official.upper_rad, limits.upper_rad, atol=1e-5)
        for _ in range(5):
            q = rng.uniform(limits.lower_rad[:5], limits.upper_rad[:5])
            scene.reset(q, 0.3)
            official.reset(q, 0.3)
            np.testing.assert_allclose(scene.tool_pose(), official.tool_pose(), atol=1e-6)


def test_position_control_reaches_targets_at_240_hz(scene: SimScene) -> None:
    target = np.array([0.4, -0.5, 0.7, 0.3, -0.6])
    scene.set_targets(target, 1.0)
    assert scene.step(1 / 30) == 8
    q_mid, _ = scene.joint_positions()
    assert 0.0 < np.abs(q_mid).max() < np.abs(target).max()  # moving, not teleported
    assert scene.step(1.0) == 240
    assert scene.time_s == pytest.approx(248 / 240)
    q, gripper = scene.joint_positions()
    np.testing.assert_allclose(q, target, atol=np.deg2rad(0.5))
    assert gripper == pytest.approx(1.0, abs=np.deg2rad(0.5))


def test_softer_gains_track_slower() -> None:
    target = np.array([0.6, 0.0, 0.0, 0.0, 0.0])
    reached = []
    for gain in (0.05, 0.3):
        with SimScene(SimSceneConfig(physics=SimPhysicsConfig(position_gain=gain))) as s:
            s.set_targets(target, 0.0)
            s.step(0.1)
            reached.append(s.joint_positions()[0][0])
    assert reached[0] < reached[1]


def test_render_and_markers(scene: SimScene) -> None:
    image = scene.render(CAMERA)
    assert image.shape == (72, 96, 3) and image.dtype == np.uint8
    p_marker_m = scene.tool_pose()[:3, 3] + np.array([0.0, 0.0, 0.05])
    scene.set_marker("target", p_marker_m, rgba=(1.0, 0.0, 0.0, 1.0), radius_m=0.02)
    with_marker = scene.render(CAMERA).astype(int)
    red = (with_marker[..., 0] > 150) & (with_marker[..., 1] < 60) & (with_marker[..., 2] < 60)
    assert red.sum() >= 8  # a 4 cm sphere at 0.7 m is ≈ 4 px across here
    scene.set_marker("target", None)
    np.testing.assert_array_equal(scene.render(CAMERA), image)
    scene.set_marker("target", np.full(3, np.nan))  # missing value: hidden too
    np.testing.assert_array_equal(scene.render(CAMERA), image)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        scene.set_marker("target", np.zeros(2))


def test_render_changes_when_the_arm_moves(scene: SimScene) -> None:
    before = scene.render(CAMERA)
    scene.reset(np.array([0.8, -0.6, 0.9, 0.5, 0.0]), 1.2)
    assert np.abs(scene.render(CAMERA).astype(int) - before).sum() > 1000


def test_scenes_are_independent() -> None:
    with SimScene() as a, SimScene() as b:
        a.reset(np.full(5, 0.3), 0.0)
        np.testing.assert_allclose(b.joint_positions()[0], 0.0, atol=1e-9)
        np.testing.assert_allclose(a.joint_positions()[0], 0.3, atol=1e-9)


def test_bad_inputs_are_specific_errors(scene: SimScene, tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"nope\.urdf does not exist"):
        SimScene(SimSceneConfig(urdf_path=str(tmp_path / "nope.urdf")))
    other = tmp_path / "one_link.urdf"
    other.write_text(
        '<robot name="x"><link name="base_link"/><link name="a"/>'
        '<joint name="j" type="revolute"><parent link="base_link"/><child link="a"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    with pytest.raises(ValueError, match="is not an SO-101 description"):
        SimScene(SimSceneConfig(urdf_path=str(other)))
    with pytest.raises(ValueError, match=r"shape \(5,\)"):
        scene.set_targets(np.zeros(6), 0.0)
    with pytest.raises(ValueError, match="finite"):
        scene.set_targets(np.array([0.0, np.nan, 0.0, 0.0, 0.0]), 0.0)
    with pytest.raises(KeyError, match="not in"):
        scene.link_pose("no_such_link")
