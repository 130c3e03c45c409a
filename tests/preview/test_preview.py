"""The preview on a short synthetic episode whose ground truth is known.

The episode is a real LeRobotDataset (video decoded by LeRobot) with the converter's
``meta/handshadow`` files built from the simulated arm's own forward kinematics: the requested
gripper pose of every frame is the tool pose the commanded joints reach, the "hand" landmarks are
points around it, and the camera model is a look-at pose with pinhole intrinsics.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from replay_helpers import make_source_dataset, smooth_trajectory

from lerobot_handshadow.camera.model import CameraModel, load_camera_model, save_camera_model
from lerobot_handshadow.convert.camera_pose.extrinsics import look_at_transform
from lerobot_handshadow.preview.__main__ import main as preview_main
from lerobot_handshadow.preview.panels import PanelConfig, compose, depth_panel, draw_hand_panel
from lerobot_handshadow.preview.render import PreviewConfig, render_preview
from lerobot_handshadow.preview.sources import HANDSHADOW_META, DatasetSource
from lerobot_handshadow.robot.sim_config import SimCameraConfig
from lerobot_handshadow.robot.sim_scene import SimScene
from lerobot_handshadow.robot.so101 import joints_to_action
from lerobot_handshadow.types import Intrinsics

FPS = 30
N_FRAMES = 20
H, W = 96, 128
REPO_ID = "local/preview_episode"
CAMERA = CameraModel(
    Intrinsics(width=W, height=H, fx=110.0, fy=110.0, cx=64.0, cy=48.0),
    look_at_transform(np.array([0.30, -0.45, 0.40]), np.array([0.25, 0.0, 0.15]), np.array([0.0, 0.0, 1.0])),
)
SMALL = PreviewConfig(panels=PanelConfig(height_px=H), robot_camera=SimCameraConfig(width=W, height=H))


def _write_episode(root: Path, q_rad: np.ndarray, gripper_rad: np.ndarray, n_trimmed: int = 2) -> np.ndarray:
    """Dataset + meta/handshadow files; returns the trajectory's uv_px (``n_trimmed`` extra rows per end)."""
    make_source_dataset(
        root, fps=FPS, image_hw=(H, W), repo_id=REPO_ID, actions=[joints_to_action(q_rad, gripper_rad)]
    )
    with SimScene() as scene:
        poses = []
        for q, g in zip(q_rad, gripper_rad, strict=True):
            scene.reset(q, g)
            poses.append(scene.tool_pose())
    target = np.array(poses)
    ring = 0.03 * np.stack([np.cos(np.arange(21)), np.sin(np.arange(21)), np.zeros(21)], axis=1)
    p_base_m = target[:, None, :3, 3] + ring
    pad = lambda a: np.concatenate([np.repeat(a[:1], n_trimmed, 0), a, np.repeat(a[-1:], n_trimmed, 0)])  # noqa: E731
    p_base_m, target = pad(p_base_m), pad(target)
    uv_px = CAMERA.project(p_base_m.reshape(-1, 3)).reshape(-1, 21, 2)
    keep = np.ones(len(uv_px), dtype=bool)
    keep[:n_trimmed] = keep[len(keep) - n_trimmed :] = False
    valid = np.ones(len(uv_px), dtype=bool)
    valid[n_trimmed + 5] = False  # one frame without a target
    meta = root / HANDSHADOW_META
    meta.mkdir(parents=True)
    np.savez(
        meta / "episode_000000.npz",
        t_s=np.arange(len(keep)) / FPS,
        uv_px=uv_px,
        p_base_m=p_base_m,
        target_pose_base=target,
        target_valid=valid,
        keep=keep,
    )
    save_camera_model(meta / "camera.json", CAMERA)
    return uv_px


@pytest.fixture(scope="module")
def moving(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray]:
    root = tmp_path_factory.mktemp("moving") / "ds"
    return root, _write_episode(root, *smooth_trajectory(N_FRAMES, FPS))


