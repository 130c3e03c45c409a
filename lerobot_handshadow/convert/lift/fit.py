"""Fit the detector's metric hand shape to the depth image: 3-D landmarks true to the hand.

Per frame (vectorised over a batch of frames), with ``x_i`` the pixel ray of landmark ``i``
(undistorted, ``z = 1``), ``z_i`` its measured depth (window median, NaN = none), ``r_i`` its
skin → joint-centre offset and ``W`` the detector's shape (MediaPipe world landmarks, m):

1. depth-lifted centres ``Q_i = x_i · (z_i + r_i / ‖x_i‖)`` (the offset is along the ray);
2. a similarity ``F = s·R·W + t`` fitted to the ``Q_i`` by iteratively reweighted Umeyama
   (Tukey weights, scale ``robust_m``), each landmark also pulled onto its own pixel ray with
   weight ``ray_weight`` (so a landmark without usable depth still constrains the rotation);
3. the landmark's measured centre depth: the farthest of its own depth plus the skin depth the
   fitted hand's pose gives it (:mod:`.skin` with ``skin_model: view``: a curled fingertip under
   its own distal bone, the thumb's base under the back of the palm; else ``Q_i,z``) and the
   depths its bones' visible surfaces extrapolate to (:mod:`.bones`, when given) that lies on the
   fitted hand, ``−consistency_m < ρ_i < behind_m`` with ``ρ_i`` = measured − ``F_i,z`` (an
   occluder lies in front; a surface behind the fitted hand is the shape's error, not the
   depth's), and its agreement ``a_i``: 1 inside that band, 0 outside, a ramp ``soft_m`` wide
   across each edge; the landmark is consistent when ``a_i ≥ 0.5`` (the band's edge);
4. the landmark lies on its pixel ray at the depth ``a_i · measured + (1 − a_i) · completed``, the
   completed depth being ``F_i,z`` plus the mean residual of the landmarks near it in the shape
   (Gaussian in their distance, weighted by their agreement: the local depth correction of the
   shape's errors). A residual crossing a band edge therefore moves the landmark continuously.

The frame is rejected when fewer than ``min_consistent`` landmarks agree or the fitted size is
implausible; it has no depth at the hand with fewer than ``min_depth_landmarks`` depths.
"""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple

import numpy as np

from lerobot_handshadow.camera.lens import pixel_rays
from lerobot_handshadow.convert.lift.bones import BONES, bone_end_depths, bone_sample_pixels
from lerobot_handshadow.convert.lift.config_lift import LiftConfig
from lerobot_handshadow.convert.lift.skin import seen_skin_depth_m
from lerobot_handshadow.types import NUM_LANDMARKS, Intrinsics


class LiftStatus(IntEnum):
    """Outcome of lifting one frame's hand (stored as int8 per frame)."""

    OK = 0
    NO_HAND = 1
    """No hand followed in the frame."""
    NO_DEPTH = 2
    """Too few landmarks with a depth measurement."""
    REJECTED = 3
    """The fit found too few consistent landmarks or an implausible hand size."""
    NO_SHAPE = 4
    """The detector gave no metric shape: the paper's per-landmark deprojection was used."""


class LiftedHands(NamedTuple):
    p_cam_m: np.ndarray
    """(B, 21, 3) landmark centres in the camera frame (m); NaN where ``status`` is not OK."""
    consistent: np.ndarray
    """(B, 21) bool: a measured depth of the landmark (its own, or along its bones) agrees with the
    fitted hand (agreement ≥ 0.5; the farthest such one was used)."""
    residual_m: np.ndarray
    """(B, 21) measured (the one used, else its own) − fitted depth of each landmark's centre (m),
    NaN without a depth."""
    scale: np.ndarray
    """(B,) fitted size relative to the detector's shape (NaN where no fit)."""
    status: np.ndarray
    """(B,) int8 :class:`LiftStatus`."""


