"""Recordings → one LeRobotDataset, one episode per recording, written atomically.

Two streaming passes per recording: pass 1 detects and deprojects the hand (``observe``); the
offline retargeting (``retarget``) turns the whole track into actions (zero-lag smoothing needs
the future); pass 2 decodes the colour frames again and writes them with their actions.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lerobot.configs.video import RGBEncoderConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from tqdm import tqdm

from lerobot_handshadow.convert import quality
from lerobot_handshadow.convert.bag_reader import RealSenseRecording, open_recording
from lerobot_handshadow.convert.config import ConvertConfig, dump_config
from lerobot_handshadow.convert.dataset_writer import (
    HANDSHADOW_META,
    ROBOT_TYPE,
    SimView,
    atomic_dataset_root,
    check_root,
    dataset_features,
    frame_dict,
)
from lerobot_handshadow.convert.extrinsics import camera_to_base
from lerobot_handshadow.convert.hands.detector import HandDetector
from lerobot_handshadow.convert.hands.mediapipe_detector import MediaPipeHandDetector
from lerobot_handshadow.convert.hands.tracking import HandSelector
from lerobot_handshadow.convert.observe import observe_hand
from lerobot_handshadow.convert.prefetch import prefetch
from lerobot_handshadow.convert.retarget import retarget
from lerobot_handshadow.convert.trajectory import Trajectory
from lerobot_handshadow.preview.panels import CameraModel
from lerobot_handshadow.preview.sources import save_camera_model
from lerobot_handshadow.robot.kinematics import SerialChain, load_chain
from lerobot_handshadow.robot.so101 import BUILTIN_URDF

logger = logging.getLogger(__name__)


class ConversionError(RuntimeError):
    """A recording cannot be turned into an episode (no hand, no valid target, ...)."""


@dataclass
class ConversionResult:
    root: Path
    reports: list[quality.EpisodeQuality]


def retarget_recording(
    recording: RealSenseRecording,
    config: ConvertConfig,
    fps: float,
    chain: SerialChain,
    detector: HandDetector | None = None,
    progress: bool = True,
) -> Trajectory:
    """Pass 1 + offline retargeting of one recording (no dataset involved).

    Without ``detector``, ``config.observe.detect_workers`` MediaPipe detectors run in parallel.
    """
    observe = config.observe
    if detector is not None:
        detectors = [detector]
    else:
        detectors = [MediaPipeHandDetector(config.detector) for _ in range(observe.detect_workers)]
    try:
        obs = observe_hand(
            recording, detectors, HandSelector(config.selection), config.deproject, fps, progress, observe
        )
    finally:
        if detector is None:
            for own in detectors:
                own.close()
    if not obs.detected.any():
        raise ConversionError(f"{recording.path}: no hand was detected in any of its {len(obs.t_s)} frames")
    traj = retarget(obs, config, chain, camera_to_base(config.camera), fps)
    if not traj.keep.any():
        raise ConversionError(
            f"{recording.path}: a hand was detected in {int(obs.detected.sum())} frames but none gave a "
            "valid gripper target (no depth at the hand, or every target outside the workspace)"
        )
    return traj


def _write_episode(
    dataset: LeRobotDataset,
    recording: RealSenseRecording,
    traj: Trajectory,
    fps: float,
    config: ConvertConfig,
    progress: bool,
) -> None:
    """Pass 2: decode the kept frames again and add them with their actions."""
    state = np.vstack([traj.action[traj.keep][:1], traj.action[traj.keep][:-1]])
    kept = np.flatnonzero(traj.keep)
    want_depth = config.output.depth_video
    frames = prefetch(recording.iter_frames(fps=fps, with_depth=want_depth, align=want_depth))
    sim = SimView(config.output, config.urdf) if config.output.sim_view else None
    row = 0
    try:
        for frame in tqdm(
            frames,
            total=traj.n_frames,
            desc=f"write {recording.path.name}",
            unit="frame",
            disable=not progress,
        ):
            if row < len(kept) and frame.index == kept[row]:
                k = frame.index
                sim_rgb = sim.render(traj.q_rad[k], float(traj.gripper_rad[k])) if sim else None
                dataset.add_frame(
                    frame_dict(
                        traj.action[k],
                        state[row],
                        frame.color_rgb,
                        frame.depth_m,
                        config.task,
                        config.output,
                        sim_rgb,
                    )
                )
                row += 1
    finally:
        if sim:
            sim.close()
    if row != len(kept):
        raise ConversionError(f"{recording.path}: second pass gave {row} of {len(kept)} frames")
    dataset.save_episode()


def convert_recordings(
    bags: list[Path],
    repo_id: str,
    root: Path,
    config: ConvertConfig,
    overwrite: bool = False,
    push_to_hub: bool = False,
    detector: HandDetector | None = None,
    progress: bool = True,
) -> ConversionResult:
    """Convert ``bags`` (one episode each) into a LeRobotDataset at ``root``.

    Nothing is left at ``root`` unless every recording converts; an existing dataset there is
    replaced only with ``overwrite`` and only once the new one is complete.
    """
    if not bags:
        raise ValueError("no recordings given")
    check_root(root, overwrite)  # fail before any work
    chain = load_chain(config.urdf or BUILTIN_URDF)
    recordings = [open_recording(path) for path in bags]  # validates every bag before any work
    try:
        fps = config.fps or recordings[0].color_fps
        if round(fps) != fps:
            raise ValueError(f"LeRobot datasets need an integer fps, got {fps}; pass --fps")
        sizes = {(r.color_intrinsics.width, r.color_intrinsics.height) for r in recordings}
        if len(sizes) != 1:
            raise ValueError(
                f"all recordings of one dataset need the same colour resolution, got {sorted(sizes)}"
            )
        width, height = sizes.pop()
        trajectories = [retarget_recording(r, config, fps, chain, detector, progress) for r in recordings]
        reports = [
            quality.evaluate_episode(t, r.path.name, fps, chain)
            for t, r in zip(trajectories, recordings, strict=True)
        ]
        with atomic_dataset_root(root, overwrite) as staging:
            dataset = LeRobotDataset.create(
                repo_id,
                fps=int(fps),
                features=dataset_features(height, width, config.output),
                root=staging,
                robot_type=ROBOT_TYPE,
                use_videos=True,
                video_backend="pyav",  # decoding backend; skips LeRobot's noisy torchcodec probe
                rgb_encoder=RGBEncoderConfig(vcodec=config.output.vcodec),
                streaming_encoding=config.output.streaming_encoding,
            )
            try:
                for recording, traj in zip(recordings, trajectories, strict=True):
                    _write_episode(dataset, recording, traj, fps, config, progress)
            finally:
                dataset.finalize()
            meta = staging / HANDSHADOW_META
            meta.mkdir(parents=True, exist_ok=True)
            for index, traj in enumerate(trajectories):
                traj.save(meta / f"episode_{index:06d}.npz")
                quality.plot_episode(traj, fps, meta / f"episode_{index:06d}.png")
            quality.save_reports(reports, meta / "quality.json")
            camera = CameraModel(recordings[0].color_intrinsics, camera_to_base(config.camera))
            save_camera_model(meta / "camera.json", camera)
            (meta / "config.yaml").write_text(dump_config(config))
            (meta / "recordings.txt").write_text("\n".join(str(r.path.resolve()) for r in recordings) + "\n")
    finally:
        for recording in recordings:
            recording.close()
    if push_to_hub:
        LeRobotDataset(repo_id, root=root).push_to_hub()
    return ConversionResult(root=root, reports=reports)
