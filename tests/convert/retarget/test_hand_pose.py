"""Target gripper pose from landmarks, and the synthetic hand that inverts it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lerobot_handshadow.convert.retarget.gripper import GripperConfig, GripperEstimator
from lerobot_handshadow.convert.retarget.hand_pose import (
    HandPoseConfig,
    gripper_target_from_landmarks,
    gripper_targets_from_landmarks,
    hand_frame,
)
from lerobot_handshadow.convert.sample.synthetic_hand import (
    SyntheticHandConfig,
    anatomical_hand,
    hand_landmarks_for_gripper,
)
from lerobot_handshadow.robot.kinematics import load_chain

ALL = np.ones(21, dtype=bool)


def _angle_rad(Ra: np.ndarray, Rb: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(Ra.T @ Rb) - 1.0) / 2.0, -1.0, 1.0)))


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q * np.sign(np.diag(R))
    return Q if np.linalg.det(Q) > 0 else -Q


def _hand_posed_like_gripper(q_rad: np.ndarray, config: HandPoseConfig) -> tuple[np.ndarray, np.ndarray]:
    """Landmarks of a hand laid onto the SO-101 gripper at ``q_rad``: thumb along the moving jaw,
    index along the fixed jaw, fingers pointing along the approach. The jaw opening direction is
    read from the URDF (⟂ the gripper joint axis and the approach, towards the moving jaw's mass
    centre), not from ``hand_pose``'s rotation."""
    T_tool = load_chain().fk(q_rad)
    jaw = load_chain(tool_link="moving_jaw_so101_v1_link")
    T_jaw, _, jaw_axes = jaw.frames(np.r_[q_rad, 0.3][None])
    moving_jaw_com = T_jaw[0] @ np.array([-0.00157495, -0.0300244, 0.0192755, 1.0])
    approach = T_tool[:3, 2]
    side = np.cross(jaw_axes[0, 5], approach)
    side *= np.sign(side @ (moving_jaw_com[:3] - T_tool[:3, 3])) / np.linalg.norm(side)
    normal = np.cross(side, approach)
    c = T_tool[:3, 3] - T_tool[:3, :3] @ np.array(config.tool_offset_m)
    p = np.tile(c, (21, 1))
    p[2] = c + 0.022 * side  # thumb MCP on the moving-jaw side
    p[5] = c - 0.022 * side  # index MCP on the fixed-jaw side
    p[4] = p[2] + 0.06 * approach - 0.01 * side  # fingertips forward, slightly towards each other
    p[8] = p[5] + 0.07 * approach + 0.07 / 6 * side  # (the same angle to the approach as the thumb)
    p[3], p[7] = 0.5 * (p[2] + p[4]), 0.5 * (p[5] + p[8])
    p[1] = p[2] - 0.03 * (p[4] - p[2]) / np.linalg.norm(p[4] - p[2])  # CMC in line with the thumb
    for k, mcp in enumerate((9, 13, 17)):  # the other knuckles beyond the index, nearer the wrist
        p[mcp] = p[5] - 0.019 * (k + 1) * side - 0.005 * (k + 1) * approach
    p[0] = c - 0.08 * approach + 0.01 * normal
    return p, T_tool


@pytest.mark.parametrize("jaw_axis", ["knuckles", "thumb_index"])
@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (0.0, 0.0, 0.06), (0.01, -0.02, 0.05)])
def test_hand_posed_like_the_gripper_asks_for_exactly_that_pose(
    offset: tuple[float, float, float], jaw_axis: str
) -> None:
    """A hand laid on the jaws with its knuckle line across the approach: both jaw axes agree
    (the tips converge symmetrically, so ``d`` is the approach and ``e1`` the jaw line)."""
    config = HandPoseConfig(tool_offset_m=offset, jaw_axis=jaw_axis)
    chain = load_chain()
    rng = np.random.default_rng(2)
    for q in rng.uniform(chain.lower_rad * 0.8, chain.upper_rad * 0.8, size=(20, 5)):
        p, T_tool = _hand_posed_like_gripper(q, config)
        target = gripper_target_from_landmarks(p, ALL, config)
        assert target is not None and not target.used_wrist_fallback
        np.testing.assert_allclose(target.T_base_tool[:3, 3], T_tool[:3, 3], atol=1e-9)
        assert _angle_rad(target.T_base_tool[:3, :3], T_tool[:3, :3]) < 1e-7
        # Without the fixed hand→tool rotation (the reference implementation) this hand is far off.
        assert _angle_rad(target.R_base_hand, T_tool[:3, :3]) > np.radians(60.0)


