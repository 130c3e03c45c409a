"""Pass 1 (observe): parallel detection keeps timeline order and matches a single detector."""

from __future__ import annotations

import dataclasses

import numpy as np

from lerobot_handshadow.convert.depth.deproject import DeprojectConfig, deproject_landmarks, sample_depth
from lerobot_handshadow.convert.hands.replay_detector import ReplayDetector, load_detections, save_detections
from lerobot_handshadow.convert.hands.tracking import HandSelectionConfig, HandSelector
from lerobot_handshadow.convert.lift import LiftConfig, LiftStatus
from lerobot_handshadow.convert.lift.bones import bone_sample_pixels
from lerobot_handshadow.convert.lift.hands import bone_depths
from lerobot_handshadow.convert.observe import ObserveConfig, observe_hand
from lerobot_handshadow.convert.recording.bag_reader import open_recording


def _observe(converted_dataset, workers: int, align_batch_frames: int = 8, on_frame=None, lift=None):
    config = ObserveConfig(
        detect_workers=workers, chunk_frames=7, warmup_frames=2, align_batch_frames=align_batch_frames
    )
    detectors = [ReplayDetector(converted_dataset.landmarks) for _ in range(workers)]
    with open_recording(converted_dataset.bag) as recording:
        return observe_hand(
            recording,
            detectors,
            HandSelector(HandSelectionConfig()),
            DeprojectConfig(),
            converted_dataset.fps,
            progress=False,
            config=config,
            on_frame=on_frame,
            lift=lift,
        )


def test_parallel_detectors_give_the_sequential_result_in_order(converted_dataset) -> None:
    one, three = _observe(converted_dataset, 1), _observe(converted_dataset, 3)
    np.testing.assert_array_equal(three.t_s, one.t_s)
    # a replay file does not track, so every chunk's track agrees with the one before and takes over
    assert one.chunks is None and three.chunks is not None
    assert three.chunks.handoffs == three.chunks.chunks - 1 > 0 and three.chunks.continued == 0
    assert np.all(np.diff(three.t_s) > 0)
    np.testing.assert_array_equal(three.detected, one.detected)
    np.testing.assert_allclose(three.p_cam_m, one.p_cam_m, equal_nan=True)
    # the two frames without a hand in the replay file are missing, the rest deprojected
    assert not one.detected[20] and not one.detected[21] and one.hand_accepted[one.detected].all()
    truth = converted_dataset.truth
    error_mm = np.linalg.norm(one.p_cam_m[one.detected] - truth.p_cam_m[one.detected], axis=-1) * 1e3
    assert np.nanmedian(error_mm) < 15.0  # depth of the visible surface, not the joint centre


def test_window_alignment_deprojects_like_the_full_frame(converted_dataset) -> None:
    """Pass 1 aligns depth only in the landmark windows; the 3-D landmarks equal a full-frame run's
    (the paper's deprojection, which reads exactly those windows)."""
    obs = _observe(converted_dataset, 1, lift=LiftConfig(method="depth"))
    with open_recording(converted_dataset.bag) as recording:
        aligner, intr = recording.aligner, recording.color_intrinsics
        checked = 0
        for frame in recording.iter_frames(fps=converted_dataset.fps, with_depth=True, align=False):
            k = frame.index
            if not obs.detected[k] or k % 5:
                continue
            full = deproject_landmarks(obs.uv_px[k], aligner.align(frame.depth_raw), intr, DeprojectConfig())
            np.testing.assert_array_equal(obs.p_cam_m[k], full.p_cam_m)
            assert obs.hand_accepted[k] == full.accepted
            checked += 1
    assert checked >= 10


def test_frames_aligned_in_batches_give_the_frame_by_frame_result_and_callbacks_in_order(
    converted_dataset,
) -> None:
    """Batches of 5 (not dividing the frame count, one batch holding the frames without a hand)
    give what one frame at a time gives, and ``on_frame`` sees every frame once, in order."""
    calls: list[tuple[int, bool]] = []
    one = _observe(converted_dataset, 1, align_batch_frames=1)
    five = _observe(converted_dataset, 1, align_batch_frames=5, on_frame=lambda k, ok: calls.append((k, ok)))
    assert len(one.t_s) % 5 != 0
    for name in ("t_s", "uv_px", "detected", "p_cam_m", "landmark_valid", "hand_accepted"):
        np.testing.assert_array_equal(getattr(five, name), getattr(one, name), err_msg=name)
    assert calls == [(k, bool(ok)) for k, ok in enumerate(one.hand_accepted)]


