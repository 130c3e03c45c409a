"""One lifting step for several followed hands: the configured method applied to their depth windows.

Both the converter's pass 1 (:mod:`lerobot_handshadow.convert.observe`, batches of frames) and the
live teleoperator (one frame at a time) lift through :func:`lift_hands`, so the two never differ.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from lerobot_handshadow.convert.depth.align import DepthAligner
from lerobot_handshadow.convert.depth.deproject import DeprojectConfig, deproject_landmarks, window_median
from lerobot_handshadow.convert.lift.bones import bone_sample_pixels
from lerobot_handshadow.convert.lift.config_lift import LiftConfig
from lerobot_handshadow.convert.lift.fit import LiftStatus, fit_hands
from lerobot_handshadow.types import NUM_LANDMARKS, Intrinsics


class LiftedHand(NamedTuple):
    """One hand, lifted. Camera optical frame, metres."""

    p_cam_m: np.ndarray
    """(21, 3) landmark centres; NaN where unknown."""
    valid: np.ndarray
    """(21,) bool: the landmark has a position (the fit places every landmark of an accepted hand)."""
    accepted: bool
    """The hand gives a target: the fit succeeded, or (paper's method) enough landmarks had depth."""
    status: LiftStatus
    consistent: np.ndarray
    """(21,) bool: the landmark's own depth was used (fit: it agreed with the fitted hand)."""
    residual_m: np.ndarray
    """(21,) measured − fitted depth (m); NaN without a fit or a depth."""


def bone_depths(
    aligner: DepthAligner, depth_raws: Sequence[np.ndarray], uv_px: np.ndarray, deproject: DeprojectConfig,
    lift: LiftConfig,
) -> np.ndarray | None:
    """Colour-aligned depth (m, NaN = none) at the bone samples of B hands' landmarks ``uv_px``
    (B, 21, 2) in their raw depth images: (B, len(BONES)·k), one pixel each; None when the
    configured lift uses none (``method: depth`` or ``bone_samples: 0``)."""
    if lift.method != "fit" or not lift.bone_samples or not len(uv_px):
        return None
    px = bone_sample_pixels(uv_px, lift.bone_samples)
    depth_m = aligner.align_window_stacks(depth_raws, px, 1).reshape(-1, 1)
    return window_median(depth_m, deproject).reshape(px.shape[:2])


def lift_hands(
    uv_px: np.ndarray,
    p_world_m: list[np.ndarray | None],
    windows_m: np.ndarray,
    intr: Intrinsics,
    deproject: DeprojectConfig,
    lift: LiftConfig,
    bone_depth_m: np.ndarray | None = None,
) -> list[LiftedHand]:
    """Lift B hands: pixels ``uv_px`` (B, 21, 2), the detector's metric shapes (each (21, 3), or
    ``None`` when the detector gave none), the colour-aligned depth windows ``windows_m``
    (B, 21, w, w) (m) around each landmark and the bone samples' depths (:func:`bone_depths`)."""
    w = deproject.window_px
    fitted = None
    if lift.method == "fit" and len(uv_px):
        world = np.stack([np.full((NUM_LANDMARKS, 3), np.nan) if p is None else p for p in p_world_m])
        z_m = window_median(windows_m.reshape(-1, w * w), deproject).reshape(len(uv_px), NUM_LANDMARKS)
        fitted = fit_hands(uv_px, world, z_m, intr, lift, bone_depth_m)
    lifted = []
    for k in range(len(uv_px)):
        p_cam, ok, accepted = deproject_landmarks(uv_px[k], windows_m[k], intr, deproject)
        status = LiftStatus.OK if accepted else LiftStatus.NO_DEPTH
        residual = np.full(NUM_LANDMARKS, np.nan)
        if fitted is not None:
            status = LiftStatus(fitted.status[k])
        if fitted is not None and status != LiftStatus.NO_SHAPE:
            # The fit decides (a rejected fit is no hand, not the deprojection's guess).
            accepted = status == LiftStatus.OK
            p_cam, ok, residual = fitted.p_cam_m[k], fitted.consistent[k], fitted.residual_m[k]
            valid = np.isfinite(p_cam[:, 0])
        else:
            valid = ok
        lifted.append(LiftedHand(p_cam, valid, bool(accepted), status, ok, residual))
    return lifted
