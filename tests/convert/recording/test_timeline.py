"""Constant-rate timeline: k / fps output times, nearest-in-time pairing, counted drops/duplicates."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import frame_index, write_recording

from lerobot_handshadow.convert.recording.bag_reader import open_recording
from lerobot_handshadow.convert.recording.timeline import ConstantRateTimeline

FPS = 30.0


def _jittered(n: int, seed: int, jitter_s: float = 0.004, start_s: float = 0.25) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return start_s + np.arange(n) / FPS + rng.uniform(-jitter_s, jitter_s, n)


def _nearest(times: np.ndarray, t: float) -> int:
    return int(np.argmin(np.abs(times - t)))


def test_recording_with_a_dropped_colour_frame_and_jitter(tmp_path: Path) -> None:
    """The camera drops colour frame 17 of 60; timestamps jitter by ±4 ms; depth has its own jitter."""
    color_all = _jittered(60, seed=1)
    color_t = np.delete(color_all, 17)
    depth_t = _jittered(60, seed=2) + 0.003
    path = write_recording(tmp_path / "drop.bag", color_t, depth_t)
    with open_recording(path) as rec:
        report = rec.timeline()
        frames = list(rec.iter_frames(align=False))
        assert rec.last_report == report
    t0 = color_t[0]
    assert report.n_color_frames == 59
    assert report.n_output_frames == len(frames) == 60
    assert report.dropped_color == 0
    assert report.duplicated_color == 1
    assert report.n_output_frames == report.n_color_frames - report.dropped_color + report.duplicated_color
    assert [f.t_s for f in frames] == [k / FPS for k in range(60)]
    used = [frame_index(f.color_rgb) for f in frames]
    assert used == [_nearest(color_t - t0, k / FPS) for k in range(60)]
    assert len(used) - len(set(used)) == 1 and used.count(16) + used.count(17) == 3  # the gap is filled once
    for f, i in zip(frames, used, strict=True):
        assert f.t_color_s == pytest.approx(color_t[i] - t0, abs=1e-9)  # capture times kept, not shifted
        j = _nearest(depth_t, color_t[i])
        assert f.t_depth_s == pytest.approx(depth_t[j] - t0, abs=1e-9)
        assert f.depth_raw is not None and int(f.depth_raw[0, 0]) == 1000 + j
    offsets = [abs(f.t_color_s - f.t_s) for f in frames]
    assert report.max_color_offset_s == pytest.approx(max(offsets), abs=1e-9)
    assert report.max_depth_offset_s == pytest.approx(
        max(abs(f.t_depth_s - f.t_color_s) for f in frames), abs=1e-9
    )


def test_a_burst_frame_is_counted_as_dropped() -> None:
    color = [(0.0, "a"), (1 / FPS, "b"), (1 / FPS + 0.004, "burst"), (2 / FPS, "c"), (3 / FPS, "d")]
    timeline = ConstantRateTimeline(FPS)
    out = list(timeline.pair(color))
    assert [f.color for f in out] == ["a", "b", "c", "d"]
    assert (timeline.report.dropped_color, timeline.report.duplicated_color) == (1, 0)
    assert all(f.depth is None and np.isnan(f.t_depth_s) for f in out)


@pytest.mark.parametrize(("fps", "dropped", "duplicated"), [(15.0, 10, 0), (60.0, 0, 20)])
def test_output_rate_differs_from_recording(fps: float, dropped: int, duplicated: int) -> None:
    color = [(k / FPS, k) for k in range(21)]  # 0 … 2/3 s
    timeline = ConstantRateTimeline(fps)
    out = list(timeline.pair(color))
    r = timeline.report
    assert (r.dropped_color, r.duplicated_color) == (dropped, duplicated)
    assert r.n_output_frames == len(out) == 21 - dropped + duplicated
    assert [f.t_s for f in out] == [k / fps for k in range(len(out))]
    assert [f.color for f in out] == [_nearest(np.arange(21) / FPS, k / fps) for k in range(len(out))]


def test_depth_is_paired_nearest_to_the_colour_capture_time() -> None:
    color = [(0.0, "c0"), (0.033, "c1"), (0.070, "c2")]
    depth = [(-0.010, "d0"), (0.020, "d1"), (0.040, "d2"), (0.052, "d3"), (0.100, "d4")]
    timeline = ConstantRateTimeline(FPS)
    out = list(timeline.pair(color, depth))
    assert [(f.color, f.depth) for f in out] == [("c0", "d0"), ("c1", "d2"), ("c2", "d3")]
    assert out[1].t_depth_s == pytest.approx(0.040)
    assert timeline.report.max_depth_offset_s == pytest.approx(0.018)


def test_colour_frames_going_back_in_time_are_dropped_and_logged(caplog: pytest.LogCaptureFixture) -> None:
    color = [(0.0, 0), (1 / FPS, 1), (0.5 / FPS, "late"), (2 / FPS, 2)]
    timeline = ConstantRateTimeline(FPS)
    with caplog.at_level(logging.WARNING):
        out = list(timeline.pair(color))
    assert [f.color for f in out] == [0, 1, 2]
    assert timeline.report.dropped_color == 1 and timeline.report.n_color_frames == 4
    assert "not after the previous one" in caplog.text


def test_streaming_reads_one_item_ahead() -> None:
    """Works on (endless) iterators: when frame k is yielded, at most 2 items past it were read."""
    read = {"color": 0, "depth": 0}

    def stream(name: str) -> Iterator[tuple[float, int]]:
        k = 0
        while True:
            read[name] += 1
            yield k / FPS, k
            k += 1

    timeline = ConstantRateTimeline(FPS)
    for frame in timeline.pair(stream("color"), stream("depth")):
        assert read["color"] <= frame.index + 2 and read["depth"] <= frame.index + 2
        if frame.index == 1000:
            break
    assert timeline.report.n_output_frames == 1001


def test_invalid_rate_and_empty_input() -> None:
    with pytest.raises(ValueError, match="positive number of frames per second"):
        ConstantRateTimeline(0.0)
    timeline = ConstantRateTimeline(FPS)
    assert list(timeline.pair([])) == []
    assert timeline.report.n_output_frames == 0
