"""Hand → gripper conventions checked against references outside our code.

The expected gripper poses here come from the official SO-101 URDF and its meshes, parsed in this
file (no ``robot.kinematics``, no ``hand_pose`` rotation, no ``synthetic_hand``), and from poses
described in words:

* URDF facts: the jaws open along ``gripper_frame_link`` x; the moving jaw is on the tool −x side
  and turns about tool −y; raising the gripper joint opens it (LeRobot's gripper 100 = open = upper
  limit); the approach is tool z (base +x at q = 0).
* Hands built from the jaws (thumb along the moving jaw, index along the fixed jaw, fingers along
  the approach), posed in words: a right hand in a thumb-up handshake pointing forward (moving jaw
  on top: wrist roll 0), palm down pointing forward (thumb on the robot's left: roll +90°, checked
  with PyBullet too), pointing down at the table with the palm towards the robot.
* MediaPipe's reference landmarks of a real thumbs-up photo, seen from the robot's left.
"""

from __future__ import annotations

import json
import struct
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from lerobot_handshadow.convert.retarget.gripper import GripperConfig, gripper_angles, opening_angles
from lerobot_handshadow.convert.retarget.hand_pose import HandPoseConfig, gripper_target_from_landmarks
from lerobot_handshadow.robot.so101 import joints_to_action

ALL = np.ones(21, dtype=bool)
X, Y, Z = np.eye(3)
TOOL = "gripper_frame_link"
MOVING_JAW = "moving_jaw_so101_v1_link"
FIXED_JAW_MESH = "wrist_roll_follower_so101_v1.stl"


@dataclass(frozen=True)
class _Joint:
    name: str
    kind: str
    parent: str
    T_parent_joint: np.ndarray
    axis: np.ndarray


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: Rz(y) @ Ry(p) @ Rx(r)."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return (
        np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    )


def _about(axis: np.ndarray, q: float) -> np.ndarray:
    """Rodrigues rotation by ``q`` rad about ``axis``."""
    a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(q) * K + (1 - np.cos(q)) * K @ K


def _pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _origin(element: ET.Element) -> np.ndarray:
    o = element.find("origin")
    xyz = np.array(o.get("xyz", "0 0 0").split(), dtype=np.float64)
    return _pose(_rpy(*np.array(o.get("rpy", "0 0 0").split(), dtype=np.float64)), xyz)


def _stl(path: Path) -> np.ndarray:
    """Vertices (N, 3) of a binary STL."""
    raw = path.read_bytes()
    (n,) = struct.unpack("<I", raw[80:84])
    facets = np.frombuffer(
        raw[84 : 84 + 50 * n], dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    )
    return facets["v"].reshape(-1, 3).astype(np.float64)


class Urdf:
    """The official URDF read with ElementTree: forward kinematics and mesh vertices per link."""

    def __init__(self, path: Path) -> None:
        root = ET.parse(path).getroot()
        self.folder = path.parent
        self.joints = {
            j.find("child").get("link"): _Joint(
                j.get("name"),
                j.get("type"),
                j.find("parent").get("link"),
                _origin(j),
                np.array(
                    (j.find("axis").get("xyz") if j.find("axis") is not None else "0 0 1").split(), float
                ),
            )
            for j in root.findall("joint")
        }
        self.limits = {
            j.get("name"): (float(j.find("limit").get("lower")), float(j.find("limit").get("upper")))
            for j in root.findall("joint")
            if j.get("type") == "revolute"
        }
        self.visuals = {
            link.get("name"): [
                (v.find("geometry/mesh").get("filename"), _origin(v)) for v in link.findall("visual")
            ]
            for link in root.findall("link")
        }

    def fk(self, link: str, q: dict[str, float] | None = None) -> np.ndarray:
        """``T_base_link`` (4, 4) at joint angles ``q`` (rad by joint name, 0 if absent)."""
        q = q or {}
        T = np.eye(4)
        while link in self.joints:
            j = self.joints[link]
            motion = (
                _pose(_about(j.axis, q.get(j.name, 0.0)), np.zeros(3)) if j.kind == "revolute" else np.eye(4)
            )
            T = j.T_parent_joint @ motion @ T
            link = j.parent
        return T

    def mesh_in(self, link: str, mesh_name: str, frame_T_link: np.ndarray) -> np.ndarray:
        """Vertices of ``link``'s visual mesh ``mesh_name`` in a frame given by ``frame_T_link``."""
        (T_link_visual,) = [T for name, T in self.visuals[link] if name.endswith(mesh_name)]
        v = _stl(self.folder / next(name for name, _ in self.visuals[link] if name.endswith(mesh_name)))
        return (frame_T_link @ T_link_visual @ np.c_[v, np.ones(len(v))].T).T[:, :3]


