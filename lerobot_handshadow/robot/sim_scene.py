"""The shared headless PyBullet scene: one SO-101 under joint position control, markers, virtual cameras.

Used by the ``so101_sim`` LeRobot robot and by the preview. Frames and units: the robot's
``base_link`` sits at the PyBullet world origin with identity orientation, so world = base frame
(x forward, y left, z up), metres; joint angles in radians in the ``so101_new_calib.urdf``
convention (zero at mid-range). Each scene owns its own ``DIRECT`` physics client, so several
scenes can live in one process. Images come from PyBullet's CPU TinyRenderer: on machines without
a GPU the EGL plugin only reaches Mesa's llvmpipe, measured slower (≈200 ms vs ≈40 ms per 320×240
frame here) and it rendered blank frames in ``DIRECT`` mode.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pybullet as pb

from lerobot_handshadow.robot.sim_config import SimCameraConfig, SimSceneConfig
from lerobot_handshadow.robot.so101 import ARM_JOINTS, BUILTIN_URDF, MOTORS, TOOL_FRAME

logger = logging.getLogger(__name__)

_HIDDEN_M = (0.0, 0.0, -10.0)
"""Where hidden markers are parked (m, base frame): far below the ground, out of every view."""


class SimScene:
    """A PyBullet ``DIRECT`` world with a fixed-base SO-101 driven by ``POSITION_CONTROL`` motors."""

    def __init__(self, config: SimSceneConfig | None = None) -> None:
        self.config = config if config is not None else SimSceneConfig()
        if self.config.physics.physics_hz <= 0:
            raise ValueError(f"physics_hz must be > 0, got {self.config.physics.physics_hz}")
        urdf = Path(self.config.urdf_path) if self.config.urdf_path else BUILTIN_URDF
        if not urdf.is_file():
            raise FileNotFoundError(
                f"SO-101 URDF {urdf} does not exist: pass the path to a so101_new_calib.urdf (with its "
                "assets/ meshes beside it) or leave urdf_path unset for the built-in model"
            )
        self.urdf_path = urdf
        self._cid = pb.connect(pb.DIRECT)
        try:
            self._setup(urdf)
        except Exception:
            pb.disconnect(self._cid)
            raise
        self._markers: dict[str, int] = {}
        self.n_steps = 0
        """Physics steps taken since the scene was built."""
        logger.info("SimScene: %s at %.0f Hz physics", urdf.name, self.config.physics.physics_hz)
        self.reset(np.zeros(len(ARM_JOINTS)), 0.0)

    def _setup(self, urdf: Path) -> None:
        physics = self.config.physics
        pb.setTimeStep(1.0 / physics.physics_hz, physicsClientId=self._cid)
        pb.setGravity(0.0, 0.0, -physics.gravity_m_s2, physicsClientId=self._cid)
        self._robot = pb.loadURDF(
            str(urdf), useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=self._cid
        )
        infos = [
            pb.getJointInfo(self._robot, i, physicsClientId=self._cid)
            for i in range(pb.getNumJoints(self._robot, physicsClientId=self._cid))
        ]
        joint_index = {info[1].decode(): info[0] for info in infos}
        self._link_index = {info[12].decode(): info[0] for info in infos}
        missing = [name for name in MOTORS if name not in joint_index]
        if missing or TOOL_FRAME not in self._link_index:
            raise ValueError(
                f"{urdf} is not an SO-101 description: it lacks joints {missing} or the tool link "
                f"'{TOOL_FRAME}' (expected joints {list(MOTORS)})"
            )
        self._motor_index = [joint_index[name] for name in MOTORS]
        self._chain_links = [infos[joint_index[name]][12].decode() for name in ARM_JOINTS] + [TOOL_FRAME]
        self.lower_rad = np.array([infos[i][8] for i in self._motor_index])
        """(6,) joint lower limits of the loaded URDF, arm then gripper (rad)."""
        self.upper_rad = np.array([infos[i][9] for i in self._motor_index])
        """(6,) joint upper limits of the loaded URDF, arm then gripper (rad)."""
        self._forces = [physics.max_force_nm] * len(ARM_JOINTS) + [physics.gripper_max_force_nm]
        if physics.ground_plane:
            shape = pb.createVisualShape(
                pb.GEOM_BOX, halfExtents=[1.0, 1.0, 0.001], rgbaColor=[0.78, 0.80, 0.82, 1.0],
                physicsClientId=self._cid,
            )
            pb.createMultiBody(
                baseMass=0.0, baseVisualShapeIndex=shape, basePosition=[0.0, 0.0, -0.0011],
                physicsClientId=self._cid,
            )

    @property
    def dt_s(self) -> float:
        """Duration of one physics step (s)."""
        return 1.0 / self.config.physics.physics_hz

    @property
    def time_s(self) -> float:
        """Simulated time since the scene was built (s)."""
        return self.n_steps * self.dt_s

    def reset(self, q_rad: np.ndarray, gripper_rad: float) -> None:
        """Teleport the joints to ``q_rad`` (5,) / ``gripper_rad`` at rest and hold them there."""
        q_all = self._check_targets(q_rad, gripper_rad)
        for index, q in zip(self._motor_index, q_all, strict=True):
            pb.resetJointState(self._robot, index, float(q), 0.0, physicsClientId=self._cid)
        self.set_targets(q_all[:5], q_all[5])

    def _check_targets(self, q_rad: np.ndarray, gripper_rad: float) -> np.ndarray:
        q_rad = np.asarray(q_rad, dtype=np.float64)
        if q_rad.shape != (len(ARM_JOINTS),):
            raise ValueError(f"q_rad must have shape (5,) (arm joints {ARM_JOINTS}), got {q_rad.shape}")
        q_all = np.append(q_rad, float(gripper_rad))
        if not np.all(np.isfinite(q_all)):
            raise ValueError(f"joint targets must be finite, got q_rad={q_rad}, gripper_rad={gripper_rad}")
        return q_all

    def set_targets(self, q_rad: np.ndarray, gripper_rad: float) -> None:
        """Position-control targets: arm ``q_rad`` (5,) and gripper ``gripper_rad`` (rad)."""
        q_all = self._check_targets(q_rad, gripper_rad)
        physics = self.config.physics
        n = len(MOTORS)
        pb.setJointMotorControlArray(
            self._robot, self._motor_index, pb.POSITION_CONTROL, targetPositions=q_all.tolist(),
            forces=self._forces, positionGains=[physics.position_gain] * n,
            velocityGains=[physics.velocity_gain] * n, physicsClientId=self._cid,
        )

    def step(self, dt_s: float) -> int:
        """Advance simulated time by ``dt_s`` seconds; returns the number of physics steps taken."""
        n_steps = round(dt_s * self.config.physics.physics_hz)
        for _ in range(n_steps):
            pb.stepSimulation(physicsClientId=self._cid)
        self.n_steps += n_steps
        return n_steps

    def joint_positions(self) -> tuple[np.ndarray, float]:
        """Measured arm angles ``q_rad`` (5,) and gripper angle (rad)."""
        states = pb.getJointStates(self._robot, self._motor_index, physicsClientId=self._cid)
        q_all = np.array([s[0] for s in states])
        return q_all[:5], float(q_all[5])

    def link_pose(self, link: str) -> np.ndarray:
        """(4, 4) pose of URDF link frame ``link`` in the base frame (m)."""
        if link not in self._link_index:
            raise KeyError(f"link '{link}' is not in {self.urdf_path}; links: {sorted(self._link_index)}")
        state = pb.getLinkState(
            self._robot, self._link_index[link], computeForwardKinematics=True, physicsClientId=self._cid
        )
        T = np.eye(4)
        T[:3, :3] = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        T[:3, 3] = state[4]
        return T

    def chain_points_m(self) -> np.ndarray:
        """(7, 3) base origin, the 5 arm joints' child-link origins and the tool frame (base frame, m)."""
        return np.vstack([np.zeros(3), *(self.link_pose(link)[:3, 3] for link in self._chain_links)])

    def tool_pose(self) -> np.ndarray:
        """(4, 4) pose of the fixed tool frame ``gripper_frame_link`` in the base frame (m)."""
        return self.link_pose(TOOL_FRAME)

    def set_marker(
        self, name: str, p_base_m: np.ndarray | None, rgba: tuple[float, float, float, float] = (1, 0, 0, 1),
        radius_m: float = 0.012,
    ) -> None:
        """Show a small visual-only sphere ``name`` at ``p_base_m`` (3,); ``None`` or NaN hides it.

        Colour and radius are fixed when the marker is first created.
        """
        if name not in self._markers:
            shape = pb.createVisualShape(
                pb.GEOM_SPHERE, radius=radius_m, rgbaColor=list(rgba), physicsClientId=self._cid
            )
            self._markers[name] = pb.createMultiBody(
                baseMass=0.0, baseVisualShapeIndex=shape, basePosition=_HIDDEN_M, physicsClientId=self._cid
            )
        position = np.asarray(_HIDDEN_M if p_base_m is None else p_base_m, dtype=np.float64)
        if position.shape != (3,):
            raise ValueError(f"marker '{name}': p_base_m must have shape (3,), got {position.shape}")
        if not np.all(np.isfinite(position)):  # NaN = missing: hide
            position = np.asarray(_HIDDEN_M)
        pb.resetBasePositionAndOrientation(
            self._markers[name], position.tolist(), [0, 0, 0, 1], physicsClientId=self._cid
        )

    def render(self, camera: SimCameraConfig) -> np.ndarray:
        """(H, W, 3) uint8 RGB image of the scene seen by ``camera``."""
        view = pb.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=list(camera.target_m), distance=camera.distance_m, yaw=camera.yaw_deg,
            pitch=camera.pitch_deg, roll=0.0, upAxisIndex=2, physicsClientId=self._cid,
        )
        projection = pb.computeProjectionMatrixFOV(
            fov=camera.fov_deg, aspect=camera.width / camera.height, nearVal=camera.near_m,
            farVal=camera.far_m, physicsClientId=self._cid,
        )
        _, _, rgba, _, _ = pb.getCameraImage(
            camera.width, camera.height, view, projection, renderer=pb.ER_TINY_RENDERER,
            flags=pb.ER_NO_SEGMENTATION_MASK, physicsClientId=self._cid,
        )
        # this PyBullet build returns a tuple of ints: bytes() converts it ≈ 4× faster than np.asarray
        pixels = np.frombuffer(bytes(rgba), dtype=np.uint8) if isinstance(rgba, tuple | list) else rgba
        return np.asarray(pixels, dtype=np.uint8).reshape(camera.height, camera.width, 4)[..., :3].copy()

    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if self._cid >= 0 and pb.isConnected(physicsClientId=self._cid):
            pb.disconnect(physicsClientId=self._cid)
        self._cid = -1

    def __enter__(self) -> SimScene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