def test_paper_construction_axes() -> None:
    p = anatomical_hand(0.4)
    c, R, fallback = hand_frame(p, ALL, HandPoseConfig(jaw_axis="thumb_index", thumb_base="mcp"))
    assert not fallback
    np.testing.assert_allclose(c, 0.5 * (p[2] + p[5]))
    np.testing.assert_allclose(R[:, 0], (p[5] - p[2]) / np.linalg.norm(p[5] - p[2]))
    u = (p[4] - p[2]) / np.linalg.norm(p[4] - p[2]) + (p[8] - p[5]) / np.linalg.norm(p[8] - p[5])
    assert abs(R[:, 2] @ u) < 1e-12 and R[:, 1] @ u > 0.0  # e2 is d made ⟂ e1, e3 ⟂ d
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_knuckle_construction_axes() -> None:
    """The default: the approach ``e2`` is the fingers' direction ``d`` itself (thumb CMC → tip plus
    index MCP → tip), ``e1`` the knuckle line index → little MCP made ⟂ ``d``; without the little MCP
    the line is thumb → index MCP. ``thumb_base: mcp`` starts the thumb at its MCP (the paper)."""
    p = anatomical_hand(0.4)
    c, R, fallback = hand_frame(p, ALL)
    assert not fallback
    np.testing.assert_allclose(c, 0.5 * (p[2] + p[5]))
    paper_thumb = HandPoseConfig(thumb_base="mcp")
    u_index = (p[8] - p[5]) / np.linalg.norm(p[8] - p[5])
    approach = {}
    for base, config in ((1, HandPoseConfig()), (2, paper_thumb)):
        u = (p[4] - p[base]) / np.linalg.norm(p[4] - p[base]) + u_index
        approach[base] = hand_frame(p, ALL, config)[1][:, 1]
        np.testing.assert_allclose(approach[base], u / np.linalg.norm(u), atol=1e-12)
    assert np.degrees(np.arccos(approach[1] @ approach[2])) > 1.0  # the two bases differ on this hand
    no_cmc = ALL.copy()
    no_cmc[1] = False
    assert hand_frame(p, no_cmc)[2] and not hand_frame(p, no_cmc, paper_thumb)[2]  # no CMC: wrist fallback
    k = p[17] - p[5]
    assert abs(R[:, 2] @ k) < 1e-12 and R[:, 0] @ k > 0.0  # e1 in the plane of d and the knuckle line
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    no_pinky = ALL.copy()
    no_pinky[17] = False
    _, R_thumb, _ = hand_frame(p, no_pinky)
    assert abs(R_thumb[:, 2] @ (p[5] - p[2])) < 1e-12 and R_thumb[:, 0] @ (p[5] - p[2]) > 0.0
    with pytest.raises(ValueError, match="jaw_axis"):
        HandPoseConfig(jaw_axis="index_thumb")
    with pytest.raises(ValueError, match="thumb_base"):
        HandPoseConfig(thumb_base="ip")


def test_target_is_equivariant_under_rigid_motion() -> None:
    rng = np.random.default_rng(4)
    p = anatomical_hand(0.3)
    base = gripper_target_from_landmarks(p, ALL)
    for _ in range(10):
        R, t = _random_rotation(rng), rng.uniform(-1, 1, 3)
        moved = gripper_target_from_landmarks(p @ R.T + t, ALL)
        expected = np.eye(4)
        expected[:3, :3], expected[:3, 3] = R, t
        np.testing.assert_allclose(moved.T_base_tool, expected @ base.T_base_tool, atol=1e-12)


def test_fallbacks_and_rejections() -> None:
    p = anatomical_hand(0.5)
    no_tip = ALL.copy()
    no_tip[8] = False
    target = gripper_target_from_landmarks(p, no_tip)
    assert target is not None and target.used_wrist_fallback
    c = 0.5 * (p[2] + p[5])
    d = (c - p[0]) / np.linalg.norm(c - p[0])
    assert abs(target.R_base_hand[:, 2] @ d) < 1e-12  # e3 ⟂ wrist→centre
    no_tip_no_wrist = no_tip.copy()
    no_tip_no_wrist[0] = False
    assert gripper_target_from_landmarks(p, no_tip_no_wrist) is None
    for missing in (2, 5):
        mask = ALL.copy()
        mask[missing] = False
        assert gripper_target_from_landmarks(p, mask) is None
    # MediaPipe's palm view puts the thumb MCP onto the index MCP: the knuckle row still gives the
    # jaw line (a target); the paper's thumb → index line has no length (degenerate, none).
    thumb_on_index = p.copy()
    thumb_on_index[2] = thumb_on_index[5] + 1e-4
    assert gripper_target_from_landmarks(thumb_on_index, ALL) is not None
    paper_line = HandPoseConfig(jaw_axis="thumb_index")
    assert gripper_target_from_landmarks(thumb_on_index, ALL, paper_line) is None
    track = gripper_targets_from_landmarks(thumb_on_index[None], ALL[None], paper_line)
    assert track.degenerate[0] and not track.valid[0] and track.path[0] == 0
    collapsed = p.copy()
    collapsed[17] = collapsed[5] + 1e-4  # no knuckle row
    assert gripper_target_from_landmarks(collapsed, ALL) is None
    assert gripper_targets_from_landmarks(collapsed[None], ALL[None]).degenerate[0]
    with pytest.raises(ValueError, match=r"\(21, 3\)"):
        gripper_target_from_landmarks(p[:20], ALL[:20])


