"""The view-dependent skin depth (``lift.skin``) on hands posed in known geometry: the synthetic
hand's palm frame has its palmar side at −z (the thumb's CMC lies 14 mm palmar of the knuckles)."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_handshadow.convert.lift import LiftConfig
from lerobot_handshadow.convert.lift.config_lift import BACK_OFFSET_M, SURFACE_OFFSET_M
from lerobot_handshadow.convert.lift.skin import seen_skin_depth_m
from lerobot_handshadow.convert.sample.synthetic_hand import anatomical_hand

THUMB_CMC, THUMB_MCP, INDEX_DIP, INDEX_TIP = 1, 2, 7, 8
CAMERA_DISTANCE_M = 0.45


def _posed(R_cam_palm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The open hand turned by ``R_cam_palm``, its wrist on the optical axis 0.45 m from the camera:
    landmarks (1, 21, 3) and their unit pixel rays (1, 21, 3)."""
    hand = anatomical_hand(1.0)
    p = (hand - hand[0]) @ R_cam_palm.T + np.array([0.0, 0.0, CAMERA_DISTANCE_M])
    return p[None], (p / np.linalg.norm(p, axis=1, keepdims=True))[None]


def _about_x(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def test_the_thumb_base_lies_a_hand_s_thickness_under_the_skin_seen_from_the_back() -> None:
    config = LiftConfig(capsule_landmarks=())
    back, palm = (seen_skin_depth_m(*_posed(_about_x(a)), config)[0] for a in (np.pi, 0.0))
    for k in (THUMB_CMC, THUMB_MCP):
        assert back[k] == pytest.approx(BACK_OFFSET_M[k], abs=1e-4)  # palmar normal ≈ along the ray
        assert palm[k] == pytest.approx(SURFACE_OFFSET_M[k], abs=1e-9)
    assert back[THUMB_CMC] >= palm[THUMB_CMC] + 0.01
    others = [k for k in range(21) if k not in (THUMB_CMC, THUMB_MCP)]
    np.testing.assert_allclose(back[others], np.asarray(SURFACE_OFFSET_M)[others])
    # The back's offset takes over linearly: half way at cos = back_full_cos / 2 (the palm normal
    # turned acos(0.25) ≈ 75.5° from the ray), whole at cos ≥ back_full_cos.
    half = seen_skin_depth_m(*_posed(_about_x(np.pi - np.arccos(0.25))), config)[0, THUMB_CMC]
    assert half == pytest.approx(0.5 * (SURFACE_OFFSET_M[THUMB_CMC] + BACK_OFFSET_M[THUMB_CMC]), abs=1e-3)


@pytest.mark.parametrize(("theta_deg", "expected"), [(30.0, "r / sin"), (5.0, "bone end"), (90.0, "offset"),
                                                     (150.0, "offset")])
def test_a_fingertip_whose_bone_comes_towards_the_camera_is_seen_on_the_bone(theta_deg, expected) -> None:
    """The index's distal bone set at ``theta_deg`` to the tip's ray (< 90°: its DIP nearer the
    camera): the ray meets the bone's cylinder r / sin θ before the tip, at most at the bone's end."""
    p, _ = _posed(_about_x(np.pi))
    tip = p[0, INDEX_TIP]
    ray = tip / np.linalg.norm(tip)
    side = np.cross(ray, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    length_m = 0.025
    theta = np.deg2rad(theta_deg)
    p[0, INDEX_DIP] = tip + length_m * (-np.cos(theta) * ray + np.sin(theta) * side)
    rays = p / np.linalg.norm(p, axis=2, keepdims=True)
    depth = seen_skin_depth_m(p, rays, LiftConfig())[0, INDEX_TIP]
    r = 0.5 * (SURFACE_OFFSET_M[INDEX_DIP] + SURFACE_OFFSET_M[INDEX_TIP])
    want = {"r / sin": r / np.sin(theta), "bone end": length_m * np.cos(theta) + r,
            "offset": SURFACE_OFFSET_M[INDEX_TIP]}[expected]
    assert depth == pytest.approx(want, rel=1e-6)
