"""Lift: the followed hand's pixel landmarks → 3-D landmark centres in the colour camera frame.

Takes per frame the landmarks ``uv_px`` (21, 2), the detector's metric hand shape ``p_world_m``
(21, 3) (MediaPipe's world landmarks) and the depth measured at each landmark (window medians of the
colour-aligned depth, :mod:`~lerobot_handshadow.convert.depth`); gives ``p_cam_m`` (21, 3), a
per-landmark consistency flag (its own depth agreed with the fitted hand), a depth residual and a
per-frame :class:`LiftStatus`. :class:`LiftConfig` (``lift:`` in the YAML) selects the fit or the
paper's per-landmark deprojection (``method: depth``).

Modules: :mod:`.config_lift` (the configuration and the surface offsets), :mod:`.fit` (the fit),
:mod:`.skin` (how deep each joint lies under the skin seen in the fitted hand's pose),
:mod:`.bones` (depth sampled along the bones, for joints hidden at their own pixel), :mod:`.hands`
(the configured method on a batch of hands: what pass 1 and the live mode call).
"""

from lerobot_handshadow.convert.lift.config_lift import LiftConfig
from lerobot_handshadow.convert.lift.fit import LiftedHands, LiftStatus, fit_hands

__all__ = ["LiftConfig", "LiftStatus", "LiftedHands", "fit_hands"]