@pytest.mark.parametrize("jaw_axis", ["knuckles", "thumb_index"])
def test_a_degenerate_frame_takes_the_palm_plane_and_the_paper_setting_drops_it(jaw_axis: str) -> None:
    """Fingertip directions along the jaw line (the knuckles, or the paper's thumb → index MCP): the
    frame is degenerate; the palm fallback builds d from wrist → index/little MCP midpoint, so e3 ⟂
    that and ⟂ the jaw line."""
    p = anatomical_hand(0.5)
    line = p[17] - p[5] if jaw_axis == "knuckles" else p[5] - p[2]
    e1 = line / np.linalg.norm(line)
    p[4], p[8] = p[1] + 0.07 * e1, p[5] + 0.06 * e1  # from the thumb CMC, the default thumb base
    config = HandPoseConfig(jaw_axis=jaw_axis)
    track = gripper_targets_from_landmarks(p[None], ALL[None], config)
    assert track.valid[0] and track.degenerate[0] and track.path[0] == 3
    d_palm = 0.5 * (p[5] + p[17]) - p[0]
    e3 = track.R_base_hand[0][:, 2]
    assert abs(e3 @ d_palm) < 1e-9 and abs(e3 @ e1) < 1e-9
    target = gripper_target_from_landmarks(p, ALL, config)
    assert target is not None and target.used_palm_fallback
    paper = HandPoseConfig(degenerate_fallback="none", jaw_axis=jaw_axis)
    assert gripper_target_from_landmarks(p, ALL, paper) is None
    assert gripper_targets_from_landmarks(p[None], ALL[None], paper).path[0] == 0
    if jaw_axis == "thumb_index":
        no_pinky = ALL.copy()
        no_pinky[17] = False
        assert gripper_target_from_landmarks(p, no_pinky, config) is None  # the palm needs the little MCP
    regular = gripper_targets_from_landmarks(anatomical_hand(0.5)[None], ALL[None], config)
    assert regular.path[0] == 1 and not regular.degenerate[0]
    with pytest.raises(ValueError, match="degenerate_fallback"):
        HandPoseConfig(degenerate_fallback="wrist")


def test_a_whole_track_at_once_equals_frame_by_frame() -> None:
    """The converter's batched targets: every frame as the per-frame function gives it (bit for bit),
    with the fallbacks and rejections mixed in one track; a non-finite landmark counts as missing."""
    rng = np.random.default_rng(5)
    T = 40
    p = np.stack([anatomical_hand(rng.uniform(0.1, 1.2)) @ _random_rotation(rng).T + rng.uniform(-1, 1, 3)
                  for _ in range(T)])
    valid = np.ones((T, 21), dtype=bool)
    valid[1::6, 8] = False  # tip missing: wrist fallback
    valid[2::6, [0, 4]] = False  # tip and wrist missing: no target
    valid[3::6, 2] = False  # thumb MCP missing: no target
    p[4::6, 17] = p[4::6, 5] + 1e-4  # collapsed knuckle row (the jaw line): no target
    p[5::6, 4] = np.nan  # flagged valid but not finite: as if missing (wrist fallback)
    config = HandPoseConfig(tool_offset_m=(0.01, -0.02, 0.05))
    track = gripper_targets_from_landmarks(p, valid, config)
    for t in range(T):
        one = gripper_target_from_landmarks(p[t], valid[t], config)
        assert track.valid[t] == (one is not None)
        if one is None:
            assert np.isnan(track.T_base_tool[t]).all()
            continue
        np.testing.assert_array_equal(track.T_base_tool[t], one.T_base_tool)
        np.testing.assert_array_equal(track.R_base_hand[t], one.R_base_hand)
        assert track.used_wrist_fallback[t] == one.used_wrist_fallback == (t % 6 in (1, 5))
    np.testing.assert_array_equal(track.valid, [t % 6 not in (2, 3, 4) for t in range(T)])
    with pytest.raises(ValueError, match=r"\(T, 21, 3\)"):
        gripper_targets_from_landmarks(p[:, :20], valid[:, :20])


