"""The replay teleoperator honours ``use_degrees``: its clamp is the follower's range in those units.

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

SOURCE = np.array([-105.0, 20.0, 99.0, 10.0, -30.0, 50.0])
"""pan −105 is inside ±110° but outside ±100; elbow 99 is outside ±96.83° but inside ±100."""


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("units") / "ds"
    make_source_dataset(root, fps=30, image_hw=None, actions=[np.repeat(SOURCE[None], 6, axis=0)])
    return root


@pytest.mark.parametrize(
    ("use_degrees", "expected"),
    [
        (True, [-105.0, 20.0, np.degrees(1.69), 10.0, -30.0, 50.0]),
        (False, [-100.0, 20.0, 99.0, 10.0, -30.0, 50.0]),
    ],
)
def test_clamp_follows_use_degrees(
    source: Path, tmp_path: Path, use_degrees: bool, expected: list[float]
) -> None:
    config = HandshadowConfig(
        repo_id="local/handshadow_source",
        root=str(source),
        calibration_dir=tmp_path,
        use_degrees=use_degrees,
        lead_in_s=0.0,
    )
    teleop = make_teleoperator_from_config(config)
    teleop.connect()
    actions = np.array([[a[k] for k in ACTION_NAMES] for a in (teleop.get_action() for _ in range(4))])
    teleop.disconnect()
    np.testing.assert_allclose(actions, np.repeat(np.array(expected)[None], 4, axis=0), atol=1e-3)
