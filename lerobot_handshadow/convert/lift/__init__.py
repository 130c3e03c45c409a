"""Hand lifting: the detector's metric hand shape placed by the depth image (pixel landmarks → 3-D)."""

from lerobot_handshadow.convert.lift.config_lift import LiftConfig
from lerobot_handshadow.convert.lift.fit import LiftedHands, LiftStatus, fit_hands

__all__ = ["LiftConfig", "LiftStatus", "LiftedHands", "fit_hands"]
