"""Configuration of the lifting stage (``lift:`` in the converter's YAML)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from lerobot_handshadow.types import NUM_LANDMARKS

SURFACE_OFFSET_M: tuple[float, ...] = (
    0.018,  # 0 wrist: half the wrist's thickness
    0.015, 0.013, 0.010, 0.008,  # thumb CMC (in the thenar mass), MCP, IP, tip
    0.013, 0.009, 0.008, 0.007,  # index MCP (half the hand's thickness at the knuckles), PIP, DIP, tip
    0.013, 0.009, 0.008, 0.007,  # middle
    0.012, 0.0085, 0.0075, 0.0065,  # ring
    0.011, 0.008, 0.007, 0.006,  # little finger
)
"""Distance (m) from the skin the depth camera sees to the joint centre a landmark stands for, per
landmark. Source: adult hand anthropometry, rounded: half the finger breadth at each finger joint
(index ≈ 18–20 mm at the proximal joint, ≈ 16 mm at the distal one, tapering towards the little
finger), half the hand's thickness at the knuckles (≈ 26–30 mm) for the MCPs and half the wrist's
(≈ 35–40 mm) for the wrist. The built-in sample's rendered hand has the same proportions
(``hand_render.HandLookConfig``: finger radii 6–10 mm, palm half-thickness 13.5 mm, heel 16 mm);
on it these values leave a median depth bias of ≤ 4 mm on visible landmarks (``benchmarks/lifting.py``).
Without them every depth-lifted landmark sits ≈ 1 cm in front of its joint."""

BACK_OFFSET_M: tuple[float, ...] = (
    SURFACE_OFFSET_M[0], 0.030, 0.020, *SURFACE_OFFSET_M[3:],
)
"""The same distance when the camera sees the back of the hand (:mod:`.skin`): the thumb's CMC and
MCP lie palmar of the knuckle plane, under the back of the palm and its edge, so the skin seen at
their pixels is the hand's thickness above them. Source: that geometry on the built-in sample's
rendered hand (the CMC 14 mm palmar of the knuckle plane, under a palm 13.5 mm thick on each side:
``benchmarks/lifting.py`` section 1b measures 34 mm at the CMC and 22 mm at the MCP, p50), rounded
down. Every other landmark as ``SURFACE_OFFSET_M``."""

CAPSULE_LANDMARKS: tuple[int, ...] = (3, 4, 7, 8, 11, 12, 15, 16, 19, 20)
"""The thumb's IP and tip, every DIP and tip: the joints of the distal bones, which curl away from a
camera above the hand (:mod:`.skin`)."""


@dataclass(frozen=True)
class LiftConfig:
    """How pixel landmarks become 3-D landmarks in the camera frame.

    ``fit`` (default): the detector's metric hand (MediaPipe's world landmarks) is fitted to the
    depth-lifted landmarks (a robust similarity transform, also pulled onto the pixel rays of
    landmarks without usable depth). A landmark whose depth (its own, or its bones' visible surface
    extrapolated to it: ``bone_samples``) agrees with the fitted hand within ``consistency_m``
    keeps the farthest such depth (+ its surface offset); one that disagrees (occluded by
    another finger or a held object, on a depth edge, background, hole) takes its depth from the
    fitted hand, corrected by its consistent neighbours, on its own pixel ray. Every landmark of an
    accepted hand then has a position. ``depth``: the paper's per-landmark deprojection
    (``deproject``), bit for bit as before this stage existed; with ``hand_pose.degenerate_fallback:
    none`` as well, the whole conversion is the paper's.
    """

    method: Literal["fit", "depth"] = "fit"
    surface_offset_m: tuple[float, ...] = SURFACE_OFFSET_M
    """Per-landmark skin → joint-centre distance along the viewing ray (21 values, m), seen broadside."""
    skin_model: Literal["view", "fixed"] = "view"
    """``view``: each landmark's measured depth gets the skin depth of the fitted hand's pose
    (:mod:`.skin`: a bone pointing at the camera, the back of the hand towards it); ``fixed``:
    ``surface_offset_m`` whatever the view. The fit itself always places the hand with
    ``surface_offset_m`` (the pose the view model reads must not depend on it)."""
    back_offset_m: tuple[float, ...] = BACK_OFFSET_M
    """Skin → joint-centre distance (21 values, m) when the back of the hand faces the camera."""
    back_full_cos: float = 1.0
    """``back_offset_m`` takes over from ``surface_offset_m`` linearly as the cosine between the
    viewing ray and the fitted palm's palmar normal rises from 0 to this (1: the weight is that
    cosine). On the built-in sample 1 rather than 0.5 gives the lower end-to-end error (wrist_flex
    4.2 against 4.8°, ``benchmarks/lifting.py``)."""
    palmar_full_m: float = 0.01
    """How surely the palmar side is known: the mean height of the thumb and the fingers' joints
    over the knuckle plane (they lie palmar) must reach this for the back offset's full weight; a
    flat hand (no side to tell) keeps ``surface_offset_m``."""
    capsule_landmarks: tuple[int, ...] = CAPSULE_LANDMARKS
    """Landmarks whose bones are modelled as cylinders (radius: the mean offset of their joints)."""
    capsule_max_radii: float = 2.0
    """A bone seen along the ray hides its joint by at most this many radii (one finger's
    thickness): ``r / sin θ`` grows fast with the fitted bone's direction error at a small ``θ``.
    On the built-in sample 2 gives the lowest lifting-alone error (all landmarks 2.9 mm, 3.4 without
    the cap, ``benchmarks/lifting.py``) and the lowest written jerk (wrist_flex 94 against 142
    rad/s³ without it, the sample's MediaPipe detections replayed)."""
    consistency_m: float = 0.015
    """A landmark's measured depth (+ offset) within this of the fitted hand counts as consistent."""
    behind_m: float = 0.05
    """A measured depth up to this far *behind* the fitted hand counts as consistent too: nothing in
    front of the hand can put its surface farther away, so such a residual is the detector's shape
    error (MediaPipe's thumb is often 1–4 cm short), not an occlusion; the background seen past a
    depth edge lies farther. Set it to ``consistency_m`` for a symmetric test."""
    soft_m: float = 0.005
    """Width of the transition at each edge of that band: a landmark whose depth lies near an edge
    takes a blend of its measured and its completed depth, so no frame-to-frame jump comes from a
    residual crossing the edge."""
    robust_m: float = 0.03
    """Tukey scale of the fit: a landmark this far (3-D) from the fitted hand has no weight."""
    ray_weight: float = 0.3
    """Weight of the pixel-ray constraint of a landmark without consistent depth (1 = as a 3-D point)."""
    bone_samples: int = 0
    """Depth pixels sampled along each bone (``lift.bones``; 0 = off, else at least 3): a landmark
    hidden just behind another part of the hand takes the farthest of its own depth and its bones'
    visible surfaces extrapolated to it, where that lies on the fitted hand. With the true pixels
    of the built-in sample, 3 brings the thumb MCP from 10.2 to 4.0 mm and the wrist from 3.8 to
    1.4; with MediaPipe's, whose errors are lateral, accuracy barely moves (tool orientation 4.2 →
    3.6°) and the samples' jitter raises the written wrist jerk by a third (``benchmarks/lifting.py``,
    ``accuracy.py``), so it is off by default. Costs ≈ 0.25 ms/frame at 3."""
    bone_flat_m: float = 0.004
    """A bone's samples (+ offsets) must lie within this of one straight line to give candidates."""
    completion_sigma_m: float = 0.02
    """An inconsistent landmark's depth correction averages its consistent neighbours' residuals,
    Gaussian-weighted by their distance in the hand shape (σ, m)."""
    iterations: int = 5
    """Reweighting iterations of the robust fit."""
    min_consistent: int = 5
    """The fit is rejected (no hand this frame) with fewer consistent landmarks than this."""
    min_depth_landmarks: int = 3
    """With fewer landmarks with any depth the frame has no depth at the hand (nothing to place)."""
    scale_range: tuple[float, float] = (0.6, 1.6)
    """The fitted hand's size relative to the detector's shape must lie in this range (else rejected)."""

    def __post_init__(self) -> None:
        if self.method not in ("fit", "depth"):
            raise ValueError(f"LiftConfig.method must be 'fit' or 'depth', got {self.method!r}")
        if not self.behind_m >= self.consistency_m:
            raise ValueError(
                f"LiftConfig.behind_m ({self.behind_m}) must be at least consistency_m ({self.consistency_m})"
            )
        if self.skin_model not in ("view", "fixed"):
            raise ValueError(f"LiftConfig.skin_model must be 'view' or 'fixed', got {self.skin_model!r}")
        for name in ("surface_offset_m", "back_offset_m"):
            offsets = getattr(self, name)
            if len(offsets) != NUM_LANDMARKS or any(not 0.0 <= r < 0.05 for r in offsets):
                raise ValueError(
                    f"LiftConfig.{name} needs {NUM_LANDMARKS} values in [0, 0.05) m, got {offsets}"
                )
        if not 0.0 < self.back_full_cos <= 1.0:
            raise ValueError(f"LiftConfig.back_full_cos must be in (0, 1], got {self.back_full_cos}")
        if not self.capsule_max_radii >= 1.0:
            raise ValueError(f"LiftConfig.capsule_max_radii must be >= 1, got {self.capsule_max_radii}")
        if any(not 0 <= i < NUM_LANDMARKS for i in self.capsule_landmarks):
            raise ValueError(
                f"LiftConfig.capsule_landmarks must be landmark indices 0..20, got {self.capsule_landmarks}"
            )
        for name in ("consistency_m", "soft_m", "robust_m", "completion_sigma_m", "bone_flat_m",
                     "palmar_full_m"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"LiftConfig.{name} must be > 0 metres, got {getattr(self, name)}")
        if self.bone_samples != 0 and self.bone_samples < 3:
            raise ValueError(f"LiftConfig.bone_samples must be 0 (off) or >= 3, got {self.bone_samples}")
        if not 0.0 <= self.ray_weight <= 1.0:
            raise ValueError(f"LiftConfig.ray_weight must be in [0, 1], got {self.ray_weight}")
        if self.iterations < 1:
            raise ValueError(f"LiftConfig.iterations must be >= 1, got {self.iterations}")
        if not 3 <= self.min_depth_landmarks <= self.min_consistent <= NUM_LANDMARKS:
            raise ValueError(
                "LiftConfig needs 3 <= min_depth_landmarks <= min_consistent <= 21, got "
                f"{self.min_depth_landmarks} and {self.min_consistent}"
            )
        lo, hi = self.scale_range
        if not 0.0 < lo < 1.0 < hi:
            raise ValueError(
                f"LiftConfig.scale_range must be (lo, hi) with 0 < lo < 1 < hi, got {self.scale_range}"
            )
