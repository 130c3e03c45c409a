"""Camera → robot-base extrinsics from configuration (never from constants in code).

A camera pose is given one of three ways, by precedence:

1. ``matrix``: the 4×4 ``T_base_cam`` (``p_base_m = R @ p_cam_m + t``);
2. ``position_m`` + ``look_at_m`` (+ ``up``): camera optical centre, a point on the optical axis
   and a direction that points up in the image, all in the base frame (metres);
3. ``preset``: a YAML file with one of the two forms above, either the name of a file in
   ``configs/cameras/`` (``"paper_stand"`` reproduces the paper's stand) or a path to a file.

Camera optical frame: x right, y down, z forward. Base frame: SO-101 ``base_link``, x forward, z up.

``mode: marker`` instead estimates the pose in every frame from the printed board described by
``marker`` (:mod:`.marker`, :mod:`.track`); the fixed pose above is then not used.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Literal

import numpy as np
import yaml

from lerobot_handshadow.convert.camera_pose.marker import MarkerConfig
from lerobot_handshadow.types import RigidTransform

logger = logging.getLogger(__name__)

CAMERA_PRESET_DIR = Path(__file__).resolve().parents[2] / "configs" / "cameras"
"""Where named presets live (the repository's ``configs/cameras``)."""

_ORTHONORMAL_TOL = 1e-6


@dataclass(frozen=True)
class CameraPoseConfig:
    """Pose of the colour camera's optical frame in the robot base frame."""

    preset: str | None = "paper_stand"
    """Name of ``configs/cameras/<preset>.yaml`` or a path to a YAML file; used when neither
    ``matrix`` nor ``position_m``/``look_at_m`` is given."""
    position_m: tuple[float, float, float] | None = None
    """Camera optical centre in the base frame (m)."""
    look_at_m: tuple[float, float, float] | None = None
    """A point on the optical axis in the base frame (m)."""
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    """A base-frame direction that points up in the image (only its part ⟂ the optical axis counts)."""
    matrix: tuple[tuple[float, ...], ...] | None = None
    """4×4 ``T_base_cam`` (row-major), or 3×4 ``[R | t]``."""
    mode: Literal["fixed", "marker"] = "fixed"
    """``fixed``: the one pose above for the whole recording; ``marker``: a pose per frame from the
    printed board (a head-worn or moved camera), filtered over time (``camera_motion``)."""
    marker: MarkerConfig = field(default_factory=MarkerConfig)
    """The printed board and where it lies (used by ``mode: marker`` and by the calibrate command)."""

    def __post_init__(self) -> None:
        if self.mode not in ("fixed", "marker"):
            raise ValueError(f"camera.mode must be 'fixed' or 'marker', got {self.mode!r}")
        if self.matrix is not None or self.position_m is not None or self.look_at_m is not None:
            object.__setattr__(self, "preset", None)  # a pose is given: the (default) preset is not used


def look_at_transform(position_m: np.ndarray, look_at_m: np.ndarray, up: np.ndarray) -> RigidTransform:
    """Camera → base transform of a camera at ``position_m`` looking at ``look_at_m`` with ``up``
    pointing up in the image: ``z = norm(look_at − position)``, ``x = norm(z × up)``, ``y = z × x``."""
    position_m, look_at_m, up = (
        np.asarray(v, dtype=np.float64).reshape(3) for v in (position_m, look_at_m, up)
    )
    forward = look_at_m - position_m
    if np.linalg.norm(forward) < 1e-6:
        raise ValueError(
            f"camera look_at_m {look_at_m.tolist()} must differ from position_m {position_m.tolist()}"
        )
    z = forward / np.linalg.norm(forward)
    right = np.cross(z, up)
    if np.linalg.norm(right) < 1e-6 * max(np.linalg.norm(up), 1e-12):
        raise ValueError(
            f"camera up {up.tolist()} is parallel to the optical axis {z.round(4).tolist()}: give a "
            "direction that points up in the image, e.g. [0, 0, 1] for a camera not looking straight down"
        )
    x = right / np.linalg.norm(right)
    y = np.cross(z, x)
    return RigidTransform(np.stack([x, y, z], axis=1), position_m.copy())


def matrix_transform(matrix: np.ndarray, source: str = "matrix") -> RigidTransform:
    """Validate a 4×4 (or 3×4) ``T_base_cam`` and return it as a camera → base transform."""
    M = np.asarray(matrix, dtype=np.float64)
    if M.shape not in ((4, 4), (3, 4)):
        raise ValueError(f"camera {source} must be 4×4 (or 3×4 [R | t]), got shape {M.shape}")
    if M.shape == (4, 4) and not np.allclose(M[3], [0.0, 0.0, 0.0, 1.0], atol=_ORTHONORMAL_TOL):
        raise ValueError(f"camera {source}: last row must be [0, 0, 0, 1], got {M[3].tolist()}")
    R = M[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0.0:
        raise ValueError(
            f"camera {source}: the 3×3 block must be a rotation (orthonormal, det +1), got "
            f"{R.round(5).tolist()} with det {np.linalg.det(R):.5f}"
        )
    # Re-orthonormalise (values in YAML carry ~1e-10 rounding).
    U, _, Vt = np.linalg.svd(R)
    return RigidTransform(U @ Vt, M[:3, 3].copy())


def resolve_preset_path(preset: str) -> Path:
    """``configs/cameras/<preset>.yaml`` for a bare name, else ``preset`` as a path."""
    named = CAMERA_PRESET_DIR / f"{preset}.yaml"
    if named.is_file():
        return named
    path = Path(preset).expanduser()
    if path.is_file():
        return path
    available = sorted(p.stem for p in CAMERA_PRESET_DIR.glob("*.yaml"))
    raise FileNotFoundError(
        f"camera preset {preset!r} not found: neither {named} nor a file {path}; "
        f"named presets: {', '.join(available) or 'none'}"
    )


def load_camera_pose_file(path: str | Path) -> CameraPoseConfig:
    """Read a camera-pose YAML (keys: ``matrix`` or ``position_m``/``look_at_m``/``up``)."""
    path = Path(path)
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(
            f"{path}: expected a mapping with matrix or position_m/look_at_m/up, got {type(data).__name__}"
        )
    allowed = {f.name for f in fields(CameraPoseConfig)} - {"preset", "mode", "marker"}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ValueError(f"{path}: unknown keys {unknown}; allowed: {sorted(allowed)}")
    bad = sorted(k for k, v in data.items() if not isinstance(v, list))
    if bad:
        raise ValueError(f"{path}: {bad} must be lists of numbers (a 3-vector, or rows of a 4×4 matrix)")
    as_tuple = {k: tuple(tuple(r) if isinstance(r, list) else r for r in v) for k, v in data.items()}
    return CameraPoseConfig(preset=None, **as_tuple)


def camera_to_base(config: CameraPoseConfig = CameraPoseConfig()) -> RigidTransform:
    """The camera → base transform described by ``config``."""
    has_look_at = config.position_m is not None or config.look_at_m is not None
    if config.matrix is not None:
        if has_look_at:
            raise ValueError("camera pose: give either matrix or position_m + look_at_m, not both")
        return matrix_transform(np.array(config.matrix))
    if has_look_at:
        if config.position_m is None or config.look_at_m is None:
            raise ValueError("camera pose: position_m and look_at_m must be given together")
        return look_at_transform(np.array(config.position_m), np.array(config.look_at_m), np.array(config.up))
    if config.preset is None:
        raise ValueError("camera pose: set a preset (e.g. 'paper_stand'), a matrix or position_m + look_at_m")
    path = resolve_preset_path(config.preset)
    logger.debug("camera pose from preset %s", path)
    loaded = load_camera_pose_file(path)
    if loaded.matrix is None and loaded.position_m is None and loaded.look_at_m is None:
        raise ValueError(f"{path}: a camera preset needs matrix or position_m + look_at_m")
    return camera_to_base(loaded)
