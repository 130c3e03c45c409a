"""The quality report: why frames have no target, and the ground-truth-free lifting checks."""

from __future__ import annotations

import json

import numpy as np

from lerobot_handshadow.convert import quality
from lerobot_handshadow.convert.actions import frame_reasons
from lerobot_handshadow.convert.lift import LiftStatus
from lerobot_handshadow.convert.observe import HandObservations
from lerobot_handshadow.convert.retarget.trajectory import FRAME_REASONS
from lerobot_handshadow.robot.kinematics import load_chain


def _obs(any_detection, detected, status) -> HandObservations:
    n = len(detected)
    t = np.arange(n) / 30.0
    return HandObservations(
        t_s=t, t_color_s=t, t_depth_s=t, uv_px=np.zeros((n, 21, 2)), detected=np.array(detected, bool),
        p_cam_m=np.zeros((n, 21, 3)), landmark_valid=np.ones((n, 21), bool),
        hand_accepted=np.array(status) == LiftStatus.OK, any_detection=np.array(any_detection, bool),
        lift_status=np.array(status, dtype=np.int8),
    )


def test_every_frame_gets_the_first_reason_that_applies() -> None:
    S = LiftStatus
    obs = _obs(
        any_detection=[0, 1, 1, 1, 1, 1, 1, 1, 1],
        detected=[0, 0, 1, 1, 1, 1, 1, 1, 1],
        status=[S.NO_HAND, S.NO_HAND, S.NO_DEPTH, S.REJECTED, S.OK, S.OK, S.OK, S.OK, S.OK],
    )
    target = np.array([0, 0, 0, 0, 0, 0, 1, 1, 1], bool)
    degenerate = np.array([0, 0, 0, 0, 1, 0, 0, 0, 0], bool)
    floor = np.array([0, 0, 0, 0, 0, 0, 0, 1, 0], bool)
    reachable = np.array([1, 1, 1, 1, 1, 1, 1, 1, 0], bool)
    names = [FRAME_REASONS[k] for k in frame_reasons(obs, target, degenerate, floor, reachable)]
    assert names == ["no detection", "rejected by selection", "no depth at the hand", "lift fit rejected",
                     "degenerate frame", "landmarks missing", "target", "below the floor", "unreachable"]


def test_bone_length_cv_is_zero_for_a_rigid_hand_and_sees_a_stretched_bone() -> None:
    rng = np.random.default_rng(0)
    hand = rng.normal(scale=0.04, size=(21, 3))
    p = np.stack([hand + rng.normal(size=3) for _ in range(10)])
    ok = np.ones((10, 21), bool)
    np.testing.assert_allclose(quality.bone_length_cv(p, ok), 0.0, atol=1e-12)
    p[::2, 8] += 0.5 * (p[::2, 8] - p[::2, 7])  # index distal phalanx 1.5× every other frame
    cv = dict(zip(quality.BONE_NAMES, quality.bone_length_cv(p, ok), strict=True))
    assert cv["7-8"] > 0.15 and max(v for k, v in cv.items() if k != "7-8") < 1e-12
    ok[:, 8] = False
    assert np.isnan(dict(zip(quality.BONE_NAMES, quality.bone_length_cv(p, ok), strict=True))["7-8"])


def test_the_report_counts_frames_by_reason_in_table_json_and_plot(converted_dataset, tmp_path) -> None:
    """On the converted fixture (two frames without a hand, bridged): every frame counted once, the
    table, the JSON and the plot carry the reasons, and the lifting checks are finite."""
    traj = converted_dataset.trajectory
    report = quality.evaluate_episode(traj, "gt", converted_dataset.fps, load_chain())
    assert sum(report.frames_by_reason.values()) == report.frames_total
    assert sum(report.target_paths.values()) == int(traj.target_valid.sum())
    assert report.frames_by_reason["target"] + report.frames_by_reason["below the floor"] + \
        report.frames_by_reason["unreachable"] == int(traj.target_valid.sum())
    assert np.isfinite(report.bone_length_cv_median) and report.bone_length_cv_median < 0.05
    assert report.bone_length_cv_max >= report.bone_length_cv_median
    table = quality.format_table([report])
    assert "frames: no detection" in table and "bone-length CV" in table
    quality.save_reports([report], tmp_path / "q.json")
    saved = json.loads((tmp_path / "q.json").read_text())[0]
    assert set(saved["frames_by_reason"]) == set(FRAME_REASONS) and len(saved["bone_length_cv"]) == 20
    quality.plot_episode(traj, converted_dataset.fps, tmp_path / "q.png")
    assert (tmp_path / "q.png").stat().st_size > 10_000
