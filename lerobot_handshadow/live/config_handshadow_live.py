"""Configuration of the ``handshadow_live`` teleoperator (``--teleop.type=handshadow_live``).

Light imports only.

The follower mirrors a hand in front of a RealSense camera, in real time, through the converter's
stages and configuration (``config``: the converter's YAML, which must set ``camera``). Units are the
follower's action units (``use_degrees=True``: arm degrees, 0 = mid-range; gripper 0–100, 100 = open).

Safety: the arm follows only once the hand has been tracked steadily for ``engage_s`` (optionally
holding a pinch: ``engage_gesture``); before that,
and after a tracking loss longer than ``rest_after_s`` (the arm holds in between), it eases to
``rest_action`` at ``rest_speed``. Every returned action is clamped to the joint limits and moves at
most ``max_step`` per ``get_action`` call; gripper targets are kept inside the ``workspace_*_m`` box.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.teleoperators.config import TeleoperatorConfig


@TeleoperatorConfig.register_subclass("handshadow_live")
@dataclass
class HandshadowLiveConfig(TeleoperatorConfig):
    """Live hand shadowing from a RealSense camera (or a ``.bag`` played back by the SDK in real time)."""

    config: str | None = None
    """The converter's YAML (``python -m lerobot_handshadow.convert --config``); required, with an
    explicit ``camera`` section (this rig's camera pose): nothing moves without it."""
    serial: str | None = None
    """Serial number of the RealSense to open; ``None`` = the first one connected (ignored with ``bag``)."""
    bag: str | None = None
    """Play this ``.bag`` back through the SDK in real time instead of opening a camera."""
    bag_loop: bool = False
    """With ``bag``: start over at its end (the hand is then seen again from the beginning)."""
    landmarks: str | None = None
    """Take the hands from this landmark file (``replay_detector``'s ``.json`` / ``.npz``, looked up by
    frame time) instead of running MediaPipe; for played-back bags."""
    width: int = 640
    height: int = 480
    camera_fps: int = 30
    """Colour and depth stream resolution and rate requested from a live camera (not a bag)."""
    fps: int = 30
    """Rate of ``get_action`` calls (= ``--dataset.fps``): ``rest_speed`` per call and the longest wait
    in ``get_action`` (half a period) follow from it."""
    engage_s: float = 1.0
    """The hand must be tracked (a valid gripper target in every frame, gaps below ``lost_s``) this
    long before the arm follows. ``engage_s``, ``lost_s`` and ``rest_after_s`` are camera time (frame
    timestamps: a played-back bag behaves as recorded however busy the host is)."""
    engage_gesture: str = "none"
    """``none``: steady tracking alone engages; ``pinch``: the hand must also hold a pinch (thumb and index
    together: gripper action at most ``pinch_below``) for all of ``engage_s`` (the clutch)."""
    pinch_below: float = 20.0
    """Gripper action (0 closed – 100 open) at or below which the hand counts as pinching."""
    lost_s: float = 0.15
    """No valid target for this long counts as a tracking loss (shorter gaps just hold)."""
    rest_after_s: float = 2.0
    """The arm holds until this long after the hand was last seen, then eases to ``rest_action``
    (and must engage again)."""
    stall_s: float = 0.5
    """Wall-clock seconds without any frame after which the camera counts as stalled: the time since
    its last frame then counts as hand missing (hold, then rest)."""
    rest_action: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    """Rest pose in action units (shoulder_pan … wrist_roll, gripper); default mid-range with the gripper
    closed (so101_sim's start pose). It is also the first action (``get_action`` cannot see where the arm
    is): put the arm near it before connecting, set it to your arm's folded pose (its
    ``observation.state`` there), and on a real arm set ``--robot.max_relative_target`` too."""
    rest_speed: float = 30.0
    """Speed of the ease to ``rest_action``, and from there to the hand after engaging (action units /
    s, i.e. °/s)."""
    max_step: float = 10.0
    """Safety cap of the change of any action value between two consecutive ``get_action`` calls."""
    workspace_min_m: list[float] = field(default_factory=lambda: [0.05, -0.35, 0.0])
    workspace_max_m: list[float] = field(default_factory=lambda: [0.45, 0.35, 0.40])
    """Box (robot base frame, m) the gripper target is clamped into before IK (below ``ik.z_min_m`` the
    IK raises it further)."""
    one_euro_min_cutoff_hz: float = 1.5
    """Causal one-euro filter on the 3-D landmarks (camera frame, m): cutoff when the hand is still."""
    one_euro_beta: float = 10.0
    """Cutoff increase (Hz) per m/s of landmark speed (less lag when moving)."""
    one_euro_d_cutoff_hz: float = 1.0
    """Cutoff of the filter's speed estimate."""
    use_degrees: bool = True
    """Action units of the follower (``--robot.use_degrees``): degrees, else [-100, 100]."""
    log_every_s: float = 10.0
    """Period of the per-stage latency log line (INFO); 0 = only at disconnect."""

    def __post_init__(self) -> None:
        if not self.config:
            raise ValueError(
                "--teleop.config is required: the converter's YAML with this rig's camera pose, e.g. "
                "--teleop.config=my_setup.yaml holding 'camera: {position_m: [...], look_at_m: [...]}'"
            )
        positive = {
            "fps": self.fps, "camera_fps": self.camera_fps, "width": self.width, "height": self.height,
            "rest_speed": self.rest_speed, "max_step": self.max_step, "lost_s": self.lost_s,
            "stall_s": self.stall_s,
        }
        bad = {name: value for name, value in positive.items() if not value > 0}
        non_negative = {"engage_s": self.engage_s, "rest_after_s": self.rest_after_s,
                        "log_every_s": self.log_every_s}
        bad.update({name: value for name, value in non_negative.items() if not value >= 0})
        if bad:
            raise ValueError(
                f"--teleop: {sorted(positive)} must be > 0 and {sorted(non_negative)} >= 0; got {bad}"
            )
        if self.engage_gesture not in ("none", "pinch"):
            raise ValueError(
                f"--teleop.engage_gesture must be 'none' or 'pinch', got {self.engage_gesture!r}"
            )
        if len(self.rest_action) != 6:
            raise ValueError(
                "--teleop.rest_action needs 6 values (shoulder_pan … wrist_roll, gripper), got "
                f"{self.rest_action}"
            )
        if len(self.workspace_min_m) != 3 or len(self.workspace_max_m) != 3 or not all(
            lo < hi for lo, hi in zip(self.workspace_min_m, self.workspace_max_m, strict=True)
        ):
            raise ValueError(
                "--teleop.workspace_min_m / workspace_max_m must be 3 values each (x, y, z in the base "
                f"frame, m) with min < max, got {self.workspace_min_m} and {self.workspace_max_m}"
            )
