"""LeRobot's own plugin discovery imports our distribution with no extra flag."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib.metadata import distribution

PROBE = """
import json, sys
from lerobot.robots.config import RobotConfig
from lerobot.teleoperators.config import TeleoperatorConfig
from lerobot.utils.import_utils import register_third_party_plugins
before = "lerobot_teleoperator_handshadow" in sys.modules
register_third_party_plugins()
print(json.dumps({
    "before": before,
    "imported": "lerobot_teleoperator_handshadow" in sys.modules,
    "teleops": sorted(TeleoperatorConfig.get_known_choices()),
    "robots": sorted(RobotConfig.get_known_choices()),
}))
"""


def test_distribution_name_has_lerobot_plugin_prefix() -> None:
    assert (
        distribution("lerobot_teleoperator_handshadow").metadata["Name"].startswith("lerobot_teleoperator_")
    )


def test_register_third_party_plugins_imports_and_registers_us() -> None:
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, check=True)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["before"] is False
    assert result["imported"] is True
    assert "handshadow" in result["teleops"]
    assert "handshadow_live" in result["teleops"]
    assert "so101_sim" in result["robots"]
