"""Serial-chain forward kinematics and geometric Jacobian parsed from a URDF.

Any URDF is accepted (the built-in SO-101 model by default, or a user's own calibrated one): the
path ``base_link → tool_link`` is extracted, fixed joints are folded into the next joint's origin
(or into the tool offset), and revolute / continuous joints become the chain's joints. Poses are
``base_link``-frame homogeneous matrices in metres; joint angles are radians.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_handshadow.robot.so101 import BUILTIN_URDF, TOOL_FRAME

logger = logging.getLogger(__name__)

_MOVABLE = ("revolute", "continuous")
_FIXED = "fixed"


def rpy_to_matrix(rpy_rad: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z) → 3×3 rotation ``Rz(y) @ Ry(p) @ Rx(r)``."""
    r, p, y = (float(a) for a in rpy_rad)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _floats(text: str | None, default: str, what: str, source: Path) -> np.ndarray:
    try:
        values = np.array([float(v) for v in (text or default).split()])
    except ValueError as err:
        raise ValueError(f"{source}: cannot parse {what} {text!r} as numbers") from err
    if values.shape != (3,):
        raise ValueError(f"{source}: {what} {text!r} must have 3 numbers")
    return values


def _origin_matrix(joint: ET.Element, source: Path) -> np.ndarray:
    origin = joint.find("origin")
    T = np.eye(4)
    if origin is not None:
        T[:3, :3] = rpy_to_matrix(_floats(origin.get("rpy"), "0 0 0", "origin rpy", source))
        T[:3, 3] = _floats(origin.get("xyz"), "0 0 0", "origin xyz", source)
    return T


def _rotation_z_to(axis: np.ndarray) -> np.ndarray:
    """A rotation whose z column is the unit vector ``axis``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, axis)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(axis, x), axis], axis=1)


@dataclass(frozen=True)
class SerialChain:
    """A chain of revolute joints from ``base_link`` to a tool frame.

    Joint ``i`` turns about the z axis of its joint frame, which sits at ``origins[i]`` in the
    previous joint frame at zero angle (fixed joints folded in; URDF axes were rotated onto z by
    ``load_chain``, which leaves the angles and all poses unchanged). ``T_last_tool`` maps the last
    joint frame to the tool frame.
    """

    joint_names: tuple[str, ...]
    origins: np.ndarray
    """(n, 4, 4) joint frames at zero angle, each in the previous joint frame (the first in base)."""
    T_last_tool: np.ndarray
    """(4, 4) last joint frame → tool frame."""
    lower_rad: np.ndarray
    """(n,) lower joint limits (−inf for continuous joints)."""
    upper_rad: np.ndarray
    """(n,) upper joint limits (+inf for continuous joints)."""
    base_link: str = "base_link"
    tool_link: str = TOOL_FRAME

    def __post_init__(self) -> None:
        # local(q) = origin @ [Rz(q) 0; 0 1] = origin + sin q · A1 + (1 − cos q) · A2, with
        # Rz(q) = I + sin q · K + (1 − cos q) · K², K = skew(z).
        K = np.zeros((4, 4))
        K[0, 1], K[1, 0] = -1.0, 1.0
        object.__setattr__(self, "_A1", self.origins @ K)
        object.__setattr__(self, "_A2", self.origins @ (K @ K))

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def _check_q(self, q_rad: np.ndarray) -> np.ndarray:
        q = np.asarray(q_rad, dtype=np.float64)
        if q.shape[-1:] != (self.n_joints,) or q.ndim > 2:
            raise ValueError(
                f"q_rad must have shape ({self.n_joints},) or (N, {self.n_joints}), got {q.shape}"
            )
        return q

    def frames(self, q_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Batched pass for ``q_rad`` (N, n): tool poses (N, 4, 4), joint positions (N, n, 3) and
        joint axes (N, n, 3, unit), all in the base frame (m)."""
        joints = self.origins + np.sin(q_rad)[..., None, None] * self._A1
        joints += (1.0 - np.cos(q_rad))[..., None, None] * self._A2
        for i in range(1, self.n_joints):
            np.matmul(joints[:, i - 1], joints[:, i], out=joints[:, i])
        return joints[:, -1] @ self.T_last_tool, joints[:, :, :3, 3], joints[:, :, :3, 2]

    def fk(self, q_rad: np.ndarray) -> np.ndarray:
        """Tool pose in the base frame: ``q_rad`` (n,) → (4, 4), or (N, n) → (N, 4, 4)."""
        q = self._check_q(q_rad)
        T, _, _ = self.frames(np.atleast_2d(q))
        return T[0] if q.ndim == 1 else T

    def jacobian(self, q_rad: np.ndarray) -> np.ndarray:
        """Geometric Jacobian (6, n) of the tool frame, base-frame axes: rows 0–2 linear velocity
        of the tool origin (m/rad), rows 3–5 angular velocity (rad/rad)."""
        q = self._check_q(q_rad)
        if q.ndim != 1:
            raise ValueError(f"jacobian takes one configuration of shape ({self.n_joints},), got {q.shape}")
        T, p_joints, w = self.frames(q[None])
        J_v = np.cross(w[0], T[0, :3, 3] - p_joints[0])
        return np.concatenate([J_v.T, w[0].T], axis=0)


