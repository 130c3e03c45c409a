"""``handshadow``: a LeRobot ``Teleoperator`` that replays a converted hand-shadowing dataset.

At ``connect`` the selected source episodes are loaded, checked (features, robot type, fps,
NaN) and compiled into one *programme*: an ``(N, 6)`` array of follower actions, one row per
``get_action`` call (= one frame of ``--dataset.fps``)::

    ramp from start_action → hold(first action of ep a, lead_in_s) | ep a | ramp → hold(first of ep b,
    lead_in_s) | ep b | …

then, by ``after_end``, the last action is held forever or the programme loops (ramp back, hold,
replay). A teleoperator cannot end a ``lerobot-record`` episode, so set
``--dataset.episode_time_s`` to at least ``duration_s`` (logged at connect). A dataset whose actions
leave the follower's joint limits (gripper 0–100) by more than float32 rounding, or whose recorded
units are not the teleoperator's, is refused. Every returned action moves at most ``max_step``
from the previous one, the first from ``start_action``.
"""

from __future__ import annotations

import itertools
import logging
import math
from functools import cached_property
from pathlib import Path

import numpy as np
import yaml
from lerobot.datasets import LeRobotDataset
from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
from lerobot.lerobot_types import RobotAction
from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from lerobot_handshadow.robot.config_handshadow import AfterEnd, HandshadowConfig
from lerobot_handshadow.robot.so101 import ACTION_NAMES, ActionUnits, action_limits

logger = logging.getLogger(__name__)

LIMIT_TOLERANCE = 1e-3
"""How far (action units) a stored action may lie beyond a joint limit and still count as on it:
float32 storage rounds a limit of ±110° by ≈ 4e-6°."""
CONVERTER_CONFIG = Path("meta") / "handshadow" / "config.yaml"
"""The converter's configuration inside a converted dataset (its ``output.units``)."""


def resample(actions: np.ndarray, playback_rate: float) -> np.ndarray:
    """Source actions (n, 6), one per source frame → (m, 6) at ``playback_rate`` source frames per call.

    Linear interpolation between neighbouring source frames; the first and last frames are kept.
    """
    n = len(actions)
    s = np.arange(0.0, n - 1 + 1e-9, playback_rate)
    if s[-1] < n - 1:
        s = np.append(s, n - 1.0)
    i0 = np.floor(s).astype(int)
    i1 = np.minimum(i0 + 1, n - 1)
    frac = (s - i0)[:, None]
    return actions[i0] * (1.0 - frac) + actions[i1] * frac


def ramp(start: np.ndarray, end: np.ndarray, speed_per_s: float, fps: float) -> np.ndarray:
    """(k, 6) smoothstep path from ``start`` (excluded) to ``end`` (included), peak speed ``speed_per_s``."""
    distance = float(np.max(np.abs(end - start)))
    n = math.ceil(1.5 * distance / speed_per_s * fps)  # smoothstep peaks at 1.5× its mean speed
    u = np.arange(1, n + 1)[:, None] / max(n, 1)
    return start + (end - start) * (u * u * (3.0 - 2.0 * u))


def build_programme(
    episodes: list[np.ndarray], fps: float, lead_in_s: float, transition_speed: float, playback_rate: float,
    loop: bool, start: np.ndarray,
) -> tuple[np.ndarray, int]:
    """Compile source episodes (each (n_i, 6)) into the per-call programme, starting with a ramp
    from ``start`` (6,), where the arm is assumed to stand.

    Returns ``(programme (N, 6), loop_start)``: after row ``N − 1`` a looping replay continues at
    row ``loop_start`` (the first row of the first episode).
    """
    hold_n = round(lead_in_s * fps)
    played = [resample(actions, playback_rate) for actions in episodes]

    def approach(previous: np.ndarray, current: np.ndarray) -> list[np.ndarray]:
        return [ramp(previous[-1], current[0], transition_speed, fps), np.repeat(current[:1], hold_n, axis=0)]

    parts = [*approach(np.asarray(start, dtype=np.float64)[None], played[0]), played[0]]
    loop_start = len(parts[0]) + hold_n
    for previous, current in itertools.pairwise(played):
        parts += [*approach(previous, current), current]
    if loop:
        parts += approach(played[-1], played[0])
    return np.concatenate(parts, axis=0), loop_start


