"""The depth → colour extrinsic against references outside our bag writer and reader.

The colour stream's ``tf/0`` is decoded with rosbags' own deserialiser (not ``ros1_messages``) and
its quaternion turned into a matrix with librealsense's ``quat2rot`` (``ros_file_format.h``:
``rs2_extrinsics.rotation`` column-major, ``m01 = 2·qx·qy − 2·qz·qw``, ...), the matrix that
``rs2_transform_point_to_point`` applies: ``X_colour = R·X_depth + t``. A writer and reader that
both invert (or both transpose) the extrinsic pass a round trip but not these tests.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from rosbags.rosbag1 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from lerobot_handshadow.convert.recording.bag_reader import open_recording
from lerobot_handshadow.convert.recording.bag_writer import RealSenseBagWriter
from lerobot_handshadow.types import Intrinsics, RigidTransform

COLOR_TF = "/device_0/sensor_1/Color_0/tf/0"
SDK_T_MM = np.array([14.31, 0.60, 0.61])
"""Depth → colour translation pyrealsense2 2.59 reports for the shared bag (REFERENCE §7)."""


def sdk_quat2rot(x: float, y: float, z: float, w: float) -> np.ndarray:
    """librealsense's ``quat2rot``, as the row/column matrix ``rs2_transform_point_to_point`` uses."""
    return np.array(
        [
            [1 - 2 * y * y - 2 * z * z, 2 * x * y - 2 * z * w, 2 * x * z + 2 * y * w],
            [2 * x * y + 2 * z * w, 1 - 2 * x * x - 2 * z * z, 2 * y * z - 2 * x * w],
            [2 * x * z - 2 * y * w, 2 * y * z + 2 * x * w, 1 - 2 * x * x - 2 * y * y],
        ]
    )


def rosbags_transform(path: Path, topic: str = COLOR_TF) -> tuple[np.ndarray, np.ndarray]:
    """(R, t_m) of ``topic``'s single ``geometry_msgs/Transform``, decoded by rosbags."""
    typestore = get_typestore(Stores.EMPTY)
    with Reader(path) as reader:
        for conn in reader.connections:
            typestore.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        (conn,) = [c for c in reader.connections if c.topic == topic]
        ((_, _, raw),) = list(reader.messages([conn]))
        msg = typestore.deserialize_ros1(raw, conn.msgtype)
    q, t = msg.rotation, msg.translation
    return sdk_quat2rot(q.x, q.y, q.z, q.w), np.array([t.x, t.y, t.z])


def test_real_sdk_bag_extrinsic_is_read_as_the_sdk_reports_it(sdk_bag: Path) -> None:
    R_ref, t_ref = rosbags_transform(sdk_bag)
    np.testing.assert_allclose(t_ref * 1e3, SDK_T_MM, atol=0.005)  # SDK's numbers, rounded to 0.01 mm
    with open_recording(sdk_bag) as rec:
        d2c = rec.depth_to_color
    np.testing.assert_allclose(d2c.t_m * 1e3, SDK_T_MM, atol=0.005)  # not inverted (that gives −14.3)
    np.testing.assert_allclose(d2c.R, R_ref, atol=1e-6)
    # the rotation is 0.95° from identity: a transposed reading would be off by 1e-2, caught above
    assert np.abs(R_ref - R_ref.T).max() > 5e-3


def test_written_extrinsic_decodes_with_rosbags_as_given(tmp_path: Path) -> None:
    """What our writer stores, read by rosbags + librealsense's formula, is the extrinsic given to it,
    and the colour image of a depth-frame point is ``R·X_depth + t`` (not ``Rᵀ·(X − t)``)."""
    R = cv2.Rodrigues(np.array([0.2, -0.3, 0.1]))[0]
    t_m = np.array([0.0149, -0.0021, 0.0033])
    intr = Intrinsics(32, 24, 30.0, 30.0, 15.5, 11.5)
    path = tmp_path / "extrinsic.bag"
    with RealSenseBagWriter(path, intr, intr, RigidTransform(R, t_m), 0.001) as writer:
        writer.add_depth(0.0, np.full((24, 32), 500, np.uint16))
        writer.add_color(0.0, np.zeros((24, 32, 3), np.uint8))
    R_ref, t_ref = rosbags_transform(path)
    np.testing.assert_allclose(t_ref, t_m, atol=1e-12)
    np.testing.assert_allclose(R_ref, R, atol=1e-9)
    x_depth = np.array([0.1, -0.05, 0.6])
    with open_recording(path) as rec:
        np.testing.assert_allclose(
            rec.depth_to_color.apply(x_depth[None])[0], R_ref @ x_depth + t_ref, atol=1e-9
        )


def _rosbags_messages(path: Path, suffix: str) -> list:
    typestore = get_typestore(Stores.EMPTY)
    with Reader(path) as reader:
        for conn in reader.connections:
            typestore.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        (conn,) = [c for c in reader.connections if c.topic.endswith(suffix)]
        return [typestore.deserialize_ros1(raw, conn.msgtype) for _, _, raw in reader.messages([conn])]


def test_real_bag_intrinsics_depth_units_and_depth_statistics_equal_rosbags(sdk_bag: Path) -> None:
    """The reader's intrinsics, depth units and depth image against rosbags' decoding of the same
    ``camera_info`` (K = [fx 0 cx; 0 fy cy; 0 0 1]), ``Depth Units`` option and image messages."""
    with open_recording(sdk_bag) as rec:
        intrinsics = {"Depth_0": rec.depth_intrinsics, "Color_0": rec.color_intrinsics}
        units = rec.depth_units_m
        (frame,) = list(rec.iter_frames(align=False))
    for stream, intr in intrinsics.items():
        (info,) = _rosbags_messages(sdk_bag, f"{stream}/info/camera_info")
        K = np.asarray(info.K).reshape(3, 3)
        assert (intr.width, intr.height) == (info.width, info.height)
        np.testing.assert_allclose(
            [intr.fx, intr.fy, intr.cx, intr.cy], [K[0, 0], K[1, 1], K[0, 2], K[1, 2]], rtol=1e-7
        )
    (depth_units,) = _rosbags_messages(sdk_bag, "option/Depth Units/value")
    assert units == np.float32(depth_units.data) == np.float32(0.001)
    depth_msgs = _rosbags_messages(sdk_bag, "Depth_0/image/data")
    raws = [np.asarray(m.data).view("<u2").reshape(m.height, m.width) for m in depth_msgs]
    assert any(
        np.array_equal(frame.depth_raw, raw) for raw in raws
    )  # one of the two depth frames, bit for bit