@pytest.fixture(scope="module")
def urdf(official_urdf: Path) -> Urdf:
    return Urdf(official_urdf)


def _moving_jaw_in_tool(urdf: Urdf, gripper_rad: float) -> np.ndarray:
    tool_T_jaw = np.linalg.inv(urdf.fk(TOOL)) @ urdf.fk(MOVING_JAW, {"gripper": gripper_rad})
    return urdf.mesh_in(MOVING_JAW, "moving_jaw_so101_v1.stl", tool_T_jaw)


def _fixed_jaw_in_tool(urdf: Urdf) -> np.ndarray:
    return urdf.mesh_in(
        "gripper_link", FIXED_JAW_MESH, np.linalg.inv(urdf.fk(TOOL)) @ urdf.fk("gripper_link")
    )


def _tip(vertices_tool: np.ndarray) -> np.ndarray:
    """A jaw's tip: the mean of its vertices within 10 mm of its farthest point along the approach."""
    return vertices_tool[vertices_tool[:, 2] > vertices_tool[:, 2].max() - 0.01].mean(axis=0)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1.0, 1.0))))


def _rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(Ra.T @ Rb) - 1.0) / 2.0, -1.0, 1.0))))


def wrist_roll_for(urdf: Urdf, R_base_tool: np.ndarray) -> tuple[float, float]:
    """The wrist roll (deg) that best gives the tool orientation ``R_base_tool``, and the residual
    (deg): shoulder pan and wrist flex searched on grids refined 10° → 1° → 0.1° (lift and elbow
    turn about axes parallel to flex, so they add no orientation), roll solved in closed form about
    its own axis for each."""
    tool_from_gripper = (np.linalg.inv(urdf.fk("gripper_link")) @ urdf.fk(TOOL))[:3, :3]

    def solve(pan: float, flex: float) -> tuple[float, float]:
        A = urdf.fk("gripper_link", {"shoulder_pan": pan, "wrist_flex": flex})[:3, :3]
        M = A.T @ R_base_tool @ tool_from_gripper.T
        roll = float(np.arctan2(M[1, 0] - M[0, 1], M[0, 0] + M[1, 1]))
        return _rotation_angle_deg(A @ _about(Z, roll) @ tool_from_gripper, R_base_tool), roll

    grid = [
        (pan, flex)
        for pan in np.radians(np.arange(-110.0, 111.0, 10.0))
        for flex in np.radians(np.arange(-90.0, 91.0, 10.0))
    ]
    for step_deg in (1.0, 0.1):
        pan0, flex0 = min(grid, key=lambda x: solve(*x)[0])
        local = np.radians(np.arange(-10.0, 10.5, 1.0) * step_deg)
        grid = [(pan0 + a, flex0 + b) for a in local for b in local]
    error, roll = solve(*min(grid, key=lambda x: solve(*x)[0]))
    return float(np.degrees(roll)), error


def test_urdf_jaw_geometry(urdf: Urdf) -> None:
    """The facts the hand → tool map rests on, read from the URDF and its meshes."""
    T_tool = urdf.fk(TOOL)
    np.testing.assert_allclose(T_tool[:3, 3], [0.3914, 0.0, 0.2265], atol=5e-4)  # REFERENCE §3
    assert _angle_deg(T_tool[:3, 2], X) < 1.0  # approach = base +x at q = 0
    assert _angle_deg(T_tool[:3, 0], -Z) < 3.0  # tool x ≈ base −z (2.8°: wrist_roll origin pitch)
    tool_T_jaw = np.linalg.inv(T_tool) @ urdf.fk(MOVING_JAW)
    np.testing.assert_allclose(tool_T_jaw[:3, 2], -Y, atol=1e-3)  # the moving jaw turns about tool −y
    moving, fixed = _moving_jaw_in_tool(urdf, 0.0), _fixed_jaw_in_tool(urdf)
    assert moving.mean(axis=0)[0] < -0.02  # the moving jaw is on the tool −x side
    assert abs(_tip(fixed)[0]) < 0.005 and abs(_tip(fixed)[1]) < 0.005  # the fixed jaw's tip on the tool axis
    lower, upper = urdf.limits["gripper"]
    gaps = [_tip(fixed)[0] - _tip(_moving_jaw_in_tool(urdf, q))[0] for q in (lower, 0.0, 0.3, 0.6)]
    assert gaps[0] < 0.01 and np.all(np.diff(gaps) > 0.01), gaps  # closed at the lower limit, opens with q
    # LeRobot's gripper 0-100 maps the calibrated range low → high: 100 = the upper limit = open.
    g = joints_to_action(np.zeros((2, 5)), np.array([lower, upper]))[:, 5]
    np.testing.assert_allclose(g, [0.0, 100.0], atol=1e-3)


