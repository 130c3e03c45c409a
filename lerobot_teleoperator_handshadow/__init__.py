"""Plugin entry module imported by LeRobot's ``register_third_party_plugins()``.

LeRobot imports every installed distribution whose name starts with ``lerobot_teleoperator_``
as a module of that exact name. Importing the config modules registers
``--teleop.type=handshadow``, ``--teleop.type=handshadow_live`` and ``--robot.type=so101_sim``;
LeRobot then finds the device classes next to them (``config_x.py`` → ``x.py``). Kept free of heavy imports.
"""

from lerobot_handshadow.live import config_handshadow_live
from lerobot_handshadow.robot import config_handshadow, config_so101_sim

__all__ = ["config_handshadow", "config_handshadow_live", "config_so101_sim"]
