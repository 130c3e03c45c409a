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
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from lerobot_handshadow.camera.model import CameraModel, save_camera_model
from lerobot_handshadow.convert import quality
from lerobot_handshadow.convert.actions import retarget
from lerobot_handshadow.convert.camera_pose.extrinsics import camera_to_base
from lerobot_handshadow.convert.camera_pose.track import observe_camera_poses
from lerobot_handshadow.convert.config import ConvertConfig, dump_config
from lerobot_handshadow.convert.dataset.dataset_root import atomic_dataset_root, check_root, validate_repo_id
from lerobot_handshadow.convert.dataset.dataset_writer import HANDSHADOW_META
from lerobot_handshadow.convert.dataset.episode_writer import EpisodeWriter
from lerobot_handshadow.convert.dataset.spec import DatasetSpec
from lerobot_handshadow.convert.errors import (
    ConversionError,
    DatasetWriteError,
    NoEpisodeError,
    held_interrupts,
)
from lerobot_handshadow.convert.hands.detector import HandDetector
from lerobot_handshadow.convert.hands.mediapipe_detector import MediaPipeHandDetector
from lerobot_handshadow.convert.hands.tracking import HandSelector
from lerobot_handshadow.convert.observe import observe_hand
from lerobot_handshadow.convert.reattach import EPISODES_FILE, episode_records
from lerobot_handshadow.convert.recording.bag_reader import RecordingError
from lerobot_handshadow.convert.recording.base import Recording
from lerobot_handshadow.convert.recording.sources import open_recording
from lerobot_handshadow.convert.recording.timeline import rate_disagrees
from lerobot_handshadow.convert.retarget.camera_motion import CameraPoseTrack, filter_camera_poses
from lerobot_handshadow.convert.retarget.trajectory import Trajectory
from lerobot_handshadow.robot.kinematics import SerialChain, load_chain
from lerobot_handshadow.robot.so101 import BUILTIN_URDF, ActionUnits
from lerobot_handshadow.types import RigidTransform

__all__ = ["ConversionError", "ConversionResult", "convert_recordings", "retarget_recording"]

logger = logging.getLogger(__name__)

OnError = Literal["fail", "skip"]
"""What a recording that cannot be converted does to the run: fail it, or be left out and reported."""


@dataclass
class ConversionResult:
    root: Path
    reports: list[quality.EpisodeQuality]
    skipped: list[quality.SkippedRecording] = field(default_factory=list)
    """Recordings left out with ``on_error="skip"``, each with its error."""


def camera_poses(
    recording: Recording, config: ConvertConfig, fps: float, progress: bool = True
) -> RigidTransform | CameraPoseTrack:
    """The camera's pose for ``retarget``: the configured fixed pose, or (``camera.mode: marker``) the
    board's per-frame poses, bridged and filtered (a second decoding pass over the recording)."""
    if config.camera.mode == "fixed":
        return camera_to_base(config.camera)
    observations = observe_camera_poses(recording, config.camera.marker, fps, progress)
    return filter_camera_poses(observations, config.gaps.bridging, config.camera_motion)


