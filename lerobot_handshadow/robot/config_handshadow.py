"""Configuration of the ``handshadow`` teleoperator (``--teleop.type=handshadow``). Light imports only.

The teleoperator replays the actions of a converted dataset as if a leader arm produced them.
Units are the follower's action units (``use_degrees=True``: arm degrees, 0 = mid-range; gripper
0–100, 100 = open), time is counted in ``get_action`` calls, one per frame of ``--dataset.fps``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

from lerobot.teleoperators.config import TeleoperatorConfig

COMPATIBLE_ROBOT_TYPES: tuple[str, ...] = ("so_follower", "so101_follower", "so100_follower", "so101_sim")
"""``robot_type`` values of datasets whose actions an SO-101 follower can replay (the converter and
``lerobot-record`` with ``so101_follower`` write ``so_follower``; ``so101_sim`` writes ``so101_sim``)."""


class AfterEnd(StrEnum):
    """What ``get_action`` returns once the last selected episode has been played."""

    HOLD = "hold"
    """Keep returning the last action (the arm stays put until the recorder ends the episode)."""
    LOOP = "loop"
    """Ramp back to the first episode's first action, hold it ``lead_in_s`` and play everything again."""


@TeleoperatorConfig.register_subclass("handshadow")
@dataclass
class HandshadowConfig(TeleoperatorConfig):
    """Replay of a converted hand-shadowing dataset.

    Smooth start: ``get_action`` sees no observation, so the teleoperator cannot know where the arm
    stands. It assumes the arm is at ``start_action`` (default: every arm joint at 0, the middle of
    its calibrated range, gripper half open): its first goal is at most ``max_step`` from there, it
    ramps to the first action at ``transition_speed`` and holds that for ``lead_in_s`` seconds
    before playing. Put the arm near ``start_action`` before recording (or pass your arm's pose).
    An arm elsewhere still receives a first goal up to its distance from ``start_action`` away:
    the follower's own ``--robot.max_relative_target`` (action units per frame, against the
    *measured* position) bounds that one. Always set it on a real arm (e.g. ``3``: at most 90 °/s
    at 30 fps) and make ``lead_in_s`` long enough for the largest move:
    ``lead_in_s ≥ max |Δ| / (cap · fps)``.
    """

    repo_id: str = ""
    """Source dataset (``user/name``), as written by ``python -m lerobot_handshadow.convert``."""
    root: str | None = None
    """Local dataset directory; ``None`` = LeRobot's cache ``$HF_LEROBOT_HOME/<repo_id>`` (or the Hub)."""
    episodes: list[int] = field(default_factory=lambda: [0])
    """Source episodes, played back to back in this order as one continuous programme."""
    fps: int | None = None
    """Rate of ``get_action`` calls (= ``--dataset.fps``); must equal the source's fps. ``None`` = the
    source's fps."""
    playback_rate: float = 1.0
    """Speed factor: 0.5 plays at half speed (intermediate actions linearly interpolated)."""
    after_end: AfterEnd = AfterEnd.HOLD
    """After the last action: ``hold`` it, or ``loop`` (ramp back to the start and play again)."""
    lead_in_s: float = 3.0
    """Seconds the first action of each episode is held before it plays (the follower's approach)."""
    transition_speed: float = 30.0
    """Speed (action units / s, i.e. °/s) of the smooth ramp between consecutive episodes (and for loop)."""
    max_step: float = 10.0
    """Safety cap of the change of any action value between two consecutive ``get_action`` calls."""
    use_degrees: bool = True
    """Action units of the source and the follower (``--robot.use_degrees``): degrees, else [-100, 100].
    A converted dataset records its units (``meta/handshadow/config.yaml``); they must match."""
    start_action: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0, 0.0, 50.0])
    """Where the arm is assumed to stand when replay starts (6 values in the follower's units): the
    first goal is at most ``max_step`` from it. Set it to the first action to start there directly."""
    robot_types: list[str] = field(default_factory=lambda: list(COMPATIBLE_ROBOT_TYPES))
    """Accepted source ``robot_type`` values."""

    def __post_init__(self) -> None:
        if not self.repo_id:
            raise ValueError("--teleop.repo_id is required: the converted dataset to replay (e.g. user/ds)")
        if not self.episodes:
            raise ValueError("--teleop.episodes must list at least one source episode index, e.g. '[0]'")
        positive = {
            "playback_rate": self.playback_rate, "transition_speed": self.transition_speed,
            "max_step": self.max_step,
        }
        bad = {name: value for name, value in positive.items() if not value > 0}
        if bad or self.lead_in_s < 0 or (self.fps is not None and self.fps <= 0):
            raise ValueError(
                "--teleop: playback_rate, transition_speed, max_step and fps must be > 0 and lead_in_s "
                f">= 0; got {bad or ''} lead_in_s={self.lead_in_s} fps={self.fps}"
            )
        self.after_end = AfterEnd(self.after_end)
        if len(self.start_action) != 6 or not all(math.isfinite(v) for v in self.start_action):
            raise ValueError(
                f"--teleop.start_action must be 6 finite values (arm joints, gripper), got "
                f"{self.start_action}"
            )
