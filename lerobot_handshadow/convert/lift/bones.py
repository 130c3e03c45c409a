"""Depth along the hand's bones: each bone's visible surface, extrapolated to its two joints.

A joint hidden just behind another part of the hand (the thumb MCP under the palm's edge when the
camera sees the back of the hand) reads the occluder's depth at its own pixel, often within the
fit's consistency band. The bones next to it are usually still visible over part of their length.
Per bone ``(a, b)`` the depth is sampled at ``k`` pixels between its joints (fractions
:func:`bone_fractions` of the way from ``a`` to ``b``, one depth pixel each); with each sample's
skin → centre offset (interpolated between the joints') a straight line through the centre depths,
if they lie on one (max deviation ``flat_m``), gives a candidate centre depth at both joints.
:func:`~lerobot_handshadow.convert.lift.fit.fit_hands` keeps, per landmark, the farthest of its own
depth and its bones' candidates that lies on the fitted hand: an occluder only ever lies in front.

Camera optical frame; depths in metres along the optical axis; pixels as ``uv_px``.
"""

from __future__ import annotations

import numpy as np

from lerobot_handshadow.camera.lens import pixel_rays
from lerobot_handshadow.types import NUM_LANDMARKS, Intrinsics

BONES: tuple[tuple[int, int], ...] = (
    (0, 1), (1, 2), (2, 3), (3, 4),
    (0, 5), (5, 6), (6, 7), (7, 8),
    (0, 9), (9, 10), (10, 11), (11, 12),
    (0, 13), (13, 14), (14, 15), (15, 16),
    (0, 17), (17, 18), (18, 19), (19, 20),
    (5, 9), (9, 13), (13, 17),
)
"""The sampled segments (MediaPipe landmark indices): the 20 finger and metacarpal bones and the
knuckle line between the finger MCPs."""

_ENDS = np.array(BONES)
_MEMBER = np.zeros((NUM_LANDMARKS, 2 * len(BONES)), dtype=bool)
_MEMBER[_ENDS[:, 0], np.arange(len(BONES))] = True
_MEMBER[_ENDS[:, 1], len(BONES) + np.arange(len(BONES))] = True


def bone_fractions(k: int) -> np.ndarray:
    """(k,) where a bone's samples lie, as fractions of the way from its first joint to its second:
    evenly from 0.25 to 0.75 (clear of the joints, whose own windows already measure them)."""
    return np.linspace(0.25, 0.75, k)


def bone_sample_pixels(uv_px: np.ndarray, k: int) -> np.ndarray:
    """(B, len(BONES)·k, 2) sample pixels of B hands' landmarks ``uv_px`` (B, 21, 2), bone-major."""
    uv_px = np.asarray(uv_px, dtype=np.float64)
    s = bone_fractions(k)[None, None, :, None]
    a, b = uv_px[:, _ENDS[:, 0], None], uv_px[:, _ENDS[:, 1], None]
    return ((1.0 - s) * a + s * b).reshape(len(uv_px), len(BONES) * k, 2)


def bone_end_depths(
    depth_m: np.ndarray, sample_px: np.ndarray, intr: Intrinsics, surface_offset_m: np.ndarray, flat_m: float
) -> np.ndarray:
    """Candidate centre depths (B, 21, 2·len(BONES)) of every landmark from the bones that end at it
    (NaN elsewhere): ``depth_m`` (B, len(BONES)·k) measured at ``sample_px`` (B, len(BONES)·k, 2) (NaN
    = none), ``surface_offset_m`` (21,) per landmark. A bone needs all ``k`` samples and a straight
    fit within ``flat_m`` of each; otherwise it gives no candidate."""
    B = len(depth_m)
    k = depth_m.shape[1] // len(BONES)
    s = bone_fractions(k)
    x = pixel_rays(intr, np.where(np.isfinite(sample_px), sample_px, 0.0))
    x_norm = np.sqrt(np.einsum("bnk,bnk->bn", x, x)).reshape(B, len(BONES), k)
    offsets = np.asarray(surface_offset_m, dtype=np.float64)
    r = (1.0 - s) * offsets[_ENDS[:, 0], None] + s * offsets[_ENDS[:, 1], None]  # (bones, k)
    zc = depth_m.reshape(B, len(BONES), k) + r / x_norm
    s0 = s - s.mean()
    slope = zc @ s0 / (s0 @ s0)
    mid = zc.mean(axis=2)
    deviation = np.abs(zc - (mid[..., None] + slope[..., None] * s0)).max(axis=2)
    usable = np.isfinite(deviation) & (deviation <= flat_m)
    at_a = np.where(usable, mid + slope * (0.0 - s.mean()), np.nan)
    at_b = np.where(usable, mid + slope * (1.0 - s.mean()), np.nan)
    ends = np.concatenate([at_a, at_b], axis=1)  # (B, 2·bones): first joints, then second joints
    return np.where(_MEMBER[None], ends[:, None, :], np.nan)