def retarget_recording(
    recording: Recording,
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
    detectors: list[HandDetector] = [] if detector is None else [detector]
    try:
        if detector is None:
            with held_interrupts():  # a stop signal inside MediaPipe's start can crash it: after
                for _ in range(observe.detect_workers):
                    detectors.append(MediaPipeHandDetector(config.detector))
        obs = observe_hand(
            recording, detectors, HandSelector(config.selection), config.deproject, fps, progress, observe,
            on_frame, config.lift,
        )
    finally:
        if detector is None:
            with held_interrupts():
                for own in detectors:
                    own.close()
    if not obs.detected.any():
        raise ConversionError(f"{recording.path}: no hand was detected in any of its {len(obs.t_s)} frames")
    traj = retarget(obs, config, chain, camera_poses(recording, config, fps, progress), fps)
    if not traj.target_valid.any():
        raise ConversionError(
            f"{recording.path}: a hand was detected in {int(obs.detected.sum())} frames but none gave a "
            "valid gripper target (no depth at the hand, or every target outside the workspace)"
        )
    return traj


def _convert_episode(
    writer: EpisodeWriter,
    recording: Recording,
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
    recordings: list[Recording],
    names: list[str],
    trajectories: list[Trajectory],
    reports: list[quality.EpisodeQuality],
    config: ConvertConfig,
    fps: float,
    skipped: list[quality.SkippedRecording],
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
    quality.save_skipped(skipped, meta / "skipped.json")
    episodes = episode_records(names, [t.action[t.keep] for t in trajectories])
    (meta / EPISODES_FILE).write_text(json.dumps(episodes, indent=2))
    if config.camera.mode == "fixed":
        pose = camera_to_base(config.camera)
    else:  # a moving camera: its mean pose in the first episode (each frame's: the episode npz)
        first = trajectories[0]
        pose = CameraPoseTrack(first.T_base_cam, first.camera_pose_valid, np.zeros_like(first.keep)).mean()
    camera = CameraModel(recordings[0].color_intrinsics, pose)
    save_camera_model(meta / "camera.json", camera)
    (meta / "config.yaml").write_text(dump_config(config))
    (meta / "recordings.txt").write_text("".join(f"{name}\n" for name in names))


def _warn_if_rate_disagrees(recording: Recording, fps: float) -> None:
    """One warning when a recording's frame times disagree with the rate its stream declares."""
    measured = recording.measured_color_fps
    if measured is None or not rate_disagrees(recording.color_fps, measured):
        return
    slots = math.floor(recording.duration_s * fps + 0.5) + 1  # a slot ≤ ½ period past the last frame
    kept = min(recording.n_color_frames, slots)
    logger.warning(
        "%s: the colour stream declares %g fps but its frame times are %.1f ms apart (%.3g fps); "
        "the %g fps timeline keeps about %d of its %d frames (pass --fps %d to keep every frame)",
        recording.path,
        recording.color_fps,
        1e3 / measured,
        measured,
        fps,
        kept,
        recording.n_color_frames,
        round(measured),
    )


def convert_recordings(
    bags: list[Path],
    repo_id: str,
    root: Path,
    config: ConvertConfig,
    overwrite: bool = False,
    push_to_hub: bool = False,
    detector: HandDetector | None = None,
    progress: bool = True,
    on_error: OnError = "fail",
    inputs: Sequence[Path] = (),
    recording_names: list[str] | None = None,
) -> ConversionResult:
    """Convert ``bags`` (one episode each) into a LeRobotDataset at ``root``.

    Nothing is left at ``root`` unless every recording converts (``on_error="fail"``) or at least
    one does (``"skip"``: a recording that cannot be read or gives no episode is left out, with its
    error in the report). An existing dataset there is replaced only with ``overwrite``, only if it
    is a LeRobot dataset holding none of the inputs (``bags`` and the other input files ``inputs``,
    e.g. landmarks), and only once the new one is complete
    (:mod:`~lerobot_handshadow.convert.dataset.dataset_root`). ``recording_names`` is how
    ``meta/handshadow/`` names each recording (default: its absolute path).
    """
    if not bags:
        raise ValueError("no recordings given")
    names = recording_names or [str(Path(path).resolve()) for path in bags]
    if len(names) != len(bags):
        raise ValueError(f"recording_names has {len(names)} names for {len(bags)} recordings")
    validate_repo_id(repo_id)
    inputs = [*bags, *inputs]
    root = check_root(root, overwrite, inputs)  # fail before any work
    skipped: list[quality.SkippedRecording] = []
    name_of = _open_all(bags, names, config, on_error, skipped)  # validates every bag before any work
    recordings = list(name_of)
    try:
        fps = config.fps or recordings[0].color_fps
        if round(fps) != fps:
            raise ValueError(f"LeRobot datasets need an integer fps, got {fps}; pass --fps")
        for recording in recordings:
            _warn_if_rate_disagrees(recording, fps)
        fastest = max(recordings, key=_frame_rate)
        if fps > _frame_rate(fastest) * (1 + 1e-6):
            raise ValueError(
                f"--fps {fps:g} is above the {_frame_rate(fastest):g} fps of {fastest.path}'s colour "
                "frames: every extra frame would be a duplicate; give at most that rate"
            )
        config.check_rate(fps)
        sizes = {(r.color_intrinsics.width, r.color_intrinsics.height) for r in recordings}
        if len(sizes) != 1:
            raise ValueError(
                f"all recordings of one dataset need the same colour resolution, got {sorted(sizes)}"
            )
        width, height = sizes.pop()
        with atomic_dataset_root(root, overwrite, inputs) as work:
            staging = work.dataset
            spec = DatasetSpec(
                repo_id, staging, work.scratch, int(fps), height, width, config.output, config.task,
                config.urdf, config.recording,
            )
            writer: EpisodeWriter | None = None
            trajectories: list[Trajectory] = []
            try:
                # First: its imports take seconds, on the other core. Held: a writer given its
                # dataset is one this run closes.
                with held_interrupts():
                    writer = EpisodeWriter(spec, progress)
                chain = load_chain(config.urdf or BUILTIN_URDF)
                converted: list[Recording] = []
                for recording in recordings:
                    try:
                        trajectories.append(
                            _convert_episode(writer, recording, config, fps, chain, detector, progress)
                        )
                        converted.append(recording)
                    except (RecordingError, ConversionError) as err:
                        _skip_or_raise(recording.path, err, on_error, skipped)
                if not converted:
                    raise NoEpisodeError(_none_converted(skipped), skipped)
                reports = [
                    quality.evaluate_episode(t, r.path.name, fps, chain)
                    for t, r in zip(trajectories, converted, strict=True)
                ]
                writer.wait_created()  # then our files go in while it encodes
                converted_names = [name_of[r] for r in converted]
                _write_metadata(
                    staging, converted, converted_names, trajectories, reports, config, fps, skipped
                )
            except BaseException:
                if writer is not None:
                    writer.close(failed=True)
                raise
            writer.close()
    finally:
        for recording in recordings:
            recording.close()
    if push_to_hub:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        LeRobotDataset(repo_id, root=root).push_to_hub()
    return ConversionResult(root=root, reports=reports, skipped=skipped)


def _frame_rate(recording: Recording) -> float:
    """The colour stream's rate: the declared one, or the frame times' if they are faster."""
    return max(recording.color_fps, recording.measured_color_fps or 0.0)


def _open_all(
    bags: list[Path],
    names: list[str],
    config: ConvertConfig,
    on_error: OnError,
    skipped: list[quality.SkippedRecording],
) -> dict[Recording, str]:
    """Open (and so validate) every recording, each with its name in our metadata; with ``"skip"``
    the unreadable ones are reported."""
    recordings: dict[Recording, str] = {}
    try:
        for path, name in zip(bags, names, strict=True):
            try:
                recordings[open_recording(path, config.recording)] = name
            except RecordingError as err:
                _skip_or_raise(path, err, on_error, skipped)
    except BaseException:
        for recording in recordings:
            recording.close()
        raise
    if not recordings:
        raise NoEpisodeError(_none_converted(skipped), skipped)
    return recordings


def _skip_or_raise(
    path: Path, err: Exception, on_error: OnError, skipped: list[quality.SkippedRecording]
) -> None:
    """Record ``err`` of recording ``path`` as skipped, or re-raise it (and any writer failure)."""
    if on_error == "fail" or isinstance(err, DatasetWriteError):
        raise err
    logger.warning("skipping %s: %s", path, err)
    skipped.append(quality.SkippedRecording(str(path), str(err)))


def _none_converted(skipped: list[quality.SkippedRecording]) -> str:
    reasons = "; ".join(f"{Path(s.recording).name}: {s.error}" for s in skipped)
    return f"none of the {len(skipped)} recordings gave an episode ({reasons})"
