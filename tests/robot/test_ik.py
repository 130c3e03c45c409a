"""Prioritised IK: limits, exactness, unreachable/floor flags, singularities, orientation priority."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from lerobot_handshadow.robot.ik import IKConfig, solve_ik, solve_ik_batch, solve_ik_trajectory
from lerobot_handshadow.robot.kinematics import SerialChain, load_chain
from lerobot_handshadow.robot.so101 import BUILTIN_URDF

CHAIN = load_chain()


def _random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    Q, R = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    Q = Q * np.sign(np.diagonal(R, axis1=1, axis2=2))[:, None, :]
    Q[np.linalg.det(Q) < 0, :, 0] *= -1.0
    return Q


def _poses(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.tile(np.eye(4), (len(p), 1, 1))
    T[:, :3, :3], T[:, :3, 3] = R, p
    return T


def test_limits_never_exceeded_over_10000_random_targets() -> None:
    rng = np.random.default_rng(0)
    n = 10_000
    reachable_q = rng.uniform(CHAIN.lower_rad, CHAIN.upper_rad, size=(n // 2, 5))
    T_reach = CHAIN.fk(reachable_q)
    # Arbitrary points (most unreachable: too far, inside the base, below the table, behind the robot)
    # with arbitrary orientations.
    p_any = rng.uniform([-0.8, -0.8, -0.4], [0.8, 0.8, 0.9], size=(n // 2, 3))
    T_any = _poses(_random_rotations(rng, n // 2), p_any)
    T = np.concatenate([T_reach, T_any])
    seeds = rng.uniform(CHAIN.lower_rad, CHAIN.upper_rad, size=(n, 5))
    r = solve_ik_batch(CHAIN, T, seeds)
    assert np.isfinite(r.q_rad).all()
    assert (r.q_rad >= CHAIN.lower_rad).all() and (r.q_rad <= CHAIN.upper_rad).all()
    np.testing.assert_array_equal(r.reachable, r.position_error_m <= IKConfig().reach_tol_m)
    np.testing.assert_array_equal(r.clamped_to_floor, T[:, 2, 3] < 0.05)
    far = np.linalg.norm(T[:, :3, 3], axis=1) > 0.6  # beyond the arm's reach (~0.5 m) in any direction
    assert far.sum() > 1000 and not r.reachable[far].any()
    # The achieved tool points agree with the reported errors (raised targets for floor-clamped ones).
    achieved = CHAIN.fk(r.q_rad)[:, :3, 3]
    target = T[:, :3, 3].copy()
    target[:, 2] = np.maximum(target[:, 2], 0.05)
    np.testing.assert_allclose(np.linalg.norm(achieved - target, axis=1), r.position_error_m, atol=1e-12)


def test_reachable_targets_are_met_exactly_from_a_warm_start() -> None:
    rng = np.random.default_rng(1)
    q_true = rng.uniform(CHAIN.lower_rad * 0.95, CHAIN.upper_rad * 0.95, size=(2000, 5))
    seeds = q_true + rng.normal(0.0, 0.05, size=q_true.shape)
    r = solve_ik_batch(CHAIN, CHAIN.fk(q_true), seeds, IKConfig(z_min_m=None))
    assert r.reachable.all()
    assert r.position_error_m.max() <= IKConfig().tol_m
    assert np.degrees(np.median(r.orientation_error_rad)) < 0.05
    assert np.degrees(np.percentile(r.orientation_error_rad, 99)) < 1.0
    assert np.percentile(r.iterations, 90) <= 4


def test_reachable_points_next_to_a_joint_limit_are_met_without_cycling() -> None:
    """Points reached with one joint a few mrad inside a limit, asked with an orientation the 5-joint
    arm cannot give: the orientation level drives that joint into its limit. The step must stop at
    the limit as a whole. Clipping that joint alone broke the other joints' compensation: the tool
    point jumped by up to 8 cm and the solver cycled until ``max_iters`` (5 % of these targets, and
    229 of 597 frames of the real hand video), ending anywhere in the cycle, up to 8 cm off."""
    rng = np.random.default_rng(5)
    n = 400
    lo, hi = CHAIN.lower_rad, CHAIN.upper_rad
    q_true = rng.uniform(lo * 0.8, hi * 0.8, size=(n, 5))
    joint = rng.integers(0, 4, n)  # the four joints that move the tool point
    upper = rng.random(n) < 0.5
    inside = rng.uniform(0.001, 0.01, n)
    rows = np.arange(n)
    q_true[rows, joint] = np.where(upper, hi[joint] - inside, lo[joint] + inside)
    T = CHAIN.fk(q_true)
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.uniform(np.radians(20), np.radians(60), n)[:, None, None]
    K = np.zeros((n, 3, 3))
    K[:, [2, 0, 1], [1, 2, 0]] = axis
    K -= K.transpose(0, 2, 1)
    tilt = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)  # Rodrigues
    T[:, :3, :3] = T[:, :3, :3] @ tilt
    r = solve_ik_batch(CHAIN, T, q_true, IKConfig(z_min_m=None))
    assert (r.iterations >= IKConfig().max_iters).mean() < 0.01
    assert r.position_error_m.max() < 0.02 and r.reachable.mean() > 0.85
    assert np.median(r.iterations) <= 10


def test_a_joint_a_sliver_inside_its_limit_does_not_stall_the_step() -> None:
    """Wrist roll a few µrad above its lower limit, a target 4 cm away asking for a roll beyond that
    limit: stopping the whole step where the roll meets its limit would stop it at once (a real
    sample's first frames stayed 15–23 mm off, 0 iterations); such a joint is clipped instead."""
    rng = np.random.default_rng(8)
    n = 200
    lo, hi = CHAIN.lower_rad, CHAIN.upper_rad
    q_goal = rng.uniform(lo * 0.7, hi * 0.7, size=(n, 5))
    q_goal[:, 4] = lo[4]
    T = CHAIN.fk(q_goal)
    c, s = np.cos(0.4), np.sin(0.4)
    T[:, :3, :3] = T[:, :3, :3] @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # roll past it
    seed = q_goal + np.concatenate([rng.normal(0.0, 0.1, (n, 4)), np.zeros((n, 1))], axis=1)
    seed[:, 4] = lo[4] + rng.uniform(1e-6, 5e-5, n)
    seed = np.clip(seed, lo, hi)
    r = solve_ik_batch(CHAIN, T, seed, IKConfig(z_min_m=None))
    start_m = np.linalg.norm(CHAIN.fk(seed)[:, :3, 3] - T[:, :3, 3], axis=1)
    assert np.median(start_m) > 0.02
    assert r.reachable.all() and (r.iterations > 0).all()
    assert np.isclose(r.q_rad[:, 4], lo[4]).mean() > 0.5  # the roll ends on its limit


def test_single_solve_matches_batch_and_reports_consistent_errors() -> None:
    q_true = np.array([0.3, -0.4, 0.6, 0.9, -0.7])
    T = CHAIN.fk(q_true)
    single = solve_ik(CHAIN, T, q_true + 0.05)
    batch = solve_ik_batch(CHAIN, T[None], q_true + 0.05)
    np.testing.assert_allclose(single.q_rad, batch.q_rad[0])
    achieved = CHAIN.fk(single.q_rad)
    assert single.position_error_m == pytest.approx(np.linalg.norm(achieved[:3, 3] - T[:3, 3]), abs=1e-12)
    angle = np.arccos(np.clip((np.trace(achieved[:3, :3].T @ T[:3, :3]) - 1) / 2, -1, 1))
    assert single.orientation_error_rad == pytest.approx(angle, abs=1e-7)
    assert single.reachable and not single.clamped_to_floor and single.iterations >= 1


def test_unreachable_target_goes_to_nearest_reachable_point_and_is_flagged() -> None:
    q0 = np.array([0.0, -0.5, 0.5, 0.5, 0.0])
    for direction in ([1.0, 0.0, 0.3], [0.6, 0.6, 0.5], [0.7, -0.5, 0.1]):
        u = np.array(direction) / np.linalg.norm(direction)
        T = np.eye(4)
        T[:3, 3] = np.array([0.0, 0.0, 0.1]) + 2.0 * u  # 2 m away: far out of reach
        r = solve_ik(CHAIN, T, q0, IKConfig(orientation_weight=0.0))
        assert not r.reachable and r.position_error_m > 1.4
        # The nearest point of a reach-limited arm lies on the line to the target: the arm stretches
        # towards it (checked against many random configurations: none gets closer).
        achieved = CHAIN.fk(r.q_rad)[:3, 3]
        q_rand = np.random.default_rng(2).uniform(CHAIN.lower_rad, CHAIN.upper_rad, size=(20000, 5))
        closest = np.linalg.norm(CHAIN.fk(q_rand)[:, :3, 3] - T[:3, 3], axis=1).min()
        assert np.linalg.norm(achieved - T[:3, 3]) <= closest + 1e-3


def test_floor_rule_is_configurable() -> None:
    q = np.array([0.2, 0.0, 0.3, 1.2, 0.0])  # gripper 35 mm above the table, 23 cm in front
    T = CHAIN.fk(q)
    T[2, 3] = 0.03
    clamped = solve_ik(CHAIN, T, q)
    assert clamped.clamped_to_floor and clamped.reachable
    assert CHAIN.fk(clamped.q_rad)[2, 3] == pytest.approx(0.05, abs=2e-4)
    free = solve_ik(CHAIN, T, q, IKConfig(z_min_m=None))
    assert not free.clamped_to_floor and free.reachable
    assert CHAIN.fk(free.q_rad)[2, 3] == pytest.approx(0.03, abs=2e-4)
    higher = solve_ik(CHAIN, T, q, IKConfig(z_min_m=0.08))
    assert higher.clamped_to_floor and CHAIN.fk(higher.q_rad)[2, 3] == pytest.approx(0.08, abs=1e-3)


def test_singular_configurations_stay_finite() -> None:
    straight = np.array([0.0, 0.0, 0.0, 0.0, 0.0])  # forearm and wrist in line
    rng = np.random.default_rng(3)
    targets = [
        CHAIN.fk(straight),
        _poses(np.eye(3)[None], np.array([[0.0, 0.0, 0.45]]))[0],  # straight above the pan axis
        _poses(np.eye(3)[None], np.array([[0.04, 0.0, 0.12]]))[0],  # inside the base / shoulder
    ]
    for T in targets:
        for seed in [straight, *rng.uniform(CHAIN.lower_rad, CHAIN.upper_rad, size=(5, 5))]:
            r = solve_ik(CHAIN, T, seed)
            assert np.isfinite(r.q_rad).all() and np.isfinite(r.position_error_m)
            assert (r.q_rad >= CHAIN.lower_rad).all() and (r.q_rad <= CHAIN.upper_rad).all()
    exact = solve_ik(CHAIN, targets[0], straight + 0.02)
    assert exact.reachable and exact.position_error_m < 1e-4


def _position_preserving_neighbours(q: np.ndarray, T: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Configurations near ``q`` that keep the tool point (small null-space moves, re-projected)."""
    out = []
    for _ in range(40):
        J = CHAIN.jacobian(q)[:3]
        null = np.linalg.svd(J)[2][3:]  # (2, 5) basis of the position null space
        q_new = np.clip(q + rng.normal(0, 0.05, 2) @ null, CHAIN.lower_rad, CHAIN.upper_rad)
        r = solve_ik(CHAIN, T, q_new, IKConfig(orientation_weight=0.0, tol_m=1e-7, z_min_m=None))
        if r.position_error_m < 1e-6:
            out.append(r.q_rad)
    return np.array(out)


def test_orientation_is_as_close_as_the_arm_allows() -> None:
    """Position exact; the approach is locally optimal over every configuration with the same tool
    point, and the roll then too (a 5-joint arm cannot meet an arbitrary 6-D pose)."""
    rng = np.random.default_rng(4)
    q_ref = np.array([0.4, -0.3, 0.5, 0.7, 0.2])
    T_ref = CHAIN.fk(q_ref)
    for _ in range(4):
        tilt = rng.normal(0, 0.2, 3)  # rotate the requested orientation: some of it is unreachable
        angle = np.linalg.norm(tilt)
        K = np.array([[0, -tilt[2], tilt[1]], [tilt[2], 0, -tilt[0]], [-tilt[1], tilt[0], 0]]) / angle
        T = T_ref.copy()
        T[:3, :3] = (np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K) @ T_ref[:3, :3]
        r = solve_ik(CHAIN, T, q_ref, IKConfig(z_min_m=None))
        assert r.reachable and r.position_error_m <= 1e-4
        neighbours = _position_preserving_neighbours(r.q_rad, T, rng)
        assert len(neighbours) > 10
        approach = CHAIN.fk(neighbours)[:, :3, 2] @ T[:3, 2]
        best_neighbour = np.arccos(np.clip(approach, -1, 1)).min()
        assert r.approach_error_rad <= best_neighbour + np.radians(0.2)
        # Roll: turning the roll joint either way only makes the full orientation error worse.
        for delta in (-0.05, 0.05):
            q_roll = r.q_rad.copy()
            q_roll[4] = np.clip(q_roll[4] + delta, CHAIN.lower_rad[4], CHAIN.upper_rad[4])
            R = CHAIN.fk(q_roll)[:3, :3]
            worse = np.arccos(np.clip((np.trace(R.T @ T[:3, :3]) - 1) / 2, -1, 1))
            assert worse >= r.orientation_error_rad - 1e-3


def test_trajectory_warm_start_keeps_the_branch_and_skips_missing_frames() -> None:
    t = np.linspace(0.0, 1.0, 90)
    q = np.stack([
        0.6 * np.sin(2 * np.pi * t), -0.9 + 0.5 * t, 0.9 - 0.4 * t, 0.3 + 0.3 * np.sin(np.pi * t),
        1.2 * np.cos(2 * np.pi * t),
    ], axis=1)
    assert CHAIN.fk(q)[:, 2, 3].min() > 0.1  # above the floor rule
    valid = np.ones(len(t), dtype=bool)
    valid[30:40] = False
    r = solve_ik_trajectory(CHAIN, CHAIN.fk(q), valid, q[0])
    assert np.isnan(r.q_rad[~valid]).all() and not r.reachable[~valid].any()
    np.testing.assert_array_equal(r.solved, valid)
    assert r.reachable[valid].all()
    assert np.degrees(np.abs(r.q_rad[valid] - q[valid]).max()) < 0.1
    assert np.median(r.iterations[valid]) <= 3


def test_keyframed_trajectory_matches_frame_by_frame_solving() -> None:
    t = np.linspace(0.0, 3.0, 91)
    q = np.stack([
        -0.4 + 0.3 * np.sin(t), 0.2 * np.cos(2 * t), -0.3 + 0.2 * t / 3, 1.0 + 0.2 * np.sin(3 * t),
        0.8 * np.sin(1.5 * t),
    ], axis=1)
    valid = np.ones(len(t), dtype=bool)
    valid[[5, 40, 41, 42, 43, 44, 45, 46, 47, 48, 49, 50, 77]] = False  # single drop-outs and a long gap
    T = CHAIN.fk(q)
    one_by_one = solve_ik_trajectory(CHAIN, T, valid, q[0], IKConfig(keyframe_stride=1, z_min_m=None))
    for stride in (3, 8, 200):
        keyed = solve_ik_trajectory(CHAIN, T, valid, q[0], IKConfig(keyframe_stride=stride, z_min_m=None))
        np.testing.assert_array_equal(np.isnan(keyed.q_rad), ~valid[:, None].repeat(5, axis=1))
        assert keyed.reachable[valid].all() and keyed.position_error_m[valid].max() <= 1e-4
        assert np.degrees(np.abs(keyed.q_rad - one_by_one.q_rad)[valid].max()) < 0.25
        assert np.degrees(np.abs(keyed.q_rad - q)[valid].max()) < 0.25
    with pytest.raises(ValueError, match="keyframe_stride"):
        IKConfig(keyframe_stride=0)


def test_any_user_urdf_is_solved(tmp_path: Path) -> None:
    """A user's own calibrated SO-101 (joint origins moved by a few mm / degrees) is solved as well."""
    text = BUILTIN_URDF.read_text()
    rng = np.random.default_rng(5)

    def perturb(match: re.Match[str]) -> str:
        xyz = np.array(match.group(1).split(), dtype=float) + rng.normal(0, 0.003, 3)
        rpy = np.array(match.group(2).split(), dtype=float) + rng.normal(0, 0.02, 3)
        return f'<origin xyz="{" ".join(map(str, xyz))}" rpy="{" ".join(map(str, rpy))}"/><parent'

    urdf = tmp_path / "my_so101.urdf"
    urdf.write_text(re.sub(r'<origin xyz="([^"]+)" rpy="([^"]+)"/><parent', perturb, text))
    chain: SerialChain = load_chain(urdf)
    assert not np.allclose(chain.origins, CHAIN.origins)
    q_true = rng.uniform(chain.lower_rad * 0.9, chain.upper_rad * 0.9, size=(300, 5))
    r = solve_ik_batch(chain, chain.fk(q_true), q_true + 0.03, IKConfig(z_min_m=None))
    assert r.reachable.all() and r.position_error_m.max() <= 1e-4


def test_bad_inputs_are_reported() -> None:
    with pytest.raises(ValueError, match="NaN"):
        solve_ik_batch(CHAIN, np.full((1, 4, 4), np.nan), np.zeros(5))
    with pytest.raises(ValueError, match="4×4"):
        solve_ik(CHAIN, np.eye(3), np.zeros(5))
    with pytest.raises(ValueError, match="q_seed_rad"):
        solve_ik(CHAIN, np.eye(4), np.zeros(4))
    with pytest.raises(ValueError, match="orientation_weight"):
        IKConfig(orientation_weight=2.0)