def _read_mp4(path: Path) -> np.ndarray:
    capture = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame[..., ::-1])
    capture.release()
    return np.array(frames)


def test_dataset_source_aligns_overlays_with_kept_frames(moving: tuple[Path, np.ndarray]) -> None:
    root, uv_px = moving
    source = DatasetSource(REPO_ID, root, 0)
    frames = list(source)
    assert source.n_frames == len(frames) == N_FRAMES and source.fps == FPS
    np.testing.assert_allclose(np.array([f.uv_px for f in frames]), uv_px[2:-2])
    assert frames[5].target_pose_base is None and frames[6].target_pose_base is not None
    assert frames[0].color_rgb.shape == (H, W, 3) and frames[0].depth_m is None
    q0 = smooth_trajectory(N_FRAMES, FPS)[0][0]
    np.testing.assert_allclose(frames[0].q_rad, q0, atol=1e-5)  # float32 degrees in the dataset
    loaded = load_camera_model(root / HANDSHADOW_META / "camera.json")
    np.testing.assert_allclose(loaded.T_base_cam.matrix, CAMERA.T_base_cam.matrix)
    assert loaded.intrinsics == CAMERA.intrinsics


def test_preview_mp4_has_every_frame_and_the_robot_panel_follows_the_joints(
    moving: tuple[Path, np.ndarray], tmp_path: Path
) -> None:
    report = render_preview(
        DatasetSource(REPO_ID, moving[0], 0), tmp_path / "moving.mp4", SMALL, progress=False
    )
    assert report.n_frames == N_FRAMES
    assert report.frame_size_wh == (3 * W, H)
    video = _read_mp4(tmp_path / "moving.mp4")
    assert video.shape == (N_FRAMES, H, 3 * W, 3)
    # 240 Hz physics keeps up in real time: measured max 0.097° (arm), 0.132° (gripper) (issue 22)
    assert np.all(report.tracking_max_deg < 0.25), report.summary()

    still_root = tmp_path / "still"
    q, g = smooth_trajectory(N_FRAMES, FPS)
    _write_episode(still_root, np.repeat(q[:1], N_FRAMES, 0), np.repeat(g[:1], N_FRAMES))
    render_preview(DatasetSource(REPO_ID, still_root, 0), tmp_path / "still.mp4", SMALL, progress=False)
    still = _read_mp4(tmp_path / "still.mp4")

    def robot_change(frames: np.ndarray) -> float:
        """Fraction of robot-panel pixels (below the legend) that changed by > 40 levels, first → last."""
        robot = frames[:, int(0.4 * H) :, 2 * W :].astype(float)
        return float((np.abs(robot[-1] - robot[0]).max(axis=-1) > 40).mean())

    assert robot_change(video) > 0.01
    assert robot_change(still) < 0.002
    hand_moving, hand_still = video[:, :, :W].astype(float), still[:, :, :W].astype(float)
    assert np.abs(hand_moving[-1] - hand_still[-1]).mean() > 1.0  # overlays follow the target


def test_hand_panel_draws_landmarks_target_axes_and_gripper(moving: tuple[Path, np.ndarray]) -> None:
    frame = next(iter(DatasetSource(REPO_ID, moving[0], 0)))
    blank = np.zeros((H, W, 3), dtype=np.uint8)
    config = PanelConfig(height_px=H, landmark_radius_px=2, line_thickness_px=1)
    drawn = draw_hand_panel(blank, frame.uv_px, frame.target_pose_base, CAMERA, 0.5, config).astype(int)
    u, v = np.round(frame.uv_px[3]).astype(int)
    assert drawn[v, u, 0] > 200 and drawn[v, u, 1] < 120  # a red landmark dot
    origin = CAMERA.project(frame.target_pose_base[:3, 3][None])[0]
    x_tip = CAMERA.project(
        (frame.target_pose_base[:3, 3] + 0.6 * config.axis_length_m * frame.target_pose_base[:3, 0])[None]
    )[0]
    mid = np.round(0.5 * (origin + x_tip)).astype(int)
    patch = drawn[mid[1] - 1 : mid[1] + 2, mid[0] - 1 : mid[0] + 2]
    assert patch[..., 0].max() > 150  # the x axis (red) passes through the middle of its projection
    without_target = draw_hand_panel(blank, frame.uv_px, None, CAMERA, 0.5, config).astype(int)
    assert np.abs(drawn - without_target).sum() > 0


