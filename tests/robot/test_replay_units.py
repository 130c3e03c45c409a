"""The replay teleoperator honours ``use_degrees``: its limits are the follower's range in those units.

Limits from outside ``so101.action_limits``: LeRobot's ``RANGE_M100_100`` is [−100, 100] by
definition; in degrees the URDF limits (REFERENCE §3) — shoulder_pan ±1.91986 rad = ±110.0°,
elbow_flex ±1.69 rad = ±96.83°.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from lerobot.teleoperators.utils import make_teleoperator_from_config
from replay_helpers import make_source_dataset

from lerobot_handshadow.robot.config_handshadow import HandshadowConfig
from lerobot_handshadow.robot.so101 import ACTION_NAMES

IN_DEGREES_ONLY = np.array([-105.0, 20.0, 90.0, 10.0, -30.0, 50.0])
"""pan −105 is inside ±110° but outside ±100."""
IN_RANGE_ONLY = np.array([-90.0, 20.0, 99.0, 10.0, -30.0, 50.0])
"""elbow 99 is outside ±96.83° but inside ±100."""


def _source(folder: Path, action: np.ndarray) -> Path:
    root = folder / "ds"
    make_source_dataset(root, fps=30, image_hw=None, actions=[np.repeat(action[None], 6, axis=0)])
    return root


def _replay(root: Path, tmp_path: Path, use_degrees: bool, start: np.ndarray) -> np.ndarray:
    config = HandshadowConfig(
        repo_id="local/handshadow_source",
        root=str(root),
        calibration_dir=tmp_path,
        use_degrees=use_degrees,
        lead_in_s=0.0,
        start_action=[float(v) for v in start],
    )
    teleop = make_teleoperator_from_config(config)
    teleop.connect()
    try:
        return np.array([[a[k] for k in ACTION_NAMES] for a in (teleop.get_action() for _ in range(4))])
    finally:
        teleop.disconnect()


@pytest.mark.parametrize(("use_degrees", "accepted", "refused", "joint"), [
    (True, IN_DEGREES_ONLY, IN_RANGE_ONLY, "elbow_flex"),
    (False, IN_RANGE_ONLY, IN_DEGREES_ONLY, "shoulder_pan"),
])
def test_the_limits_follow_use_degrees(
    tmp_path: Path, use_degrees: bool, accepted: np.ndarray, refused: np.ndarray, joint: str
) -> None:
    """A dataset inside the follower's range in the teleoperator's units replays unchanged; one
    outside it (though inside the other units' range) is refused, naming the joint."""
    good = _source(tmp_path / "good", accepted)
    actions = _replay(good, tmp_path, use_degrees, accepted)
    np.testing.assert_allclose(actions, np.repeat(accepted[None], 4, axis=0), atol=1e-3)
    bad = _source(tmp_path / "bad", refused)
    with pytest.raises(ValueError, match=rf"{joint}\.pos = .* outside|{joint}\.pos = .*limits"):
        _replay(bad, tmp_path, use_degrees, np.array([0.0, 0.0, 0.0, 0.0, 0.0, 50.0]))
