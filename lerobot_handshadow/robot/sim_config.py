"""Plain configuration of the shared PyBullet scene (no PyBullet import: safe for config modules).

Frames and units: everything is in the SO-101 ``base_link`` frame (x forward, y left, z up), metres,
radians for joints, degrees only where the name says so (camera yaw/pitch/fov).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class SimPhysicsConfig:
    """Physics and joint position control of the simulated SO-101.

    Defaults approximate an STS3215 servo (stall torque ≈ 3 N·m at 12 V) under PyBullet's
    ``POSITION_CONTROL`` motor, stepped at 240 Hz like the paper's preview.
    """

    physics_hz: float = 240.0
    """Physics rate (Hz); ``step(dt_s)`` runs ``round(dt_s · physics_hz)`` sub-steps."""
    position_gain: float = 0.3
    """PyBullet ``positionGain`` (dimensionless, per step) of every joint motor."""
    velocity_gain: float = 1.0
    """PyBullet ``velocityGain`` (dimensionless) of every joint motor."""
    max_force_nm: float = 3.0
    """Motor torque limit (N·m) of the 5 arm joints."""
    gripper_max_force_nm: float = 1.5
    """Motor torque limit (N·m) of the gripper (LeRobot limits the real one to half its torque)."""
    gravity_m_s2: float = 9.81
    """Gravity magnitude along base −z (m/s²)."""
    ground_plane: bool = True
    """Add a visual ground plane at z = 0 (collision-free; the arm base is fixed)."""


@dataclass
class SimCameraConfig:
    """A virtual camera looking at ``target_m`` from a point on a sphere (PyBullet yaw/pitch convention)."""

    width: int = 320
    """Image width (px)."""
    height: int = 240
    """Image height (px)."""
    target_m: tuple[float, float, float] = (0.15, 0.0, 0.12)
    """Looked-at point in the base frame (m)."""
    distance_m: float = 0.7
    """Distance from the camera to ``target_m`` (m)."""
    yaw_deg: float = 30.0
    """Rotation of the viewpoint about base +z (deg); 0 = camera on the base −y side looking along +y."""
    pitch_deg: float = -25.0
    """Elevation of the view direction (deg); negative looks down."""
    fov_deg: float = 55.0
    """Vertical field of view (deg)."""
    near_m: float = 0.02
    far_m: float = 5.0


@dataclass
class SimSceneConfig:
    """What the scene loads: a URDF (``None`` = the built-in SO-101) and its physics."""

    urdf_path: str | None = None
    """SO-101 URDF; the official ``so101_new_calib.urdf`` with its ``assets/`` meshes works as is."""
    physics: SimPhysicsConfig = field(default_factory=SimPhysicsConfig)
