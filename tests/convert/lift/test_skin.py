"""The view-dependent skin depth (``lift.skin``) on hands posed in known geometry: the synthetic
hand's palm frame has its palmar side at −z (the thumb's CMC lies 14 mm palmar of the knuckles,
the flexed fingers further)."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_handshadow.convert.lift import LiftConfig
from lerobot_handshadow.convert.lift.config_lift import BACK_OFFSET_M, SURFACE_OFFSET_M
from lerobot_handshadow.convert.lift.skin import back_weight, seen_skin_depth_m
from lerobot_handshadow.convert.sample.synthetic_hand import anatomical_hand

THUMB_CMC, THUMB_MCP, INDEX_DIP, INDEX_TIP = 1, 2, 7, 8
CAMERA_DISTANCE_M = 0.45
PINCH = 0.3
"""Aperture of the posed hand: fingers flexed as when holding the sample's block."""


def _posed(R_cam_palm: np.ndarray, hand: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``hand`` (default: the synthetic hand pinching) turned by ``R_cam_palm``, its wrist on the
    optical axis 0.45 m from the camera: landmarks (1, 21, 3) and their unit pixel rays (1, 21, 3)."""
    hand = anatomical_hand(PINCH) if hand is None else hand
    p = (hand - hand[0]) @ R_cam_palm.T + np.array([0.0, 0.0, CAMERA_DISTANCE_M])
    return p[None], (p / np.linalg.norm(p, axis=1, keepdims=True))[None]


def _about_x(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def test_the_thumb_base_lies_a_hand_s_thickness_under_the_skin_seen_from_the_back() -> None:
    config = LiftConfig(capsule_landmarks=())
    back, palm = (seen_skin_depth_m(*_posed(_about_x(a)), config)[0] for a in (np.pi, 0.0))
    for k in (THUMB_CMC, THUMB_MCP):
        assert back[k] == pytest.approx(BACK_OFFSET_M[k], abs=2e-4)  # palmar normal ≈ along the ray
        assert palm[k] == pytest.approx(SURFACE_OFFSET_M[k], abs=1e-9)
    assert back[THUMB_CMC] >= palm[THUMB_CMC] + 0.01
    others = [k for k in range(21) if k not in (THUMB_CMC, THUMB_MCP)]
    np.testing.assert_allclose(back[others], np.asarray(SURFACE_OFFSET_M)[others])
    # The back's weight is the cosine between the palmar normal and the ray (back_full_cos: 1):
    # half way with the normal turned 60° from the ray.
    half = seen_skin_depth_m(*_posed(_about_x(np.pi - np.pi / 3)), config)[0, THUMB_CMC]
    assert half == pytest.approx(0.5 * (SURFACE_OFFSET_M[THUMB_CMC] + BACK_OFFSET_M[THUMB_CMC]), abs=1e-3)


def test_the_palmar_side_comes_from_the_whole_hand_not_the_cmc_alone() -> None:
    """MediaPipe puts the thumb's CMC within a few mm of the knuckle plane, on either side: moved to
    the dorsal side, the hand still shows its back (the thumb and the flexed fingers lie palmar).
    A flat hand has no side to tell and keeps the front offsets; the weight falls continuously."""
    def weight(hand: np.ndarray) -> float:
        p, rays = _posed(_about_x(np.pi), hand)
        return float(back_weight(p, rays[:, 0], LiftConfig())[0])

    hand = anatomical_hand(PINCH)
    moved = hand.copy()
    moved[THUMB_CMC, 2] = +0.003  # dorsal of the knuckle plane (palm frame: palmar is −z)
    assert weight(hand) > 0.95 and weight(moved) == pytest.approx(weight(hand), abs=0.02)
    weights = []
    for flatten in (0.0, 0.5, 0.9, 1.0):
        squashed = hand.copy()
        squashed[:, 2] *= 1.0 - flatten  # towards the knuckle plane z = 0
        weights.append(weight(squashed))
    print("back weight as the hand flattens:", np.round(weights, 3))
    assert weights[1] > 0.95 and 0.0 < weights[2] < weights[1] and weights[3] == 0.0


@pytest.mark.parametrize(("theta_deg", "length_m", "expected"), [
    (45.0, 0.025, "r / sin"), (10.0, 0.025, "two radii"), (20.0, 0.005, "bone end"),
    (100.0, 0.025, "offset"), (150.0, 0.025, "offset"),
])
def test_a_fingertip_whose_bone_comes_towards_the_camera_is_seen_on_the_bone(
    theta_deg: float, length_m: float, expected: str
) -> None:
    """The index's distal bone set at ``theta_deg`` to the tip's ray (< 90°: its DIP nearer the
    camera): the ray meets the bone's cylinder r / sin θ before the tip, at most at the bone's end
    and at most two radii (``capsule_max_radii``) before it."""
    p, _ = _posed(_about_x(np.pi))
    tip = p[0, INDEX_TIP]
    ray = tip / np.linalg.norm(tip)
    side = np.cross(ray, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    theta = np.deg2rad(theta_deg)
    p[0, INDEX_DIP] = tip + length_m * (-np.cos(theta) * ray + np.sin(theta) * side)
    rays = p / np.linalg.norm(p, axis=2, keepdims=True)
    config = LiftConfig()
    depth = seen_skin_depth_m(p, rays, config)[0, INDEX_TIP]
    r = 0.5 * (SURFACE_OFFSET_M[INDEX_DIP] + SURFACE_OFFSET_M[INDEX_TIP])
    want = {"r / sin": r / np.sin(theta), "two radii": config.capsule_max_radii * r,
            "bone end": length_m * np.cos(theta) + r, "offset": SURFACE_OFFSET_M[INDEX_TIP]}[expected]
    assert depth == pytest.approx(want, rel=1e-6)
