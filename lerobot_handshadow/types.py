"""Data types shared by the pipeline stages.

Conventions used everywhere in this package:

* Names carry frame and unit: ``p_cam_m`` is a point in the camera optical frame in metres,
  ``uv_px`` are pixel coordinates (u right, v down, origin at the centre of the top-left
  pixel, sub-pixel floats), ``q_rad`` joint angles in radians, ``t_s`` seconds.
* Camera optical frame (``cam``): x right, y down, z forward (OpenCV / RealSense).
* Robot base frame (``base``): the SO-101 ``base_link`` of the official URDF, x forward,
  z up.
* Missing values are ``NaN`` in float arrays, with an explicit boolean mask beside them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

NUM_LANDMARKS = 21
"""MediaPipe hand landmark count. Indices: 0 wrist, 1-4 thumb (CMC, MCP, IP, tip),
5-8 index (MCP, PIP, DIP, tip), 9-12 middle, 13-16 ring, 17-20 pinky."""


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of one image stream (pixels) with its lens distortion.

    ``model`` is the RealSense / ROS name: ``"none"``, ``"brown_conrady"``,
    ``"inverse_brown_conrady"``, ``"modified_brown_conrady"``, ``"plumb_bob"``,
    ``"kannala_brandt4"``; ``coeffs`` holds the 5 coefficients (k1, k2, p1, p2, k3)
    (for ``kannala_brandt4``: k1..k4, 0).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    model: str = "none"
    coeffs: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def K(self) -> np.ndarray:
        """3×3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def has_distortion(self) -> bool:
        return self.model != "none" and any(abs(c) > 0.0 for c in self.coeffs)


@dataclass(frozen=True)
class RigidTransform:
    """``p_to = R @ p_from + t_m``: maps points from frame ``from`` to frame ``to``."""

    R: np.ndarray
    t_m: np.ndarray

    @staticmethod
    def identity() -> RigidTransform:
        return RigidTransform(np.eye(3), np.zeros(3))

    @property
    def matrix(self) -> np.ndarray:
        """4×4 homogeneous matrix."""
        T = np.eye(4)
        T[:3, :3] = self.R
        T[:3, 3] = self.t_m
        return T

    def apply(self, p_m: np.ndarray) -> np.ndarray:
        """Transform points of shape (..., 3)."""
        return p_m @ self.R.T + self.t_m

    def inverse(self) -> RigidTransform:
        return RigidTransform(self.R.T, -self.R.T @ self.t_m)


def rotation_angle_rad(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle (rad) of ``R_aᵀ R_b`` for stacks of rotations (..., 3, 3)."""
    cos = (np.einsum("...ij,...ij->...", R_a, R_b) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


@dataclass
class RGBDFrame:
    """One frame of the constant-rate timeline.

    ``depth_m`` is aligned to the colour image (same H×W): metric depth along the colour
    camera's optical axis; 0 where no depth was measured.
    """

    index: int
    t_s: float
    """Timeline time: ``index / fps`` (what LeRobot stores)."""
    color_rgb: np.ndarray
    """(H, W, 3) uint8, RGB order."""
    depth_m: np.ndarray | None
    """(H, W) float32 metres in the colour frame, or None when depth was not requested."""
    t_color_s: float
    """Capture time of the colour image, seconds since the recording's first frame."""
    t_depth_s: float
    """Capture time of the depth image paired with it (nearest in time)."""
    depth_raw: np.ndarray | None = None
    """(Hd, Wd) uint16 raw depth codes of the paired depth image, in the depth camera's own
    image grid (metres = code · depth units; 0 = no depth), or None without depth."""


@dataclass
class HandDetection:
    """One hand detected in one colour image."""

    uv_px: np.ndarray
    """(21, 2) float64 pixel coordinates, sub-pixel."""
    presence: np.ndarray
    """(21,) float in [0, 1]: per-landmark presence/visibility (1 where unknown)."""
    handedness: str
    """Anatomical hand, ``"Left"`` or ``"Right"``, for a non-mirrored camera image."""
    score: float
    """Handedness/detection confidence in [0, 1]."""
    z_rel: np.ndarray | None = None
    """(21,) relative depth the detector may give (MediaPipe's normalised z), unitless."""
    p_world_m: np.ndarray | None = None
    """(21, 3) the detector's metric 3-D hand, if it gives one (MediaPipe's ``hand_world_landmarks``):
    metres, origin near the hand's centre, axes roughly those of the camera (x right, y down, z away);
    its shape (bone lengths, finger directions) does not depend on depth. None when unknown."""


@dataclass
class HandTrack:
    """Landmarks of the followed hand over a whole recording (T frames)."""

    t_s: np.ndarray
    """(T,) timeline time."""
    uv_px: np.ndarray
    """(T, 21, 2) float64, NaN where no hand."""
    detected: np.ndarray
    """(T,) bool: a hand was detected in the frame."""
    handedness: list[str | None] = field(default_factory=list)
    score: np.ndarray | None = None
    """(T,) float, NaN where no hand."""
