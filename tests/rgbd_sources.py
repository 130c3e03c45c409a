"""Writers of the other recording formats for the tests: ROS 2 bags as realsense-ros records them
(with rosbags' own rosbag2 writer) and frame folders."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import yaml
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from lerobot_handshadow.convert.recording.bag_writer import quaternion_xyzw
from lerobot_handshadow.convert.recording.rosbag2_reader import EXTRINSICS, EXTRINSICS_MSG
from lerobot_handshadow.types import Intrinsics, RigidTransform

NS = "/camera/camera"
"""realsense-ros 4.x topic namespace (camera_namespace/camera_name)."""


def _typestore():
    ts = get_typestore(Stores.ROS2_HUMBLE)
    ts.register(get_types_from_msg(EXTRINSICS_MSG, EXTRINSICS))
    return ts


def _header(ts, t_s: float, frame_id: str):
    t_ns = round(t_s * 1e9)
    stamp = ts.types["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9)
    return ts.types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


def camera_info(ts, intr: Intrinsics, frame_id: str, model: str = "plumb_bob"):
    T = ts.types
    return T["sensor_msgs/msg/CameraInfo"](
        header=_header(ts, 0.0, frame_id),
        height=intr.height,
        width=intr.width,
        distortion_model=model,
        d=np.asarray(intr.coeffs, dtype=np.float64),
        k=np.array([intr.fx, 0, intr.cx, 0, intr.fy, intr.cy, 0, 0, 1], dtype=np.float64),
        r=np.eye(3).ravel(),
        p=np.zeros(12),
        binning_x=0,
        binning_y=0,
        roi=T["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        ),
    )


def write_ros2_recording(
    path: Path,
    color: Intrinsics,
    depth: Intrinsics,
    color_frames: list[tuple[float, np.ndarray]],
    depth_frames: list[tuple[float, np.ndarray]],
    storage: str = "mcap",
    aligned: bool = True,
    depth_to_color: RigidTransform | None = None,
    extrinsics: str = "topic",
    compressed: bool = False,
    namespace: str = NS,
) -> Path:
    """A realsense-ros-style ROS 2 bag (a folder) of RGB ``color_frames`` and uint16 (mm) ``depth_frames``.

    ``aligned``: depth on ``aligned_depth_to_color/image_raw`` (colour intrinsics); else raw
    ``depth/image_rect_raw`` with extrinsics as an ``extrinsics/depth_to_color`` "topic" or in
    "tf_static" (the driver's frames: camera_link → camera_{depth,color}_frame → *_optical_frame).
    ``compressed``: colour as JPEG on ``color/image_raw/compressed``, depth as compressedDepth PNG.
    """
    ts = _typestore()
    T = ts.types
    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
    depth_ns = f"{namespace}/aligned_depth_to_color" if aligned else f"{namespace}/depth"
    depth_image = "image_raw" if aligned else "image_rect_raw"
    d_frame = "camera_color_optical_frame" if aligned else "camera_depth_optical_frame"
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns: dict[str, object] = {}

        def write(topic: str, msgtype: str, t_s: float, msg: object) -> None:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], round(t_s * 1e9) + 1000, ts.serialize_cdr(msg, msgtype))

        write(
            f"{namespace}/color/camera_info",
            "sensor_msgs/msg/CameraInfo",
            0,
            camera_info(ts, color, "camera_color_optical_frame"),
        )
        write(
            f"{depth_ns}/camera_info",
            "sensor_msgs/msg/CameraInfo",
            0,
            camera_info(ts, color if aligned else depth, d_frame),
        )
        if not aligned and extrinsics == "topic":
            d2c = depth_to_color or RigidTransform.identity()
            msg = T[EXTRINSICS](
                rotation=d2c.R.T.ravel().astype(np.float64), translation=d2c.t_m.astype(np.float64)
            )
            write(f"{namespace}/extrinsics/depth_to_color", EXTRINSICS, 0, msg)
        if not aligned and extrinsics == "tf_static":
            write(
                "/tf_static",
                "tf2_msgs/msg/TFMessage",
                0,
                _tf_static(ts, depth_to_color or RigidTransform.identity()),
            )
        events = sorted(
            [(t, 0, i) for i, (t, _) in enumerate(color_frames)]
            + [(t, 1, i) for i, (t, _) in enumerate(depth_frames)]
        )
        for t_s, stream, i in events:
            if stream == 0:
                rgb = color_frames[i][1]
                header = _header(ts, t_s, "camera_color_optical_frame")
                if compressed:
                    _, jpg = cv2.imencode(
                        ".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 95]
                    )
                    msg = T["sensor_msgs/msg/CompressedImage"](
                        header=header, format="rgb8; jpeg compressed bgr8", data=jpg.ravel()
                    )
                    write(
                        f"{namespace}/color/image_raw/compressed", "sensor_msgs/msg/CompressedImage", t_s, msg
                    )
                else:
                    msg = T["sensor_msgs/msg/Image"](
                        header=header,
                        height=rgb.shape[0],
                        width=rgb.shape[1],
                        encoding="rgb8",
                        is_bigendian=0,
                        step=3 * rgb.shape[1],
                        data=rgb.ravel(),
                    )
                    write(f"{namespace}/color/image_raw", "sensor_msgs/msg/Image", t_s, msg)
            else:
                codes = depth_frames[i][1]
                header = _header(ts, t_s, d_frame)
                if compressed:
                    _, png = cv2.imencode(".png", codes)
                    data = np.concatenate([np.zeros(12, np.uint8), png.ravel()])  # ConfigHeader, then the PNG
                    msg = T["sensor_msgs/msg/CompressedImage"](
                        header=header, format="16UC1; compressedDepth png", data=data
                    )
                    write(
                        f"{depth_ns}/{depth_image}/compressedDepth",
                        "sensor_msgs/msg/CompressedImage",
                        t_s,
                        msg,
                    )
                else:
                    msg = T["sensor_msgs/msg/Image"](
                        header=header,
                        height=codes.shape[0],
                        width=codes.shape[1],
                        encoding="16UC1",
                        is_bigendian=0,
                        step=2 * codes.shape[1],
                        data=codes.astype("<u2").view(np.uint8).ravel(),
                    )
                    write(f"{depth_ns}/{depth_image}", "sensor_msgs/msg/Image", t_s, msg)
    return path


def _tf_static(ts, d2c: RigidTransform):
    """realsense-ros's static frames: camera_link → camera_depth_frame / camera_color_frame → optical.
    The optical frames are rotated from the body frames (z forward); depth body = camera_link."""
    T = ts.types
    body_to_optical = np.array(
        [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]
    )  # columns: optical axes in body
    # camera_color_optical in camera_link: p_link = B p_depth_opt, p_color_opt = R p_depth_opt + t
    # → p_link = B (R^T (p_color_opt − t)) = (B R^T) p_color_opt − B R^T t.
    R_link_color_opt = body_to_optical @ d2c.R.T
    t_link_color_opt = -R_link_color_opt @ d2c.t_m
    edges = (
        ("camera_link", "camera_depth_frame", np.eye(3), np.zeros(3)),
        ("camera_depth_frame", "camera_depth_optical_frame", body_to_optical, np.zeros(3)),
        ("camera_link", "camera_color_frame", np.eye(3), t_link_color_opt),
        ("camera_color_frame", "camera_color_optical_frame", R_link_color_opt, np.zeros(3)),
    )
    transforms = []
    for parent, child, R, t in edges:
        x, y, z, w = quaternion_xyzw(R)
        transforms.append(
            T["geometry_msgs/msg/TransformStamped"](
                header=_header(ts, 0.0, parent),
                child_frame_id=child,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=float(t[0]), y=float(t[1]), z=float(t[2])),
                    rotation=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
                ),
            )
        )
    return T["tf2_msgs/msg/TFMessage"](transforms=transforms)


def write_frame_folder(
    path: Path,
    color: Intrinsics,
    color_frames: list[tuple[str, np.ndarray]],
    depth_frames: list[tuple[str, np.ndarray]],
    camera: dict | None = None,
    suffix: str = ".png",
    as_json: bool = False,
) -> Path:
    """``path``/camera.yaml (or .json), color/<name><suffix> (RGB) and depth/<name>.png (uint16)."""
    (path / "color").mkdir(parents=True)
    (path / "depth").mkdir()
    for name, rgb in color_frames:
        cv2.imwrite(str(path / "color" / f"{name}{suffix}"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    for name, codes in depth_frames:
        cv2.imwrite(str(path / "depth" / f"{name}.png"), codes)
    info = {"color": {k: getattr(color, k) for k in ("width", "height", "fx", "fy", "cx", "cy", "model")}}
    info["color"]["coeffs"] = list(color.coeffs)
    info.update(camera or {})
    if as_json:
        (path / "camera.json").write_text(json.dumps(info))
    else:
        (path / "camera.yaml").write_text(yaml.safe_dump(info))
    return path
