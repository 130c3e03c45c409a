"""Per-frame time of the retargeting stages on a realistic trajectory (prints a small table).

A scripted SO-101 pick-and-place (4 s at 30 fps) → synthetic hand → the ``paper_stand`` camera
(640×480 pinhole, depth rendered as the table plane plus a disc per landmark) gives pixels and depth
images; then, as the converter runs them: deprojection, camera → base + target pose and gripper per
frame, IK over the trajectory. Per-frame medians of ``--repeats`` runs, in wall-clock and in CPU time
(the machine may be shared: CPU time is what this process itself spent).

    .venv/bin/python benchmarks/retarget.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lerobot_handshadow.camera.lens import pixel_rays, project_points
from lerobot_handshadow.convert.camera_pose.extrinsics import camera_to_base
from lerobot_handshadow.convert.depth.deproject import deproject_landmarks
from lerobot_handshadow.convert.retarget.gripper import GripperEstimator
from lerobot_handshadow.convert.retarget.hand_pose import gripper_target_from_landmarks
from lerobot_handshadow.convert.sample.synthetic_hand import SyntheticHandConfig, hand_landmarks_for_gripper
from lerobot_handshadow.robot.ik import IKConfig, solve_ik, solve_ik_trajectory
from lerobot_handshadow.robot.kinematics import load_chain
from lerobot_handshadow.types import Intrinsics

INTR = Intrinsics(width=640, height=480, fx=615.0, fy=615.0, cx=320.0, cy=240.0)
WAYPOINTS = np.array([
    [-0.41, -0.20, -0.26, 1.32, 0.00], [-0.48, 0.41, -0.66, 1.11, 0.30], [-0.46, 0.46, -0.41, 0.82, 0.30],
    [-0.32, 0.05, -0.38, 1.21, -0.20], [-0.08, -0.14, 0.32, 0.70, -0.40], [-0.41, -0.20, -0.26, 1.32, 0.00],
])
GRIPPER = np.array([1.2, 1.2, 0.087, 0.087, 1.2, 1.2])


@dataclass
class Frames:
    uv_px: np.ndarray
    depth_m: np.ndarray


def scripted_frames(frames_per_segment: int = 24) -> list[Frames]:
    """Pixels and depth images of the synthetic hand following the scripted robot motion."""
    s = np.linspace(0.0, 1.0, frames_per_segment, endpoint=False)
    blend = (3 * s**2 - 2 * s**3)[:, None]
    q = np.concatenate([a + blend * (b - a) for a, b in itertools.pairwise(WAYPOINTS)])
    g = np.concatenate([a + blend[:, 0] * (b - a) for a, b in itertools.pairwise(GRIPPER)])
    chain, cam_to_base, config = load_chain(), camera_to_base(), SyntheticHandConfig()
    base_to_cam = cam_to_base.inverse()
    v, u = np.mgrid[0 : INTR.height, 0 : INTR.width]
    rays = pixel_rays(INTR, np.stack([u.ravel(), v.ravel()], 1).astype(float))
    table = (-cam_to_base.t_m[2] / (rays @ cam_to_base.R.T)[:, 2]).reshape(INTR.height, INTR.width)
    frames = []
    for T, opening in zip(chain.fk(q), g, strict=True):
        p_cam = base_to_cam.apply(hand_landmarks_for_gripper(T, opening, config))
        uv = project_points(INTR, p_cam)
        depth = table.copy()
        for (cu, cv), z in zip(np.rint(uv).astype(int), p_cam[:, 2], strict=True):
            patch = depth[cv - 4 : cv + 5, cu - 4 : cu + 5]
            np.minimum(patch, z, out=patch)
        frames.append(Frames(uv, depth))
    return frames


def run_once(frames: list[Frames], clock: Callable[[], float]) -> dict[str, np.ndarray]:
    """Seconds per frame of each stage on ``clock``: the per-frame stages individually; IK as the
    converter runs it (``solve_ik_trajectory``: warm start + extrapolated seed), spread over its frames,
    and as a streaming per-frame ``solve_ik`` warm-started from the previous frame."""
    chain, cam_to_base, config = load_chain(), camera_to_base(), SyntheticHandConfig()
    gripper = GripperEstimator(config.gripper)
    n = len(frames)
    times = {k: np.zeros(n) for k in ("deproject", "target", "gripper", "ik_stream")}
    targets, found = np.tile(np.eye(4), (n, 1, 1)), np.zeros(n, dtype=bool)
    for k, frame in enumerate(frames):
        t0 = clock()
        hand = deproject_landmarks(frame.uv_px, frame.depth_m, INTR)
        t1 = clock()
        p_base = cam_to_base.apply(hand.p_cam_m)
        target = gripper_target_from_landmarks(p_base, hand.valid, config.hand_pose)
        t2 = clock()
        gripper.update(p_base, hand.valid)
        t3 = clock()
        times["deproject"][k], times["target"][k], times["gripper"][k] = t1 - t0, t2 - t1, t3 - t2
        if target is not None:
            targets[k], found[k] = target.T_base_tool, True
    q = WAYPOINTS[0]
    for k in np.flatnonzero(found):
        t0 = clock()
        q = solve_ik(chain, targets[k], q, IKConfig()).q_rad
        times["ik_stream"][k] = clock() - t0
    t0 = clock()
    result = solve_ik_trajectory(chain, targets, found, WAYPOINTS[0], IKConfig())
    times["ik"] = np.full(n, (clock() - t0) / max(found.sum(), 1))
    times["iterations"] = result.iterations[found].astype(float)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    frames = scripted_frames()
    stages = ("deproject", "target", "ik", "gripper")
    print(f"{len(frames)} frames × {args.repeats} runs (median over frames, then over runs)")
    for label, clock in (("wall", time.perf_counter), ("CPU", time.thread_time)):
        runs = [run_once(frames, clock) for _ in range(args.repeats)]
        med = {s: float(np.median([np.median(r[s]) for r in runs])) for s in (*stages, "ik_stream")}
        total = float(np.median([np.median(sum(r[s] for s in stages)) for r in runs]))
        print(f"[{label} time]")
        for s in stages:
            print(f"  {s:10s} {med[s] * 1e6:8.1f} µs/frame")
        print(f"  {'total':10s} {total * 1e6:8.1f} µs/frame  (deprojection + target + IK + gripper)")
        print(f"  (IK streamed frame by frame, no extrapolated seed: {med['ik_stream'] * 1e6:.1f} µs/frame)")
    it = runs[0]["iterations"]
    print(f"IK steps per frame: median {np.median(it):.0f}, mean {np.mean(it):.2f}, max {np.max(it):.0f}")
    print("paper (PyBullet IK alone): 80 000 µs/frame")


if __name__ == "__main__":
    main()