def test_depth_panel_and_compose() -> None:
    config = PanelConfig(depth_range_m=(0.2, 1.2))
    depth = np.zeros((60, 30), dtype=np.float32)
    depth[:, 10:20], depth[:, 20:] = 0.2, 1.2
    image = depth_panel(depth, depth.shape, config)
    assert np.all(image[50, :10] == 0)  # no data: black (below the label)
    near, far = image[50, 15].astype(int), image[50, 25].astype(int)
    assert near[2] > near[0] and far[0] > far[2]  # TURBO: near blue, far red
    assert depth_panel(None, (10, 30), config).shape == (10, 30, 3)
    assert compose([np.zeros((10, 30, 3), np.uint8), np.zeros((20, 20, 3), np.uint8)], 40).shape == (
        40,
        160,
        3,
    )


def test_cli_writes_mp4_and_rerun_and_reports_errors(moving: tuple[Path, np.ndarray], tmp_path: Path) -> None:
    pytest.importorskip("rerun")
    out = tmp_path / "cli" / "preview.mp4"
    args = [
        "--repo-id",
        REPO_ID,
        "--root",
        str(moving[0]),
        "--episode",
        "0",
        "--out",
        str(out),
        "--height",
        "96",
    ]
    assert preview_main([*args, "--rerun", "--still", str(tmp_path / "still.png"), "--no-progress"]) == 0
    video = _read_mp4(out)
    assert len(video) == N_FRAMES
    assert out.with_suffix(".rrd").stat().st_size > 10_000
    still = cv2.imread(str(tmp_path / "still.png"))[..., ::-1]
    assert still.shape == video[0].shape
    assert np.abs(still.astype(int) - video[N_FRAMES // 2]).mean() < 3.0  # the middle frame (mp4v-compressed)
    assert preview_main(["--repo-id", REPO_ID, "--root", str(tmp_path / "none"), "--out", str(out)]) == 1
    assert preview_main([*args[:4], "--episode", "3", "--out", str(out)]) == 1


def test_rerun_logger_writes_images_depth_hand_target_and_robot(tmp_path: Path) -> None:
    pytest.importorskip("rerun")
    from lerobot_handshadow.preview.rerun_log import RerunLogger

    rrd = tmp_path / "scene.rrd"
    logger = RerunLogger(rrd, CAMERA)
    with SimScene() as scene:
        for k in range(3):
            p_base_m = np.full((21, 3), 0.2) + 0.01 * k
            p_base_m[4] = np.nan  # a missing landmark
            depth_m = np.full((H, W), 0.6, dtype=np.float32)
            logger.log_frame(k, k / FPS, np.zeros((H, W, 3), np.uint8), depth_m, p_base_m, scene.tool_pose(),
                             scene.chain_points_m(), scene.tool_pose())
    logger.close()
    assert rrd.stat().st_size > 1000


def test_bag_without_a_hand_is_a_clear_error(
    sdk_bag: Path, hand_model_path: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """``--bag`` runs the converter's detection on the real SDK recording (an office, no hand)."""
    out = tmp_path / "bag.mp4"
    assert preview_main(["--bag", str(sdk_bag), "--out", str(out), "--no-progress"]) == 1
    assert "no hand was detected" in caplog.text
    assert not out.exists()