def _umeyama(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted similarity ``b ≈ s·R·a + t`` per frame: points (B, N, 3), weights (B, N) →
    ``s`` (B,), ``R`` (B, 3, 3) (a rotation, det +1), ``t`` (B, 3)."""
    w = w / np.maximum(w.sum(axis=1, keepdims=True), 1e-12)
    ma, mb = np.einsum("bn,bnk->bk", w, a), np.einsum("bn,bnk->bk", w, b)
    a0, b0 = a - ma[:, None], b - mb[:, None]
    U, S, Vt = np.linalg.svd(np.einsum("bn,bnj,bnk->bjk", w, b0, a0))
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.ones((len(d), 3))
    D[:, 2] = np.where(d == 0.0, 1.0, d)
    R = (U * D[:, None, :]) @ Vt
    var_a = np.einsum("bn,bn->b", w, np.einsum("bnk,bnk->bn", a0, a0))
    s = np.einsum("bk,bk->b", S, D) / np.maximum(var_a, 1e-12)
    t = mb - s[:, None] * np.einsum("bjk,bk->bj", R, ma)
    return s, R, t


def _apply(s: np.ndarray, R: np.ndarray, t: np.ndarray, a: np.ndarray) -> np.ndarray:
    return s[:, None, None] * np.einsum("bjk,bnk->bnj", R, a) + t[:, None]


def _band_weight(rho_m: np.ndarray, config: LiftConfig) -> np.ndarray:
    """How much a measured − fitted centre depth ``rho_m`` agrees with the fitted hand: 1 inside
    ``(−consistency_m, behind_m)``, 0 outside, a linear ramp ``soft_m`` wide centred on each edge (so
    a landmark near an edge moves continuously between its measured and its completed depth). NaN
    stays NaN."""
    h = config.soft_m
    front = (rho_m + config.consistency_m) / h + 0.5
    back = (config.behind_m - rho_m) / h + 0.5
    return np.clip(np.minimum(front, back), 0.0, 1.0)


DEFAULT_CONFIG = LiftConfig()


def fit_hands(
    uv_px: np.ndarray, p_world_m: np.ndarray, depth_m: np.ndarray, intr: Intrinsics,
    config: LiftConfig = DEFAULT_CONFIG, bone_depth_m: np.ndarray | None = None,
) -> LiftedHands:
    """Lift B hands: pixels ``uv_px`` (B, 21, 2), the detector's shapes ``p_world_m`` (B, 21, 3), the
    measured depth at each landmark ``depth_m`` (B, 21) (m along the optical axis, NaN = none) and,
    optionally, at the bone samples ``bone_depth_m`` (B, len(BONES)·k) at
    ``bones.bone_sample_pixels(uv_px, k)`` (NaN = none)."""
    uv_px = np.asarray(uv_px, dtype=np.float64)
    W = np.asarray(p_world_m, dtype=np.float64)
    z = np.asarray(depth_m, dtype=np.float64)
    B = len(uv_px)
    n = NUM_LANDMARKS
    if uv_px.shape != (B, n, 2) or W.shape != (B, n, 3) or z.shape != (B, n):
        raise ValueError(
            f"fit_hands needs uv_px (B, 21, 2), p_world_m (B, 21, 3), depth_m (B, 21); got {uv_px.shape}, "
            f"{W.shape}, {z.shape}"
        )
    status = np.full(B, LiftStatus.OK, dtype=np.int8)
    shaped = np.isfinite(W).all(axis=(1, 2)) & np.isfinite(uv_px).all(axis=(1, 2))
    W = np.where(shaped[:, None, None], W, 0.0)
    x = pixel_rays(intr, np.where(shaped[:, None, None], uv_px, 0.0).reshape(-1, 2)).reshape(B, n, 3)
    x_norm = np.sqrt(np.einsum("bnk,bnk->bn", x, x))
    x_unit = x / x_norm[..., None]
    has_depth = np.isfinite(z) & shaped[:, None]
    z_seen = np.where(has_depth, z, 0.0)
    zc = z_seen + np.asarray(config.surface_offset_m) / x_norm
    Q = x * zc[..., None]

    c2 = config.robust_m**2
    weight = has_depth.astype(np.float64) + 1e-9
    s, R, t = _umeyama(W, Q, weight)
    for _ in range(config.iterations):
        F = _apply(s, R, t, W)
        d2 = np.einsum("bnk,bnk->bn", Q - F, Q - F)
        tukey = np.where(has_depth & (d2 < c2), (1.0 - d2 / c2) ** 2, 0.0)
        on_ray = x_unit * np.einsum("bnk,bnk->bn", F, x_unit)[..., None]
        target = np.where((tukey > 0.0)[..., None], Q, on_ray)
        s, R, t = _umeyama(W, target, np.maximum(tukey, config.ray_weight) + 1e-9)
    F = _apply(s, R, t, W)
    if config.skin_model == "view":
        zc = z_seen + seen_skin_depth_m(F, x_unit, config) / x_norm
    candidates = np.where(has_depth, zc, np.nan)[..., None]
    if bone_depth_m is not None:
        bone_depth_m = np.asarray(bone_depth_m, dtype=np.float64)
        k = bone_depth_m.shape[1] // len(BONES) if bone_depth_m.ndim == 2 else 0
        if bone_depth_m.shape != (B, len(BONES) * k) or k < 3:
            raise ValueError(
                f"fit_hands needs bone_depth_m (B, {len(BONES)}·k) with k >= 3, got {bone_depth_m.shape}"
            )
        sample_px = bone_sample_pixels(np.where(shaped[:, None, None], uv_px, 0.0), k)
        offsets = np.asarray(config.surface_offset_m)
        ends = bone_end_depths(bone_depth_m, sample_px, intr, offsets, config.bone_flat_m)
        candidates = np.concatenate([candidates, ends], axis=2)
    rho = candidates - F[..., 2, None]
    agree = np.nan_to_num(_band_weight(rho, config))
    farthest = np.where(agree > 0.0, candidates, -np.inf).argmax(axis=2)[..., None]  # on the hand
    z_measured = np.take_along_axis(candidates, farthest, axis=2)[..., 0]
    w_use = np.take_along_axis(agree, farthest, axis=2)[..., 0] * shaped[:, None]
    consistent = w_use >= 0.5
    residual = np.where(w_use > 0.0, z_measured - F[..., 2], np.where(has_depth, zc - F[..., 2], np.nan))

    # Local correction of the shape's depth error from the agreeing landmarks near each landmark.
    sq = np.einsum("bnk,bnk->bn", W, W)
    dist2 = np.maximum(sq[:, :, None] + sq[:, None] - 2.0 * W @ W.transpose(0, 2, 1), 0.0)
    inv_var = (s / config.completion_sigma_m) ** 2
    near = np.exp(-0.5 * dist2 * inv_var[:, None, None])
    near = near * w_use[:, None, :]
    total = near.sum(axis=2)
    correction = np.einsum("bij,bj->bi", near, np.where(w_use > 0.0, residual, 0.0))
    correction /= np.maximum(total, 1e-12)
    completed = F[..., 2] + np.where(total > 1e-6, correction, 0.0)
    z_out = w_use * np.where(w_use > 0.0, z_measured, 0.0) + (1.0 - w_use) * completed
    p_cam = x * z_out[..., None]

    lo, hi = config.scale_range
    status[~((s >= lo) & (s <= hi)) | (consistent.sum(axis=1) < config.min_consistent)] = LiftStatus.REJECTED
    status[has_depth.sum(axis=1) < config.min_depth_landmarks] = LiftStatus.NO_DEPTH
    status[~shaped] = LiftStatus.NO_SHAPE
    ok = status == LiftStatus.OK
    p_cam[~ok] = np.nan
    return LiftedHands(
        p_cam_m=p_cam,
        consistent=consistent & ok[:, None],
        residual_m=np.where(shaped[:, None], residual, np.nan),
        scale=np.where(shaped, s, np.nan),
        status=status,
    )