def _jaw_hand(urdf: Urdf, T_base_tool: np.ndarray, gripper_rad: float) -> np.ndarray:
    """Landmarks (21, 3) of a right hand laid on the URDF's jaws at tool pose ``T_base_tool``: thumb
    tip on the moving jaw's tip, index tip on the fixed jaw's tip, each finger running 60 mm back
    along the approach to its MCP, the wrist 80 mm behind the knuckles."""
    thumb_tip, index_tip = _tip(_moving_jaw_in_tool(urdf, gripper_rad)), _tip(_fixed_jaw_in_tool(urdf))
    p = np.zeros((21, 3))
    p[4], p[8] = thumb_tip, index_tip
    p[2], p[5] = thumb_tip - 0.06 * Z, index_tip - 0.06 * Z
    p[1], p[3] = p[2] - 0.03 * Z, 0.5 * (p[2] + p[4])
    p[6], p[7] = p[5] + 0.03 * Z, p[5] + 0.045 * Z
    p[0] = 0.5 * (p[2] + p[5]) - 0.08 * Z
    for k, base in enumerate((9, 13, 17)):  # the other fingers curled beside the index
        p[base : base + 4] = p[5:9] + (0.018 * (k + 1)) * X - np.array([0, 0, 0.01 * (k + 1)])
    return p @ T_base_tool[:3, :3].T + T_base_tool[:3, 3]


WORDS = {
    # name: (tool axes x, y, z in the base frame as the words give them, expected wrist roll deg)
    "handshake, thumb up, pointing forward": (np.column_stack([-Z, Y, X]), 0.0),
    # a right hand; the URDF and PyBullet put the moving jaw on the left at +90°
    "palm down, thumb left, pointing forward": (np.column_stack([-Y, -Z, X]), 90.0),
    "palm down, thumb right (a left hand), pointing forward": (np.column_stack([Y, Z, X]), -90.0),
    "pointing down at the table, palm to the robot, thumb left": (np.column_stack([-Y, -X, -Z]), None),
}


@pytest.mark.parametrize("words", list(WORDS))
def test_hands_posed_in_words_ask_for_the_gripper_pose_in_words(urdf: Urdf, words: str) -> None:
    """A hand laid on the URDF's jaws in a pose described in words gives that gripper pose.

    Words → numbers: the approach is where the fingers point; the jaws open along thumb → index
    (tool x, the moving jaw on the thumb's side); the roll is what the URDF's own FK needs to turn
    the moving jaw to the thumb's side. Tolerances: 2° on axes (the jaw tips sit 0.9 mm apart along
    the approach, a 0.9° tilt), 6° on the roll: measured 3.1° off 0° / 90° in both forward poses, the
    wrist_roll joint's origin pitches its axis 2.8° (0.0487 rad) off the approach."""
    R_words, roll_words = WORDS[words]
    T_words = _pose(R_words, np.array([0.25, 0.02, 0.15]))
    p = _jaw_hand(urdf, T_words, gripper_rad=0.4)
    target = gripper_target_from_landmarks(p, ALL, HandPoseConfig())
    assert target is not None
    R = target.T_base_tool[:3, :3]
    assert _angle_deg(R[:, 2], R_words[:, 2]) < 2.0, R  # approach
    assert _angle_deg(R[:, 0], R_words[:, 0]) < 2.0, R  # jaw axis, thumb → index
    # the tool point is between the jaw tips (60 mm offset from the knuckles), not behind the hand
    assert np.linalg.norm(target.T_base_tool[:3, 3] - 0.5 * (p[4] + p[8])) < 0.005
    # the URDF's moving jaw, placed at the requested pose, is on the thumb's side
    jaw_base = _moving_jaw_in_tool(urdf, 0.4) @ R.T + target.T_base_tool[:3, 3]
    assert (jaw_base.mean(axis=0) - target.T_base_tool[:3, 3]) @ (p[2] - p[5]) > 0.0
    roll_deg, residual_deg = wrist_roll_for(urdf, R)
    assert residual_deg < 3.0, f"{words}: no SO-101 pose within {residual_deg:.1f}°"
    if roll_words is not None:
        assert abs(roll_deg - roll_words) < 6.0, (
            f"{words}: wrist roll {roll_deg:.1f}°, words say {roll_words}°"
        )


def test_opening_the_jaw_hand_opens_the_gripper(urdf: Urdf) -> None:
    """The jaw hand closed (moving jaw at the lower limit) reads near closed (LeRobot gripper < 15),
    opened to 0.8 rad it reads open (> 40): gripper 0-100 runs closed → open like LeRobot's, the
    thumb-index angle drives it."""
    T = _pose(WORDS["handshake, thumb up, pointing forward"][0], np.array([0.25, 0.0, 0.15]))
    lower, _ = urdf.limits["gripper"]
    hands = np.stack([_jaw_hand(urdf, T, lower), _jaw_hand(urdf, T, 0.8)])
    phi, _ = opening_angles(hands, np.ones((2, 21), dtype=bool), GripperConfig())
    g = joints_to_action(np.zeros((2, 5)), gripper_angles(phi, GripperConfig()))[:, 5]
    assert g[0] < 15.0 and g[1] > 40.0, g