def _with_world_landmarks(converted_dataset, path, turned: bool = True):
    """The fixture's replay file with each hand's true shape, centred and turned 0.4 rad, as its
    metric hand (``turned=False``: without a metric hand, as a detector that gives none)."""
    t_s, frames = load_detections(converted_dataset.landmarks)
    truth = converted_dataset.truth
    c, s = np.cos(0.4), np.sin(0.4)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    out = []
    for k, hands in enumerate(frames):
        shape = (truth.p_cam_m[k] - truth.p_cam_m[k].mean(axis=0)) @ turn.T if turned else None
        out.append([dataclasses.replace(h, p_world_m=shape) for h in hands])
    return save_detections(path, t_s, out)


def _observe_with(bag, landmarks, fps, lift):
    with open_recording(bag) as recording:
        return observe_hand(recording, ReplayDetector(landmarks), HandSelector(HandSelectionConfig()),
                            DeprojectConfig(), fps, progress=False, lift=lift)


def test_lift_depth_is_the_paper_path_whatever_the_detector_gives(converted_dataset, tmp_path) -> None:
    """``lift.method: depth`` ignores the metric hand: bit for bit the per-landmark deprojection of
    a landmark file without one (which the default ``fit`` also falls back to)."""
    world = _with_world_landmarks(converted_dataset, tmp_path / "world.npz")
    shapeless = _with_world_landmarks(converted_dataset, tmp_path / "shapeless.npz", turned=False)
    bag, fps = converted_dataset.bag, converted_dataset.fps
    depth = _observe_with(bag, world, fps, LiftConfig(method="depth"))
    plain = _observe_with(bag, shapeless, fps, LiftConfig(method="depth"))
    fallback = _observe_with(bag, shapeless, fps, LiftConfig())
    for name in ("p_cam_m", "landmark_valid", "hand_accepted", "uv_px", "detected"):
        np.testing.assert_array_equal(getattr(depth, name), getattr(plain, name), err_msg=name)
        np.testing.assert_array_equal(getattr(fallback, name), getattr(plain, name), err_msg=name)
    assert (fallback.lift_status[fallback.detected] == LiftStatus.NO_SHAPE).all()
    assert (depth.lift_status[depth.detected] == LiftStatus.OK).all()


def test_lift_fit_in_pass_one_places_the_shape_on_the_depth(converted_dataset, tmp_path) -> None:
    """The fixture's depth is the skin over each landmark (its centre depth less the default skin
    depth of the true pose) on a disc, so the default fit must reproduce the truth closely: measured median
    0.31 mm (bound 2 mm), 99.4 % of landmarks consistent, every detected frame accepted, the frames
    without a hand NO_HAND."""
    world = _with_world_landmarks(converted_dataset, tmp_path / "world.json")
    obs = _observe_with(converted_dataset.bag, world, converted_dataset.fps, LiftConfig())
    det = obs.detected
    assert obs.hand_accepted[det].all() and (obs.lift_status[det] == LiftStatus.OK).all()
    assert (obs.lift_status[~det] == LiftStatus.NO_HAND).all() and not obs.any_detection[~det].any()
    error_mm = np.linalg.norm(obs.p_cam_m[det] - converted_dataset.truth.p_cam_m[det], axis=-1) * 1e3
    print(f"median {np.median(error_mm):.2f} mm, consistent {obs.lift_consistent[det].mean():.1%}")
    assert np.median(error_mm) < 2.0
    assert obs.lift_consistent[det].mean() > 0.9 and obs.landmark_valid[det].all()


def test_bone_samples_read_the_full_frame_s_depth(converted_dataset) -> None:
    """``lift.bone_samples: 3``: pass 1's and the live mode's bone depths (``bone_depths``, aligned at
    the sample pixels only, several frames per call) equal the full-frame alignment's depth there."""
    lift, one_px = LiftConfig(bone_samples=3), DeprojectConfig(window_px=1)
    with open_recording(converted_dataset.bag) as recording:
        aligner = recording.aligner
        frames = [f for f in recording.iter_frames(fps=converted_dataset.fps, with_depth=True, align=False)
                  if converted_dataset.trajectory.detected[f.index]][::5]
        uv = converted_dataset.trajectory.uv_px[[f.index for f in frames]]
        got = bone_depths(aligner, [f.depth_raw for f in frames], uv, DeprojectConfig(), lift)
        px = bone_sample_pixels(uv, 3)
        full = [aligner.align(f.depth_raw) for f in frames]
        expected = np.stack([sample_depth(px[i], depth, one_px) for i, depth in enumerate(full)])
    assert len(frames) >= 10 and got.shape == expected.shape
    np.testing.assert_array_equal(got, expected)
    assert np.isfinite(got).all()  # the fixture's table lies behind every sample