def load_source_episodes(config: HandshadowConfig) -> tuple[list[np.ndarray], int]:
    """Load and check the selected episodes' actions; returns ``([(n_i, 6) float64], source fps)``.

    Raises ``FileNotFoundError`` for a missing dataset and ``ValueError`` for an incompatible one.
    """
    where = f"source dataset '{config.repo_id}'" + (f" at {config.root}" if config.root else "")
    if config.root is not None and not (Path(config.root) / "meta" / "info.json").is_file():
        raise FileNotFoundError(
            f"{where}: no LeRobotDataset there ({Path(config.root) / 'meta' / 'info.json'} is missing); "
            "convert a recording first: python -m lerobot_handshadow.convert --bag rec.bag --repo-id "
            f"{config.repo_id} --root {config.root}"
        )
    try:
        meta = LeRobotDatasetMetadata(config.repo_id, root=config.root)
    except Exception as e:
        raise FileNotFoundError(
            f"{where} could not be opened ({e}); pass --teleop.root=<dir> for a local dataset"
        ) from e
    action = meta.features.get("action")
    if action is None or tuple(action.get("names") or ()) != ACTION_NAMES or tuple(action["shape"]) != (6,):
        raise ValueError(
            f"{where} is not an SO-101 action dataset: its 'action' feature is {action}, expected shape "
            f"(6,) with names {list(ACTION_NAMES)}"
        )
    if meta.robot_type not in config.robot_types:
        raise ValueError(
            f"{where} has robot_type '{meta.robot_type}', expected one of {config.robot_types} "
            "(add it with --teleop.robot_types if its actions really are SO-101 follower actions)"
        )
    if config.fps is not None and config.fps != meta.fps:
        raise ValueError(
            f"{where} runs at {meta.fps} fps but --teleop.fps={config.fps}: record at --dataset.fps="
            f"{meta.fps} --teleop.fps={meta.fps} (use --teleop.playback_rate to slow the replay down)"
        )
    _check_units(config, meta.root, where)
    bad = [e for e in config.episodes if not 0 <= e < meta.total_episodes]
    if bad:
        raise ValueError(
            f"{where} has episodes 0…{meta.total_episodes - 1}; --teleop.episodes asks for {bad}"
        )
    dataset = LeRobotDataset(
        config.repo_id, root=config.root, episodes=sorted(set(config.episodes)), download_videos=False
    )
    table = dataset.hf_dataset.with_format("numpy")
    episode_index = np.asarray(table["episode_index"])
    order = np.lexsort((np.asarray(table["frame_index"]), episode_index))
    all_actions = np.asarray(table["action"], dtype=np.float64)[order]
    episode_index = episode_index[order]
    episodes = []
    for e in config.episodes:
        actions = all_actions[episode_index == e]
        bad_rows = np.flatnonzero(~np.all(np.isfinite(actions), axis=1))
        if len(actions) == 0 or bad_rows.size:
            raise ValueError(
                f"{where} episode {e}: " + ("has no frames" if len(actions) == 0 else
                f"non-finite action at frame {int(bad_rows[0])} ({actions[bad_rows[0]]}); refusing to replay")
            )
        _check_limits(actions, config, f"{where} episode {e}")
        episodes.append(actions)
    return episodes, meta.fps


def _units(config: HandshadowConfig) -> ActionUnits:
    return ActionUnits.DEGREES if config.use_degrees else ActionUnits.RANGE_M100_100


def _check_units(config: HandshadowConfig, root: Path, where: str) -> None:
    """The dataset's recorded units (a converted dataset's ``output.units``) must be the teleoperator's."""
    path = Path(root) / CONVERTER_CONFIG
    if not path.is_file():
        logger.info("%s: no %s; actions taken as %s", where, CONVERTER_CONFIG, _units(config).value)
        return
    try:
        units = ((yaml.safe_load(path.read_text()) or {}).get("output") or {}).get("units")
    except (yaml.YAMLError, AttributeError) as err:
        raise ValueError(f"{where}: {path} is not the converter's configuration ({err})") from None
    if units is not None and units != _units(config).value:
        flag = "true" if units == ActionUnits.DEGREES.value else "false"
        raise ValueError(
            f"{where} was converted with units: {units} ({path}) but the teleoperator replays "
            f"{_units(config).value}: pass --teleop.use_degrees={flag} --robot.use_degrees={flag}, or "
            "convert again with the follower's units"
        )


def _check_limits(actions: np.ndarray, config: HandshadowConfig, where: str) -> None:
    """Refuse actions beyond the follower's joint limits by more than storage rounding."""
    low, high = action_limits(_units(config))
    outside = (actions < low - LIMIT_TOLERANCE) | (actions > high + LIMIT_TOLERANCE)
    if outside.any():
        frame, joint = (int(i) for i in np.argwhere(outside)[0])
        raise ValueError(
            f"{where}: {int(outside.sum())} action values are outside the joint limits, the first at "
            f"frame {frame}: {ACTION_NAMES[joint]} = {actions[frame, joint]:g} (limits {low[joint]:.4g} … "
            f"{high[joint]:.4g} {_units(config).value}); refusing to replay (wrong units, or not a "
            "converted SO-101 dataset?)"
        )


