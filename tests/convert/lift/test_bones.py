"""Depth along the bones (``lift.bones``): straight bones extrapolate to their joints; a bent or
holed one, or one the configuration switches off, gives nothing."""

from __future__ import annotations

import numpy as np

from lerobot_handshadow.camera.lens import pixel_rays
from lerobot_handshadow.convert.depth.deproject import DeprojectConfig
from lerobot_handshadow.convert.lift import LiftConfig
from lerobot_handshadow.convert.lift.bones import BONES, bone_end_depths, bone_fractions, bone_sample_pixels
from lerobot_handshadow.convert.lift.config_lift import SURFACE_OFFSET_M
from lerobot_handshadow.convert.lift.hands import bone_depths
from lerobot_handshadow.types import Intrinsics

INTR = Intrinsics(width=640, height=480, fx=615.0, fy=615.0, cx=319.5, cy=239.5)
K = 3


def _measured(uv: np.ndarray, z_joint_m: np.ndarray) -> np.ndarray:
    """(1, len(BONES)·K) skin depths at the samples of bones whose centre depth runs linearly from
    ``z_joint_m[a]`` to ``z_joint_m[b]``."""
    s = bone_fractions(K)
    x = pixel_rays(INTR, bone_sample_pixels(uv[None], K)[0]).reshape(len(BONES), K, 3)
    r = np.asarray(SURFACE_OFFSET_M)
    out = []
    for i, (a, b) in enumerate(BONES):
        centre = (1 - s) * z_joint_m[a] + s * z_joint_m[b]
        out.append(centre - ((1 - s) * r[a] + s * r[b]) / np.linalg.norm(x[i], axis=1))
    return np.concatenate(out)[None]


def test_straight_bones_extrapolate_to_their_joints_bent_or_holed_ones_give_nothing() -> None:
    rng = np.random.default_rng(0)
    uv = rng.uniform([150, 100], [450, 350], size=(21, 2))
    z_joint = rng.uniform(0.45, 0.55, size=21)
    depth = _measured(uv, z_joint)
    px, offsets = bone_sample_pixels(uv[None], K), np.asarray(SURFACE_OFFSET_M)
    ends = bone_end_depths(depth, px, INTR, offsets, 0.004)[0]
    for j in range(21):
        found = ends[j][np.isfinite(ends[j])]
        assert len(found) == sum(j in bone for bone in BONES)  # one candidate per bone ending there
        np.testing.assert_allclose(found, z_joint[j], atol=1e-12)
    thumb_mcp_bones = [i for i, bone in enumerate(BONES) if 2 in bone]  # (1, 2) and (2, 3)
    bent, holed = depth.copy(), depth.copy()
    bent[0, BONES.index((2, 3)) * K + 1] -= 0.006  # the middle sample 6 mm nearer: not one surface
    holed[0, BONES.index((1, 2)) * K] = np.nan
    for changed, bone in ((bent, (2, 3)), (holed, (1, 2))):
        ends = bone_end_depths(changed, px, INTR, offsets, 0.004)
        assert np.isfinite(ends[0, 2]).sum() == len(thumb_mcp_bones) - 1
        i = BONES.index(bone)
        assert np.isnan(ends[0, :, i]).all() and np.isnan(ends[0, :, len(BONES) + i]).all()


def test_no_samples_when_the_lift_uses_none() -> None:
    uv = np.zeros((1, 21, 2))
    for lift in (LiftConfig(), LiftConfig(method="depth", bone_samples=3)):  # off by default
        assert bone_depths(None, [], uv, DeprojectConfig(), lift) is None  # the aligner is not touched
