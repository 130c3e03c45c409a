"""SerialChain FK / Jacobian against PyBullet on the official and built-in SO-101 URDFs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

from lerobot_handshadow.robot.kinematics import load_chain
from lerobot_handshadow.robot.so101 import ARM_JOINTS, BUILTIN_URDF, TOOL_FRAME


def _rotation_angles_rad(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Angles (N,) between two stacks of rotations (N, 3, 3)."""
    cos = (np.einsum("nij,nij->n", Ra, Rb) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def _pybullet_tool_poses(
    urdf: Path, joint_names: tuple[str, ...], tool: str, q_rad: np.ndarray
) -> np.ndarray:
    client = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(urdf), useFixedBase=True, physicsClientId=client)
        n_joints = pb.getNumJoints(body, client)
        info = [pb.getJointInfo(body, i, physicsClientId=client) for i in range(n_joints)]
        joint_index = {j[1].decode(): j[0] for j in info}
        link_index = {j[12].decode(): j[0] for j in info}
        poses = np.zeros((len(q_rad), 4, 4))
        for k, q in enumerate(q_rad):
            for name, value in zip(joint_names, q, strict=True):
                pb.resetJointState(body, joint_index[name], float(value), physicsClientId=client)
            state = pb.getLinkState(
                body, link_index[tool], computeForwardKinematics=True, physicsClientId=client
            )
            poses[k, :3, :3] = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            poses[k, :3, 3] = state[4]
            poses[k, 3, 3] = 1.0
        return poses
    finally:
        pb.disconnect(client)


def _assert_fk_matches_pybullet(urdf: Path, n_configs: int = 300) -> None:
    chain = load_chain(urdf)
    rng = np.random.default_rng(7)
    q = rng.uniform(chain.lower_rad, chain.upper_rad, size=(n_configs, chain.n_joints))
    ours = chain.fk(q)
    theirs = _pybullet_tool_poses(urdf, chain.joint_names, chain.tool_link, q)
    pos_err_m = np.linalg.norm(ours[:, :3, 3] - theirs[:, :3, 3], axis=1)
    ang_err_deg = np.degrees(_rotation_angles_rad(ours[:, :3, :3], theirs[:, :3, :3]))
    assert pos_err_m.max() < 1e-5, f"position error {pos_err_m.max() * 1e3:.5f} mm"
    assert ang_err_deg.max() < 0.01, f"orientation error {ang_err_deg.max():.5f} deg"


def test_fk_matches_pybullet_official_urdf(official_urdf: Path) -> None:
    _assert_fk_matches_pybullet(official_urdf)


def test_fk_matches_pybullet_builtin_urdf() -> None:
    _assert_fk_matches_pybullet(BUILTIN_URDF)


def test_chain_structure_and_limits_from_urdf() -> None:
    chain = load_chain()
    assert chain.joint_names == ARM_JOINTS
    assert chain.tool_link == TOOL_FRAME
    np.testing.assert_allclose(chain.lower_rad, [-1.91986, -1.74533, -1.69, -1.65806, -2.74385])
    np.testing.assert_allclose(chain.upper_rad, [1.91986, 1.74533, 1.69, 1.65806, 2.84121])


def test_zero_pose_matches_reference_geometry() -> None:
    T = load_chain().fk(np.zeros(5))
    np.testing.assert_allclose(T[:3, 3], [0.3914, 0.0, 0.2265], atol=1e-4)
    np.testing.assert_allclose(T[:3, 2], [1.0, 0.0, 0.0], atol=1e-4)  # approach along base +x
    assert T[:3, 0] @ np.array([0.0, 0.0, -1.0]) > 0.99  # tool x ≈ base −z


def test_batched_fk_equals_single_fk() -> None:
    chain = load_chain()
    q = np.random.default_rng(1).uniform(chain.lower_rad, chain.upper_rad, size=(20, 5))
    batched = chain.fk(q)
    for k in range(len(q)):
        np.testing.assert_allclose(batched[k], chain.fk(q[k]), atol=1e-12)


