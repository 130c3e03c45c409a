"""The lift stage's fit against rendered ground truth: a rendered hand (``hand_render``), its true
pixels, and as the detector's shape the true hand moved, turned, resized and perturbed the way
MediaPipe's world landmarks are (their own frame and scale, a few millimetres of shape error)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from lerobot_handshadow.convert.depth.deproject import DeprojectConfig, deproject_landmarks, sample_depth
from lerobot_handshadow.convert.lift import LiftConfig, LiftStatus, fit_hands
from lerobot_handshadow.convert.lift.bones import bone_sample_pixels
from lerobot_handshadow.convert.lift.config_lift import SURFACE_OFFSET_M
from lerobot_handshadow.convert.sample.builtin import (
    SampleConfig,
    render_sample_frames,
    sample_scene,
    sample_truth,
)
from lerobot_handshadow.convert.sample.hand_render import Box, HandRenderer
from lerobot_handshadow.convert.sample.synthetic_hand import anatomical_hand
from lerobot_handshadow.types import Intrinsics, RigidTransform

THUMB_MCP, INDEX_TIP = 2, 8


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _detector_shape(p_cam_m: np.ndarray, rng: np.random.Generator, noise_m: float = 0.003) -> np.ndarray:
    """(B, 21, 3) shapes in arbitrary frames: centred, rotated, scaled by 0.9, with shape noise."""
    out = []
    for p in p_cam_m:
        shape = (p - p.mean(axis=0)) @ _rotation(rng).T * 0.9
        out.append(shape + rng.normal(scale=noise_m, size=shape.shape))
    return np.array(out)


def _exact_hand() -> tuple[Intrinsics, np.ndarray, np.ndarray, np.ndarray]:
    """A hand 0.45 m in front of a pinhole camera, its pixels (21, 2), the depth of the skin over
    each joint (21,) (along the optical axis ≈ along the ray here) and, as the detector's shape, the
    hand itself centred (21, 3): a fit with nothing to get wrong."""
    intr = Intrinsics(width=640, height=480, fx=615.0, fy=615.0, cx=319.5, cy=239.5)
    p_cam = anatomical_hand(0.5) @ _rotation(np.random.default_rng(3)).T + np.array([0.0, 0.0, 0.45])
    uv = p_cam[:, :2] / p_cam[:, 2:] * 615.0 + np.array([319.5, 239.5])
    return intr, uv, p_cam[:, 2] - np.asarray(SURFACE_OFFSET_M), p_cam - p_cam.mean(axis=0)


@pytest.fixture(scope="module")
def rendered():
    """Five rendered frames of the sample motion (the block held in two of them) and their truth."""
    config = SampleConfig(duration_s=0.4, fps=10.0)
    truth = sample_truth(config)
    frames = list(render_sample_frames(config, truth))
    return config, truth, frames


def _lift(config, truth, depths, shapes, lift: LiftConfig | None = None):
    intr = config.intrinsics
    z = np.stack([sample_depth(truth.uv_px[k], d) for k, d in enumerate(depths)])
    fitted = fit_hands(truth.uv_px, shapes, z, intr, lift or LiftConfig())
    old = np.stack([deproject_landmarks(truth.uv_px[k], d, intr, DeprojectConfig()).p_cam_m
                    for k, d in enumerate(depths)])
    return fitted, old


def test_fit_places_the_hand_on_its_joints_not_on_its_skin(rendered) -> None:
    """Measured: median 3-D error 3.9 mm for the fit against 13.1 mm for the per-landmark deprojection
    (which sees the skin, ≈ 1 cm in front of the joints); bound 6 mm (2×), and the fit must beat it 2×."""
    config, truth, frames = rendered
    shapes = _detector_shape(truth.p_cam_m, np.random.default_rng(0))
    fitted, old = _lift(config, truth, [f.depth_m for f in frames], shapes)
    assert (fitted.status == LiftStatus.OK).all()
    err_new = np.linalg.norm(fitted.p_cam_m - truth.p_cam_m, axis=2) * 1e3
    err_old = np.linalg.norm(old - truth.p_cam_m, axis=2) * 1e3
    print(f"median error fit {np.median(err_new):.1f} mm, depth {np.nanmedian(err_old):.1f} mm")
    assert np.median(err_new) <= 6.0
    assert np.median(err_new) * 2.0 <= np.nanmedian(err_old)
    np.testing.assert_allclose(fitted.scale, 1 / 0.9, rtol=0.1)


def test_an_occluded_fingertip_is_flagged_and_placed_by_the_shape(rendered) -> None:
    """A box 4 cm in front of the index tip: its depth reads the box; the fit flags the tip and
    puts it on its pixel ray at the hand's depth. Measured: 4.4 mm error against 52 mm for the
    deprojection; bounds 10 mm and 30 mm."""
    config, truth, _ = rendered
    k = 0
    tip = truth.p_cam_m[k, INDEX_TIP]
    box = Box(tip - 0.04 * tip / np.linalg.norm(tip), np.eye(3), np.full(3, 0.012))
    T_cam_base = RigidTransform(truth.T_base_cam[:3, :3], truth.T_base_cam[:3, 3]).inverse()
    renderer = HandRenderer(config.intrinsics, config.render, sample_scene(config, T_cam_base))
    depth = renderer.render(truth.p_cam_m[k], (box,)).depth_m
    shapes = _detector_shape(truth.p_cam_m[k : k + 1], np.random.default_rng(1))
    one = replace(truth, uv_px=truth.uv_px[k : k + 1], p_cam_m=truth.p_cam_m[k : k + 1])
    fitted, old = _lift(config, one, [depth], shapes)
    assert fitted.status[0] == LiftStatus.OK
    assert not fitted.consistent[0, INDEX_TIP] and fitted.residual_m[0, INDEX_TIP] < -0.02
    err_new = np.linalg.norm(fitted.p_cam_m[0, INDEX_TIP] - tip) * 1e3
    err_old = np.linalg.norm(old[0, INDEX_TIP] - tip) * 1e3
    print(f"index tip error fit {err_new:.1f} mm, depth {err_old:.1f} mm")
    assert err_new <= 10.0 and err_old >= 30.0
    assert fitted.consistent[0].sum() >= 15  # the rest of the hand stays as measured


def test_a_joint_under_the_palm_s_edge_takes_its_bones_visible_surface(rendered) -> None:
    """Seen from the stand, the thumb MCP projects onto the palm's edge, whose surface lies ≈ 2 cm
    in front of the joint: within the consistency band, so with the view-independent skin offset
    (``skin_model: fixed``) its own depth is kept, ≈ 9 mm too near. Its proximal phalanx is
    visible: sampled along the bone and extrapolated, it puts the joint within a few mm. Measured
    over the five frames: thumb MCP median 8.8 mm without the bones, 3.1 with; the whole hand 3.89 →
    2.94 mm. Bounds: 6 mm and 0.6× for the thumb MCP, no worse overall."""
    config, truth, frames = rendered
    z = np.stack([sample_depth(truth.uv_px[k], f.depth_m) for k, f in enumerate(frames)])
    px = bone_sample_pixels(truth.uv_px, 3)
    one_px = DeprojectConfig(window_px=1)
    bones = np.stack([sample_depth(px[k], f.depth_m, one_px) for k, f in enumerate(frames)])
    shapes = _detector_shape(truth.p_cam_m, np.random.default_rng(0))
    errors = {}
    for label, bone_depth in (("own", None), ("bones", bones)):
        lift = LiftConfig(skin_model="fixed")
        fitted = fit_hands(truth.uv_px, shapes, z, config.intrinsics, lift, bone_depth)
        assert (fitted.status == LiftStatus.OK).all()
        errors[label] = np.linalg.norm(fitted.p_cam_m - truth.p_cam_m, axis=2) * 1e3
    own, with_bones = np.median(errors["own"][:, THUMB_MCP]), np.median(errors["bones"][:, THUMB_MCP])
    print(f"thumb MCP {own:.1f} → {with_bones:.1f} mm; all {np.median(errors['own']):.2f} → "
          f"{np.median(errors['bones']):.2f} mm")
    assert with_bones <= 6.0 and with_bones <= 0.6 * own
    assert np.median(errors["bones"]) <= np.median(errors["own"])


def test_no_depth_implausible_size_and_missing_shape_are_told_apart(rendered) -> None:
    config, truth, frames = rendered
    shapes = _detector_shape(truth.p_cam_m[:3], np.random.default_rng(2))
    depths = [frames[0].depth_m, np.zeros_like(frames[1].depth_m), frames[2].depth_m]
    shapes[2] *= 3.0  # a shape three times the hand's size cannot fit
    shapes = np.concatenate([shapes, np.full((1, 21, 3), np.nan)])
    one = replace(truth, uv_px=truth.uv_px[:4], p_cam_m=truth.p_cam_m[:4])
    fitted, _ = _lift(config, one, [*depths, frames[3].depth_m], shapes)
    expected = [LiftStatus.OK, LiftStatus.NO_DEPTH, LiftStatus.REJECTED, LiftStatus.NO_SHAPE]
    assert list(fitted.status) == expected
    assert np.isnan(fitted.p_cam_m[1:]).all() and np.isfinite(fitted.p_cam_m[0]).all()


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [("method", "mesh", "'fit' or 'depth'"), ("consistency_m", 0.0, "consistency_m"),
     ("surface_offset_m", (0.01,) * 20, "21 values"), ("scale_range", (1.2, 2.0), "0 < lo < 1 < hi"),
     ("min_consistent", 2, "min_depth_landmarks <= min_consistent"),
     ("bone_samples", 2, r"0 \(off\) or >= 3"), ("bone_flat_m", 0.0, "bone_flat_m"),
     ("soft_m", 0.0, "soft_m"), ("skin_model", "mesh", "'view' or 'fixed'"),
     ("back_offset_m", (0.01,) * 20, "back_offset_m needs 21 values"), ("back_full_cos", 0.0, r"\(0, 1\]"),
     ("capsule_landmarks", (4, 21), "indices 0..20")],
)
def test_config_errors_name_the_key(field: str, value: object, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        LiftConfig(**{field: value})


def test_depth_behind_the_fitted_hand_is_the_shape_s_error_in_front_an_occluder() -> None:
    """The thumb tip's measured depth against an exact shape shifted 3 cm: 3 cm *behind* the fitted
    hand is kept (the shape is short there, as MediaPipe's thumb often is: 40 mm thumb tip → index
    MCP against 76 mm on the built-in sample), 3 cm in front (an occluder) and 10 cm behind (the
    table past a depth edge) are flagged. ``behind_m = consistency_m`` makes the test symmetric."""
    intr, uv, skin_z, shape = _exact_hand()
    cases = {0.03: True, -0.03: False, 0.10: False}
    z = np.tile(skin_z, (len(cases), 1))
    z[:, 4] += list(cases)
    fitted = fit_hands(np.tile(uv, (3, 1, 1)), np.tile(shape, (3, 1, 1)), z, intr, LiftConfig())
    assert (fitted.status == LiftStatus.OK).all()
    assert list(fitted.consistent[:, 4]) == list(cases.values())
    symmetric = fit_hands(uv[None], shape[None], z[:1], intr, LiftConfig(behind_m=LiftConfig().consistency_m))
    assert not symmetric.consistent[0, 4]
    with pytest.raises(ValueError, match="behind_m"):
        LiftConfig(behind_m=0.01)


def test_a_depth_crossing_the_band_s_edge_moves_the_landmark_continuously() -> None:
    """The index tip's measured depth swept from 5 to 25 mm in front of an exact hand in 0.25 mm steps:
    at the band's front edge (15 mm) it passes from its measured depth to the hand's. With the
    default ramp (5 mm) no step moves it more than 2.5 mm (measured 1.75); with a hard edge one jumps
    ≥ 10 mm (measured 15.7)."""
    intr, uv, skin_z, shape = _exact_hand()
    front_m = np.arange(0.005, 0.025, 0.00025)
    z = np.tile(skin_z, (len(front_m), 1))
    z[:, INDEX_TIP] -= front_m
    steps = {}
    for label, soft in (("ramp", LiftConfig().soft_m), ("hard", 1e-7)):
        fitted = fit_hands(np.tile(uv, (len(z), 1, 1)), np.tile(shape, (len(z), 1, 1)), z, intr,
                           LiftConfig(soft_m=soft))
        assert (fitted.status == LiftStatus.OK).all()
        assert fitted.consistent[0, INDEX_TIP] and not fitted.consistent[-1, INDEX_TIP]
        steps[label] = np.abs(np.diff(fitted.p_cam_m[:, INDEX_TIP, 2])).max() * 1e3
    print(f"largest step: ramp {steps['ramp']:.2f} mm, hard edge {steps['hard']:.2f} mm")
    assert steps["ramp"] <= 2.5 and steps["hard"] >= 10.0


def test_the_view_s_skin_depth_lifts_the_thumb_s_base_and_the_curled_tips(rendered) -> None:
    """The same five frames with the default ``skin_model: view``: seen from the back, the thumb's
    CMC and MCP lie a hand's thickness under the skin at their pixels, and the curled fingertips
    under their own distal bones (``lift.skin``). Against the fixed offsets (each landmark's error,
    median over the frames): thumb CMC 18.5 → 8.7 mm, thumb MCP 8.8 → 3.0, tips 5.1 → 1.9, the whole
    hand 3.8 → 1.9. Bounds: ≤ 10 mm and ≤ 0.6× at the thumb's base, ≤ 0.6× at the tips, the whole
    hand no worse."""
    config, truth, frames = rendered
    z = np.stack([sample_depth(truth.uv_px[k], f.depth_m) for k, f in enumerate(frames)])
    shapes = _detector_shape(truth.p_cam_m, np.random.default_rng(0))
    errors = {}
    for model in ("fixed", "view"):
        fitted = fit_hands(truth.uv_px, shapes, z, config.intrinsics, LiftConfig(skin_model=model))
        assert (fitted.status == LiftStatus.OK).all()
        errors[model] = np.median(np.linalg.norm(fitted.p_cam_m - truth.p_cam_m, axis=2) * 1e3, axis=0)
    tips = [4, 8, 12, 16, 20]
    for name, idx in (("thumb CMC", [1]), ("thumb MCP", [2]), ("tips", tips), ("all", slice(None))):
        fixed, view = np.median(errors["fixed"][idx]), np.median(errors["view"][idx])
        print(f"{name}: fixed {fixed:.1f}, view {view:.1f} mm")
    for k in (1, 2):
        assert errors["view"][k] <= 10.0 and errors["view"][k] <= 0.6 * errors["fixed"][k]
    assert np.median(errors["view"][tips]) <= 0.6 * np.median(errors["fixed"][tips])
    assert np.median(errors["view"]) <= np.median(errors["fixed"])