def load_chain(
    urdf_path: str | Path = BUILTIN_URDF, base_link: str = "base_link", tool_link: str = TOOL_FRAME
) -> SerialChain:
    """Parse ``urdf_path`` and return the serial chain ``base_link → tool_link``."""
    path = Path(urdf_path)
    if not path.is_file():
        raise FileNotFoundError(f"URDF {path} does not exist (pass the path of a robot description .urdf)")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise ValueError(f"{path} is not valid URDF/XML: {err}") from err
    by_child: dict[str, ET.Element] = {}
    for joint in root.iter("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None:
            continue
        by_child[child.get("link", "")] = joint
    path_joints: list[ET.Element] = []
    link = tool_link
    while link != base_link:
        joint = by_child.get(link)
        if joint is None:
            links = sorted({j.find("child").get("link", "") for j in by_child.values()} | {base_link})
            raise ValueError(
                f"{path}: no kinematic path from link {base_link!r} to {tool_link!r} (stuck at {link!r}); "
                f"links in this URDF: {', '.join(links)}"
            )
        path_joints.append(joint)
        link = joint.find("parent").get("link", "")
    path_joints.reverse()

    names: list[str] = []
    origins: list[np.ndarray] = []
    lower: list[float] = []
    upper: list[float] = []
    pending = np.eye(4)
    for joint in path_joints:
        kind = joint.get("type")
        T_origin = pending @ _origin_matrix(joint, path)
        if kind == _FIXED:
            pending = T_origin
            continue
        if kind not in _MOVABLE:
            raise ValueError(
                f"{path}: joint {joint.get('name')!r} has type {kind!r}; only revolute, continuous and fixed "
                "joints are supported between base and tool"
            )
        axis_el = joint.find("axis")
        axis = _floats(axis_el.get("xyz") if axis_el is not None else None, "1 0 0", "axis", path)
        norm = np.linalg.norm(axis)
        if norm < 1e-9:
            raise ValueError(f"{path}: joint {joint.get('name')!r} has a zero axis")
        limit = joint.find("limit")
        if kind == "revolute":
            if limit is None or limit.get("lower") is None or limit.get("upper") is None:
                raise ValueError(
                    f"{path}: revolute joint {joint.get('name')!r} needs <limit lower=.. upper=..>"
                )
            lo, hi = float(limit.get("lower")), float(limit.get("upper"))
        else:
            lo, hi = -np.inf, np.inf
        # Turn the joint frame so that its z axis is the joint axis; undo it in what follows.
        C = np.eye(4)
        C[:3, :3] = _rotation_z_to(axis / norm)
        names.append(joint.get("name", f"joint{len(names)}"))
        origins.append(T_origin @ C)
        lower.append(lo)
        upper.append(hi)
        pending = C.T
    if not names:
        raise ValueError(f"{path}: the path {base_link!r} → {tool_link!r} has no movable joint")
    chain = SerialChain(
        joint_names=tuple(names), origins=np.stack(origins), T_last_tool=pending,
        lower_rad=np.array(lower), upper_rad=np.array(upper), base_link=base_link, tool_link=tool_link,
    )
    logger.debug("loaded %d-joint chain %s → %s from %s", chain.n_joints, base_link, tool_link, path)
    return chain