def test_jacobian_matches_finite_differences() -> None:
    chain = load_chain()
    rng = np.random.default_rng(3)
    h = 1e-6
    for q in rng.uniform(chain.lower_rad, chain.upper_rad, size=(25, 5)):
        J = chain.jacobian(q)
        assert J.shape == (6, 5)
        for i in range(5):
            dq = np.zeros(5)
            dq[i] = h
            Tp, Tm = chain.fk(q + dq), chain.fk(q - dq)
            v = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            dR = Tp[:3, :3] @ Tm[:3, :3].T
            w = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]]) / 2 / (2 * h)
            np.testing.assert_allclose(J[:3, i], v, atol=1e-7)
            np.testing.assert_allclose(J[3:, i], w, atol=1e-6)


def _random_urdf(path: Path, rng: np.random.Generator) -> None:
    """A 4-joint chain with arbitrary axes and fixed joints between and after the joints."""
    links = ["root", "a", "a_fixed", "b", "c", "c_fixed", "d", "tip"]
    joints = [("j1", "revolute", "0 0 1"), ("f1", "fixed", None), ("j2", "revolute", "0.3 -0.5 0.8"),
              ("j3", "continuous", "1 0 0"), ("f2", "fixed", None), ("j4", "revolute", "0 1 0"),
              ("f3", "fixed", None)]
    parts = ['<robot name="random">'] + [f'<link name="{n}"/>' for n in links]
    for k, (name, kind, axis) in enumerate(joints):
        xyz = " ".join(f"{v:.6f}" for v in rng.uniform(-0.1, 0.1, 3))
        rpy = " ".join(f"{v:.6f}" for v in rng.uniform(-np.pi, np.pi, 3))
        body = f'<origin xyz="{xyz}" rpy="{rpy}"/><parent link="{links[k]}"/><child link="{links[k + 1]}"/>'
        if axis is not None:
            body += f'<axis xyz="{axis}"/>'
        if kind == "revolute":
            body += '<limit lower="-2.0" upper="1.5" effort="1" velocity="1"/>'
        parts.append(f'<joint name="{name}" type="{kind}">{body}</joint>')
    path.write_text("".join(parts) + "</robot>")


def test_any_user_urdf_with_fixed_joints_and_arbitrary_axes(tmp_path: Path) -> None:
    urdf = tmp_path / "random.urdf"
    _random_urdf(urdf, np.random.default_rng(11))
    chain = load_chain(urdf, base_link="root", tool_link="tip")
    assert chain.joint_names == ("j1", "j2", "j3", "j4")
    assert np.isinf(chain.lower_rad[2]) and np.isinf(chain.upper_rad[2])
    q = np.random.default_rng(5).uniform(-2.0, 1.5, size=(100, 4))
    ours = chain.fk(q)
    theirs = _pybullet_tool_poses(urdf, chain.joint_names, "tip", q)
    assert np.abs(ours[:, :3, 3] - theirs[:, :3, 3]).max() < 1e-5
    assert _rotation_angles_rad(ours[:, :3, :3], theirs[:, :3, :3]).max() < np.radians(0.01)


def test_bad_urdf_inputs_are_reported(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_chain(tmp_path / "missing.urdf")
    with pytest.raises(ValueError, match=r"no kinematic path.*nonexistent_link"):
        load_chain(BUILTIN_URDF, tool_link="nonexistent_link")
    prismatic = tmp_path / "prismatic.urdf"
    prismatic.write_text(
        '<robot name="p"><link name="base_link"/><link name="gripper_frame_link"/>'
        '<joint name="slide" type="prismatic"><parent link="base_link"/><child link="gripper_frame_link"/>'
        '<axis xyz="1 0 0"/><limit lower="0" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    with pytest.raises(ValueError, match="'slide' has type 'prismatic'"):
        load_chain(prismatic)
    with pytest.raises(ValueError, match=r"shape \(5,\) or \(N, 5\)"):
        load_chain().fk(np.zeros(4))