class Handshadow(Teleoperator):
    """Replays converted hand-shadowing actions to a follower (``--teleop.type=handshadow``)."""

    config_class = HandshadowConfig
    name = "handshadow"

    def __init__(self, config: HandshadowConfig) -> None:
        super().__init__(config)
        self.config = config
        self.units = _units(config)
        self._low, self._high = action_limits(self.units)
        self._start = np.asarray(config.start_action, dtype=np.float64)
        self._programme: np.ndarray | None = None
        self._loop_start = 0
        self._fps = 0
        self._index = 0
        self._last: np.ndarray | None = None

    @cached_property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(ACTION_NAMES, float)

    @cached_property
    def feedback_features(self) -> dict[str, type]:
        return {}

    @property
    def is_connected(self) -> bool:
        return self._programme is not None

    @property
    def is_calibrated(self) -> bool:
        return True

    @property
    def programme(self) -> np.ndarray:
        """(N, 6) actions, one per ``get_action`` call, before the per-call ``max_step`` cap."""
        if self._programme is None:
            raise ConnectionError("Handshadow is not connected. Run `.connect()` first.")
        return self._programme

    @property
    def approach_frames(self) -> int:
        """Calls of the ramp from ``start_action`` to the first action (before the lead-in)."""
        return self._loop_start - self.lead_in_frames

    @property
    def lead_in_frames(self) -> int:
        """Calls during which the first action is held before the first source frame plays."""
        return round(self.config.lead_in_s * self._fps)

    @property
    def duration_s(self) -> float:
        """Length of one pass of the programme (s) at the recording rate."""
        return len(self.programme) / self._fps

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        """Load, check and compile the source episodes (errors name the dataset and what is wrong)."""
        if np.any(self._start < self._low) or np.any(self._start > self._high):
            raise ValueError(
                f"--teleop.start_action {self.config.start_action} is outside the joint limits "
                f"{self._low.round(2).tolist()} … {self._high.round(2).tolist()} ({self.units.value})"
            )
        episodes, self._fps = load_source_episodes(self.config)
        programme, self._loop_start = build_programme(
            episodes, self._fps, self.config.lead_in_s, self.config.transition_speed,
            self.config.playback_rate, loop=self.config.after_end == AfterEnd.LOOP, start=self._start,
        )
        clamped = np.clip(programme, self._low, self._high)  # float32 rounding only: checked at loading
        n_fast = int(np.count_nonzero(np.abs(np.diff(clamped, axis=0)) > self.config.max_step))
        if n_fast:
            logger.warning("handshadow: %d per-frame changes exceed max_step=%g and will be slowed down",
                           n_fast, self.config.max_step)
        self._programme, self._index, self._last = clamped, 0, self._start
        logger.info(
            "handshadow: episodes %s of %s → %d frames = %.2f s at %d fps (approach from start_action "
            "%.1f s, lead-in %.1f s); set --dataset.episode_time_s >= %.1f", self.config.episodes,
            self.config.repo_id, len(clamped), self.duration_s, self._fps, self.approach_frames / self._fps,
            self.config.lead_in_s, math.ceil(self.duration_s * 10) / 10,
        )

    def calibrate(self) -> None:
        """Nothing to calibrate: actions come from a dataset."""

    def configure(self) -> None:
        """Nothing to configure."""

    @check_if_not_connected
    def get_action(self) -> RobotAction:
        """The next programme action (never empty: after the end it holds or loops)."""
        target = self.programme[self._index]
        if self._index + 1 < len(self.programme):
            self._index += 1
        elif self.config.after_end == AfterEnd.LOOP:
            self._index = self._loop_start
        assert self._last is not None  # connect sets it to start_action: the first goal is bounded too
        target = self._last + np.clip(target - self._last, -self.config.max_step, self.config.max_step)
        self._last = np.clip(target, self._low, self._high)
        return dict(zip(ACTION_NAMES, self._last.tolist(), strict=True))

    def send_feedback(self, feedback: dict[str, float]) -> None:
        """``handshadow`` takes no feedback (``feedback_features`` is empty)."""

    @check_if_not_connected
    def disconnect(self) -> None:
        self._programme = None
        logger.info("%s disconnected", self)
