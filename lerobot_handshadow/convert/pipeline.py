"""Recordings → one LeRobotDataset, one episode per recording, written atomically.

Per recording, pass 1 detects and deprojects the hand (``observe``) in this process while the
:class:`EpisodeWriter` process decodes the same recording again and encodes the frames that will
be in the episode (``frame_gate``). The offline retargeting
(``retarget``; zero-lag smoothing needs the whole track) then gives the actions, and the writer
saves the episode with them while pass 1 of the next recording starts.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_handshadow.camera.model import CameraModel, save_camera_model
from lerobot_handshadow.convert import quality
from lerobot_handshadow.convert.actions import retarget
from lerobot_handshadow.convert.camera_pose.extrinsics import camera_to_base
from lerobot_handshadow.convert.config import ConvertConfig, dump_config
from lerobot_handshadow.convert.dataset.dataset_writer import (
    HANDSHADOW_META,
    atomic_dataset_root,
    check_root,
    scratch_folder,
)
from lerobot_handshadow.convert.dataset.episode_writer import EpisodeWriter
from lerobot_handshadow.convert.dataset.spec import DatasetSpec
from lerobot_handshadow.convert.errors import ConversionError
from lerobot_handshadow.convert.hands.detector import HandDetector
from lerobot_handshadow.convert.hands.mediapipe_detector import MediaPipeHandDetector
from lerobot_handshadow.convert.hands.tracking import HandSelector
from lerobot_handshadow.convert.observe import observe_hand
from lerobot_handshadow.convert.reattach import EPISODES_FILE, episode_records
from lerobot_handshadow.convert.recording.bag_reader import RealSenseRecording, open_recording
from lerobot_handshadow.convert.retarget.trajectory import Trajectory
from lerobot_handshadow.robot.kinematics import SerialChain, load_chain
from lerobot_handshadow.robot.so101 import BUILTIN_URDF, ActionUnits

__all__ = ["ConversionError", "ConversionResult", "convert_recordings", "retarget_recording"]

logger = logging.getLogger(__name__)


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
    on_frame: Callable[[int, bool], None] | None = None,
) -> Trajectory:
    """Pass 1 + offline retargeting of one recording (no dataset involved).

    Without ``detector``, ``config.observe.detect_workers`` MediaPipe detectors run in parallel.
    ``on_frame(index, hand_accepted)`` is called after pass 1 has processed each timeline frame.
    """
    observe = config.observe
    if detector is not None:
        detectors = [detector]
    else:
        detectors = [MediaPipeHandDetector(config.detector) for _ in range(observe.detect_workers)]
    try:
        obs = observe_hand(
            recording, detectors, HandSelector(config.selection), config.deproject, fps, progress, observe,
            on_frame,
        )
    finally:
        if detector is None:
            for own in detectors:
                own.close()
    if not obs.detected.any():
        raise ConversionError(f"{recording.path}: no hand was detected in any of its {len(obs.t_s)} frames")
    traj = retarget(obs, config, chain, camera_to_base(config.camera), fps)
    if not traj.target_valid.any():
        raise ConversionError(
            f"{recording.path}: a hand was detected in {int(obs.detected.sum())} frames but none gave a "
            "valid gripper target (no depth at the hand, or every target outside the workspace)"
        )
    return traj


def _convert_episode(
    writer: EpisodeWriter,
    recording: RealSenseRecording,
    config: ConvertConfig,
    fps: float,
    chain: SerialChain,
    detector: HandDetector | None,
    progress: bool,
) -> Trajectory:
    """One recording → one episode: pass 1 with the video streamed alongside, then the actions."""
    if config.output.sim_view:  # the simulated view needs the actions: write after retargeting
        trajectory = retarget_recording(recording, config, fps, chain, detector, progress)
        sim_q = (trajectory.q_rad, trajectory.gripper_rad)
        writer.stream(recording.path, fps, config.gaps.trim_ends, keep=trajectory.keep, sim_q=sim_q)
    else:
        writer.stream(recording.path, fps, config.gaps.trim_ends)

        def on_frame(index: int, accepted: bool) -> None:
            writer.check()
            if accepted:
                writer.observe(index)

        try:
            trajectory = retarget_recording(recording, config, fps, chain, detector, progress, on_frame)
        except BaseException:
            writer.abort()
            raise
        writer.finish()
    kept = np.flatnonzero(trajectory.keep)
    writer.save(trajectory.action[kept], kept)
    return trajectory


def _write_metadata(
    staging: Path,
    recordings: list[RealSenseRecording],
    names: list[str],
    trajectories: list[Trajectory],
    reports: list[quality.EpisodeQuality],
    config: ConvertConfig,
    fps: float,
) -> None:
    """Our files beside LeRobot's: per-episode trajectories and plots, quality, the episode list
    (:mod:`.reattach`), camera, config, recordings."""
    meta = staging / HANDSHADOW_META
    meta.mkdir(parents=True, exist_ok=True)
    for index, trajectory in enumerate(trajectories):
        trajectory.save(meta / f"episode_{index:06d}.npz")
        quality.plot_episode(
            trajectory, fps, meta / f"episode_{index:06d}.png", ActionUnits(config.output.units)
        )
    quality.save_reports(reports, meta / "quality.json")
    episodes = episode_records(names, [t.action[t.keep] for t in trajectories])
    (meta / EPISODES_FILE).write_text(json.dumps(episodes, indent=2))
    camera = CameraModel(recordings[0].color_intrinsics, camera_to_base(config.camera))
    save_camera_model(meta / "camera.json", camera)
    (meta / "config.yaml").write_text(dump_config(config))
    (meta / "recordings.txt").write_text("".join(f"{name}\n" for name in names))


def convert_recordings(
    bags: list[Path],
    repo_id: str,
    root: Path,
    config: ConvertConfig,
    overwrite: bool = False,
    push_to_hub: bool = False,
    detector: HandDetector | None = None,
    progress: bool = True,
    recording_names: list[str] | None = None,
) -> ConversionResult:
    """Convert ``bags`` (one episode each) into a LeRobotDataset at ``root``.

    Nothing is left at ``root`` unless every recording converts; an existing dataset there is
    replaced only with ``overwrite`` and only once the new one is complete. ``recording_names`` is
    how ``meta/handshadow/`` names each recording (default: its absolute path).
    """
    if not bags:
        raise ValueError("no recordings given")
    names = recording_names or [str(path.resolve()) for path in bags]
    if len(names) != len(bags):
        raise ValueError(f"recording_names has {len(names)} names for {len(bags)} recordings")
    check_root(root, overwrite)  # fail before any work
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
        with atomic_dataset_root(root, overwrite) as staging, scratch_folder(staging) as scratch:
            spec = DatasetSpec(
                repo_id, staging, scratch, int(fps), height, width, config.output, config.task, config.urdf
            )
            writer = EpisodeWriter(spec, progress)  # first: its imports take seconds, on the other core
            trajectories: list[Trajectory] = []
            try:
                chain = load_chain(config.urdf or BUILTIN_URDF)
                for recording in recordings:
                    trajectories.append(
                        _convert_episode(writer, recording, config, fps, chain, detector, progress)
                    )
                reports = [
                    quality.evaluate_episode(t, r.path.name, fps, chain)
                    for t, r in zip(trajectories, recordings, strict=True)
                ]
                writer.wait_created()
                # while it encodes
                _write_metadata(staging, recordings, names, trajectories, reports, config, fps)
            except BaseException:
                writer.close(failed=True)
                raise
            writer.close()
    finally:
        for recording in recordings:
            recording.close()
    if push_to_hub:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        LeRobotDataset(repo_id, root=root).push_to_hub()
    return ConversionResult(root=root, reports=reports)