def test_thumb_on_fixed_jaw_turns_target_180_degrees_about_approach() -> None:
    p = anatomical_hand(0.2)
    moving = gripper_target_from_landmarks(p, ALL, HandPoseConfig(tool_offset_m=(0, 0, 0)))
    fixed = gripper_target_from_landmarks(p, ALL, HandPoseConfig(tool_offset_m=(0, 0, 0), thumb_jaw="fixed"))
    np.testing.assert_allclose(fixed.T_base_tool[:3, 2], moving.T_base_tool[:3, 2], atol=1e-12)
    np.testing.assert_allclose(fixed.T_base_tool[:3, 0], -moving.T_base_tool[:3, 0], atol=1e-12)
    np.testing.assert_allclose(fixed.T_base_tool[:3, 3], moving.T_base_tool[:3, 3], atol=1e-12)


@pytest.mark.parametrize("handedness", ["Right", "Left"])
@pytest.mark.parametrize("mode", ["offset", "normal", "binary"])
def test_synthetic_hand_recovers_pose_and_opening(handedness: str, mode: str) -> None:
    config = SyntheticHandConfig(gripper=GripperConfig(mode=mode), handedness=handedness)
    chain = load_chain()
    rng = np.random.default_rng(8)
    lo = max(config.gripper.min_rad, config.gripper.offset_rad if mode == "offset" else 0.0)
    hi = np.pi / 2 + (config.gripper.offset_rad if mode == "offset" else 0.0)
    for q in rng.uniform(chain.lower_rad, chain.upper_rad, size=(8, 5)):
        T = chain.fk(q)
        opening = float(rng.uniform(lo, hi))
        p = hand_landmarks_for_gripper(T, opening, config)
        target = gripper_target_from_landmarks(p, ALL, config.hand_pose)
        np.testing.assert_allclose(target.T_base_tool, T, atol=1e-9)
        angle = GripperEstimator(config.gripper).update(p, ALL).angle_rad
        if mode == "binary":
            is_open = opening >= config.gripper.binary_threshold_rad
            assert angle == (config.gripper.max_rad if is_open else config.gripper.min_rad)
        else:
            assert angle == pytest.approx(opening, abs=1e-9)


def test_synthetic_hand_is_anatomically_plausible() -> None:
    config = SyntheticHandConfig()
    T = load_chain().fk(np.array([0.2, -0.3, 0.4, 0.6, -0.5]))
    for opening in (config.gripper.min_rad, 0.7, 1.39):
        p = hand_landmarks_for_gripper(T, opening, config)
        fingers = [(a, a + 1) for f in (5, 9, 13, 17) for a in (f, f + 1, f + 2)]
        bones = [(0, 1), (1, 2), (2, 3), (3, 4), *fingers]
        lengths_m = np.array([np.linalg.norm(p[b] - p[a]) for a, b in bones])
        assert np.all((lengths_m > 0.015) & (lengths_m < 0.05)), lengths_m
        wrist_to_mcp_m = np.linalg.norm(p[[5, 9, 13, 17]] - p[0], axis=1)
        assert np.all((wrist_to_mcp_m > 0.07) & (wrist_to_mcp_m < 0.1))
        knuckle_gaps_m = np.linalg.norm(np.diff(p[[5, 9, 13, 17]], axis=0), axis=1)
        assert np.all((knuckle_gaps_m > 0.015) & (knuckle_gaps_m < 0.03))
        # The three other fingers curl: their tips are nearer the wrist than a straight finger's would be.
        for mcp in (9, 13, 17):
            straight_m = np.linalg.norm(p[mcp] - p[0]) + sum(
                np.linalg.norm(p[mcp + k + 1] - p[mcp + k]) for k in range(3)
            )
            assert np.linalg.norm(p[mcp + 3] - p[0]) < 0.9 * straight_m
    closed = hand_landmarks_for_gripper(T, config.gripper.min_rad, config)
    assert np.linalg.norm(closed[4] - closed[8]) < 0.01  # thumb and index pads touch when closed
    wide = hand_landmarks_for_gripper(T, 1.39, config)
    assert np.linalg.norm(wide[4] - wide[8]) > 0.09


def test_synthetic_hand_size_and_bad_requests() -> None:
    T = load_chain().fk(np.zeros(5))
    small = SyntheticHandConfig(scale=0.8)
    p = hand_landmarks_for_gripper(T, 0.8, small)
    target = gripper_target_from_landmarks(p, ALL, small.hand_pose)
    np.testing.assert_allclose(target.T_base_tool, T, atol=1e-9)
    assert GripperEstimator(small.gripper).update(p, ALL).angle_rad == pytest.approx(0.8, abs=1e-9)
    with pytest.raises(ValueError, match="not producible"):
        hand_landmarks_for_gripper(T, 1.6, SyntheticHandConfig())  # offset mode tops out at π/2 − 0.175
    with pytest.raises(ValueError, match="4×4"):
        hand_landmarks_for_gripper(T[:3], 0.5)
    assert dataclasses.replace(small, scale=1.0) == SyntheticHandConfig()