def test_urdf_roll_sign_agrees_with_pybullet(urdf: Urdf) -> None:
    """This file's FK against PyBullet at wrist roll +90°: thumb-left (moving jaw on base +y)."""
    pybullet = pytest.importorskip("pybullet")
    client = pybullet.connect(pybullet.DIRECT)
    try:
        robot = pybullet.loadURDF(
            str(urdf.folder / "so101_new_calib.urdf"), useFixedBase=True, physicsClientId=client
        )
        info = [
            pybullet.getJointInfo(robot, i, physicsClientId=client)
            for i in range(pybullet.getNumJoints(robot, physicsClientId=client))
        ]
        joint = {i[1].decode(): i[0] for i in info}
        link = {i[12].decode(): i[0] for i in info}
        pybullet.resetJointState(robot, joint["wrist_roll"], np.pi / 2, physicsClientId=client)
        state = pybullet.getLinkState(
            robot, link[TOOL], computeForwardKinematics=True, physicsClientId=client
        )
        R_pb = np.array(pybullet.getMatrixFromQuaternion(state[5])).reshape(3, 3)
    finally:
        pybullet.disconnect(client)
    np.testing.assert_allclose(R_pb, urdf.fk(TOOL, {"wrist_roll": np.pi / 2})[:3, :3], atol=1e-4)
    assert R_pb[:, 0] @ -Y > 0.99  # tool −x (moving jaw) = base +y at roll +90°
    np.testing.assert_allclose(urdf.fk(TOOL, {"wrist_roll": np.pi / 2})[:3, 3], state[4], atol=1e-5)


def _thumbs_up_in_base(landmarks_json: Path) -> np.ndarray:
    """MediaPipe's landmarks of the thumbs-up photo, seen by a camera at the robot's left looking
    right: image left = base forward (+x, where the fist points), image up = base up. Orthographic,
    pixels scaled so the knuckles span ~3 cm (the hand frame does not depend on scale)."""
    data = json.loads(landmarks_json.read_text())
    uvz = np.asarray(data["normalized_landmarks_xyz"], dtype=np.float64)
    p_img = np.c_[uvz[:, 0] * data["width"], uvz[:, 1] * data["height"], uvz[:, 2] * data["width"]] * 1.6e-4
    R_base_img = np.column_stack([-X, -Z, -Y])  # image right = base −x, down = −z, into the image = −y
    return p_img @ R_base_img.T + np.array([0.25, 0.0, 0.15])


def test_thumbs_up_puts_the_thumb_on_the_upper_jaw(thumbs_up: tuple[Path, Path]) -> None:
    """The real thumbs-up (a right hand, palm towards the camera, thumb up): the thumb side — the
    moving jaw, tool −x — is the upper side and the index knuckle below and ahead of the thumb's."""
    p = _thumbs_up_in_base(thumbs_up[1])
    target = gripper_target_from_landmarks(p, ALL, HandPoseConfig())
    assert target is not None
    R = target.T_base_tool[:3, :3]
    assert -R[:, 0] @ Z > 0.0, R  # tool −x (moving jaw, thumb) points up
    assert (p[5] - p[2]) @ X > 0.0 and (p[5] - p[2]) @ Z < 0.0


def test_thumbs_up_handshake_asks_for_wrist_roll_zero(urdf: Urdf, thumbs_up: tuple[Path, Path]) -> None:
    """``hand_pose``'s claim on a real hand: MediaPipe's landmarks of the thumb-up photo, thumb on
    top, ask for wrist roll ≈ 0 (the paper's thumb → index MCP jaw axis asks for 77°).

    Measured 9.4°, tolerance 20° (≈ 2×): the photo's knuckle line leans 5.6° from the image's
    vertical, and the curled index turns the fingers' direction 30° up towards the camera."""
    p = _thumbs_up_in_base(thumbs_up[1])
    target = gripper_target_from_landmarks(p, ALL, HandPoseConfig())
    roll_deg, residual_deg = wrist_roll_for(urdf, target.T_base_tool[:3, :3])
    assert residual_deg < 3.0
    assert abs(roll_deg) < 20.0, f"roll {roll_deg:.1f}°"
    paper = gripper_target_from_landmarks(p, ALL, HandPoseConfig(jaw_axis="thumb_index", thumb_base="mcp"))
    assert abs(wrist_roll_for(urdf, paper.T_base_tool[:3, :3])[0]) > 60.0  # the paper's axis: far off
