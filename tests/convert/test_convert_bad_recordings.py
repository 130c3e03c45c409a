"""Every bad recording of the reader's list, given to the converter's CLI: one clear error naming the
file and the problem, exit code 1, and nothing left behind."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import (
    BASELINE,
    SMALL_COLOR,
    SMALL_DEPTH,
    color_frame,
    copy_bag,
    corrupt_record,
    depth_frame,
    write_recording,
)
from rosbags.rosbag1 import Writer

from lerobot_handshadow.convert.__main__ import main
from lerobot_handshadow.convert.recording.bag_writer import RealSenseBagWriter
from lerobot_handshadow.types import RigidTransform


def _good(tmp: Path) -> Path:
    times = np.arange(20) / 30
    return write_recording(tmp / "good.bag", times, times)


def _empty(tmp: Path) -> Path:
    (tmp / "empty.bag").touch()
    return tmp / "empty.bag"


def _truncated(tmp: Path) -> Path:
    data = _good(tmp).read_bytes()
    (tmp / "truncated.bag").write_bytes(data[: len(data) // 2])
    return tmp / "truncated.bag"


def _never_closed(tmp: Path) -> Path:
    writer = Writer(tmp / "crashed.bag")
    writer.open()
    writer.abort()
    return tmp / "crashed.bag"


def _corrupt(tmp: Path) -> Path:
    return corrupt_record(_good(tmp), tmp / "corrupt.bag")


def _without(fragment: str, name: str) -> Callable[[Path], Path]:
    return lambda tmp: copy_bag(_good(tmp), tmp / name, lambda t: None if fragment in t else t)


def _zero_frames(tmp: Path) -> Path:
    with RealSenseBagWriter(tmp / "zero.bag", SMALL_COLOR, SMALL_DEPTH, BASELINE, 0.001) as writer:
        writer.add_depth(0.0, np.zeros((SMALL_DEPTH.height, SMALL_DEPTH.width), np.uint16))
    return tmp / "zero.bag"


def _nan_extrinsics(tmp: Path) -> Path:
    broken = RigidTransform(np.eye(3), np.array([np.nan, 0.0, 0.0]))
    with RealSenseBagWriter(tmp / "nan_tf.bag", SMALL_COLOR, SMALL_DEPTH, broken, 0.001) as writer:
        for i in range(5):
            writer.add_color(i / 30, color_frame(i))
            writer.add_depth(i / 30, depth_frame(i))
    return tmp / "nan_tf.bag"


CASES = {
    "empty": (_empty, "empty"),
    "truncated": (_truncated, "truncated or corrupt"),
    "never closed": (_never_closed, "not closed properly"),
    "corrupt record": (_corrupt, "corrupt data while reading"),
    "no colour": (_without("/Color_0/", "depth_only.bag"), "no colour stream"),
    "no depth": (_without("/Depth_0/", "colour_only.bag"), "no depth stream"),
    "no intrinsics": (_without("Color_0/info/camera_info", "no_info.bag"), "no intrinsics"),
    "zero frames": (_zero_frames, "has no frames"),
    "NaN extrinsics": (_nan_extrinsics, "holds a non-finite extrinsic transform"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_recording_fails_cleanly(
    case: str, hand_model_path: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    make, problem = CASES[case]
    bags = tmp_path / "bags"
    bags.mkdir()
    bag = make(bags)
    out = tmp_path / "out"
    assert main(["--bag", str(bag), "--repo-id", "t/bad", "--root", str(out / "ds"), "--no-progress"]) == 1
    errors = " ".join(r.getMessage() for r in caplog.records if r.levelname == "ERROR")
    assert problem in errors and str(bag) in errors, errors
    assert not out.exists()
