"""Landmark files (JSON / npz) and the replay detector's lookup by frame time."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from lerobot_handshadow.convert.hands.detector import HandDetector
from lerobot_handshadow.convert.hands.mediapipe_detector import MediaPipeDetectorConfig, MediaPipeHandDetector
from lerobot_handshadow.convert.hands.replay_detector import ReplayDetector, load_detections, save_detections
from lerobot_handshadow.types import HandDetection

FPS = 30.0


def _hand(rng: np.random.Generator, label: str, with_z: bool) -> HandDetection:
    return HandDetection(
        uv_px=rng.uniform(0, 640, (21, 2)),
        presence=rng.uniform(0, 1, 21),
        handedness=label,
        score=float(rng.uniform(0.5, 1)),
        z_rel=rng.normal(0, 0.05, 21) if with_z else None,
        p_world_m=rng.normal(0, 0.04, (21, 3)) if with_z else None,
    )


def _recording(seed: int = 0) -> tuple[np.ndarray, list[list[HandDetection]]]:
    rng = np.random.default_rng(seed)
    t_s = np.arange(6) / FPS
    frames = [
        [_hand(rng, "Right", True)],
        [],
        [_hand(rng, "Right", False), _hand(rng, "Left", True)],
        [_hand(rng, "Left", False)],
        [],
        [_hand(rng, "Right", True)],
    ]
    return t_s, frames


def _assert_same(a: list[list[HandDetection]], b: list[list[HandDetection]]) -> None:
    assert [len(f) for f in a] == [len(f) for f in b]
    for fa, fb in zip(a, b, strict=True):
        for ha, hb in zip(fa, fb, strict=True):
            np.testing.assert_array_equal(ha.uv_px, hb.uv_px)
            np.testing.assert_array_equal(ha.presence, hb.presence)
            assert (ha.handedness, ha.score) == (hb.handedness, hb.score)
            assert (ha.z_rel is None) == (hb.z_rel is None)
            if ha.z_rel is not None:
                np.testing.assert_array_equal(ha.z_rel, hb.z_rel)
            assert (ha.p_world_m is None) == (hb.p_world_m is None)
            if ha.p_world_m is not None:
                np.testing.assert_array_equal(ha.p_world_m, hb.p_world_m)


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_round_trip_keeps_every_field_exactly(tmp_path: Path, suffix: str) -> None:
    t_s, frames = _recording()
    path = save_detections(tmp_path / f"rec{suffix}", t_s, frames)
    t_loaded, loaded = load_detections(path)
    np.testing.assert_array_equal(t_loaded, t_s)
    _assert_same(frames, loaded)


def test_json_follows_the_documented_schema(tmp_path: Path) -> None:
    t_s, frames = _recording()
    data = json.loads(save_detections(tmp_path / "rec.json", t_s, frames).read_text())
    assert data["format"] == "lerobot_handshadow.landmarks" and data["version"] == 1
    frame = data["frames"][2]
    assert frame["index"] == 2 and frame["t_s"] == pytest.approx(2 / FPS)
    assert [h["handedness"] for h in frame["hands"]] == ["Right", "Left"]
    assert np.array(frame["hands"][0]["uv_px"]).shape == (21, 2)
    assert frame["hands"][0]["z_rel"] is None and frame["hands"][0]["p_world_m"] is None
    assert np.array(frame["hands"][1]["p_world_m"]).shape == (21, 3)


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_files_written_before_world_landmarks_still_load(tmp_path: Path, suffix: str) -> None:
    """A landmark file without ``p_world_m`` (written before it existed) loads with None."""
    t_s, frames = _recording()
    path = save_detections(tmp_path / f"rec{suffix}", t_s, frames)
    if suffix == ".json":
        data = json.loads(path.read_text())
        for frame in data["frames"]:
            for hand in frame["hands"]:
                del hand["p_world_m"]
        path.write_text(json.dumps(data))
    else:
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files if k != "p_world_m"}
        np.savez_compressed(path, **arrays)
    _, loaded = load_detections(path)
    assert all(h.p_world_m is None for f in loaded for h in f)
    np.testing.assert_array_equal(loaded[0][0].uv_px, frames[0][0].uv_px)


def test_lookup_is_nearest_frame_within_half_a_frame(tmp_path: Path) -> None:
    t_s, frames = _recording()
    keep = np.array([0, 1, 2, 3, 5])  # frame 4 was never stored
    path = save_detections(tmp_path / "rec.npz", t_s[keep], [frames[i] for i in keep])
    with ReplayDetector(path) as replay:
        assert isinstance(replay, HandDetector)
        assert replay.frame_period_s == pytest.approx(1 / FPS)
        _assert_same([replay.detect(None, 2 / FPS)], [frames[2]])
        _assert_same([replay.detect(None, (2 + 0.45) / FPS)], [frames[2]])
        _assert_same([replay.detect(None, (3 - 0.45) / FPS)], [frames[3]])
        _assert_same([replay.detect(None, 5 / FPS)], [frames[5]])
        assert replay.detect(None, 4 / FPS) == []  # nearest stored frame is a whole frame away
        assert replay.detect(None, -0.6 / FPS) == []
        assert replay.detect(None, 5.6 / FPS) == []


def test_replays_a_real_mediapipe_detection(
    tmp_path: Path, thumbs_up: tuple[Path, Path], hand_model_path: Path
) -> None:
    rgb = cv2.cvtColor(cv2.imread(str(thumbs_up[0])), cv2.COLOR_BGR2RGB)
    with MediaPipeHandDetector(MediaPipeDetectorConfig(model_path=str(hand_model_path))) as detector:
        detected = detector.detect(rgb, 0.0)
    assert detected
    path = save_detections(tmp_path / "thumbs.json", [0.0], [detected])
    _assert_same([ReplayDetector(path).detect(rgb, 0.0)], [detected])


def test_bad_files_are_rejected_naming_the_file(tmp_path: Path) -> None:
    t_s, frames = _recording()
    with pytest.raises(ValueError, match=r"rec\.csv must end in \.json or \.npz"):
        save_detections(tmp_path / "rec.csv", t_s, frames)
    with pytest.raises(ValueError, match="one list of hands per frame"):
        save_detections(tmp_path / "rec.json", t_s[:-1], frames)
    with pytest.raises(FileNotFoundError, match=r"missing\.json"):
        ReplayDetector(tmp_path / "missing.json")
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"frames": []}))
    with pytest.raises(ValueError, match=r"other\.json is not a landmark file"):
        ReplayDetector(other)
    data = json.loads(save_detections(tmp_path / "bad.json", t_s, frames).read_text())
    data["frames"][0]["hands"][0]["uv_px"] = [[0.0, 0.0]] * 20
    data["frames"][3]["hands"][0]["handedness"] = "left"
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"bad\.json: frame 0 hand 0 needs uv_px \(21, 2\)"):
        load_detections(tmp_path / "bad.json")
