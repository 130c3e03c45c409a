"""The episode plot shows each joint in the units of the written action."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from lerobot_handshadow.convert.quality import plot_episode
from lerobot_handshadow.robot.so101 import ACTION_NAMES, ActionUnits, joints_to_action


@pytest.mark.parametrize(("units", "arm_label"), [(ActionUnits.DEGREES, "(deg)"),
                                                  (ActionUnits.RANGE_M100_100, "(-100..100)")])
def test_the_plot_is_in_action_units_with_the_gripper_in_0_100(
    converted_dataset, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, units: ActionUnits, arm_label: str
) -> None:
    drawn: list[tuple[str, np.ndarray]] = []

    def keep_axes(fig: Figure, *args: object, **kwargs: object) -> None:
        drawn.extend([(ax.get_ylabel(), ax.lines[-1].get_ydata()) for ax in fig.axes])

    monkeypatch.setattr(Figure, "savefig", keep_axes)
    traj = converted_dataset.trajectory
    plot_episode(traj, converted_dataset.fps, tmp_path / "plot.png", units)
    drawn = drawn[: len(ACTION_NAMES)]  # the joints' axes; the last one shows each frame's reason
    labels = [label for label, _ in drawn]
    assert labels[-1] == "gripper\n(0-100)" and all(label.endswith(arm_label) for label in labels[:-1])
    expected = joints_to_action(traj.q_rad, traj.gripper_rad, units)[traj.keep]
    for k, (_, line) in enumerate(drawn):
        np.testing.assert_allclose(np.asarray(line)[traj.keep], expected[:, k])
