"""Plant targeted single errors in a copy of the repository and show which test catches each.

Not part of the default test run: it runs the selected test files once per mutation (~45 min on
a loaded 2-core machine). Each mutation replaces one exact line fragment (one per file for the
paired writer + reader errors) in a temporary copy of the working tree; the script refuses a stale
mutation whose text is no longer found exactly once. First the selected tests run on the unmutated
copy (they must pass), then once per mutation; a mutation is *caught* when one of its tests fails.

    python scripts/mutation_check.py [--only NAME ...] [--markdown docs/mutation_check.md]
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PKG = "lerobot_handshadow"
E2E = "tests/convert/test_convert_e2e.py"
UNITS_E2E = "tests/convert/test_gaps_and_units_e2e.py"
CONVENTIONS = "tests/convert/retarget/test_conventions.py"
EXTRINSICS = "tests/convert/recording/test_extrinsics_reference.py"


@dataclass(frozen=True)
class Mutation:
    name: str
    what: str
    patches: tuple
    """Each ``(file, exact old text, new text)``, or a tuple of such alternatives (the first whose text
    occurs exactly once is applied: the code before and after a refactor)."""
    tests: tuple[str, ...]
    """pytest node ids / files, optionally ``file::-k expr`` as ``(file, "-k", expr)`` joined by ' '."""


MUTATIONS = (
    Mutation(
        "roll-180",
        "hand→tool rotation turned 180° about the approach (thumb on the other jaw)",
        (
            (
                f"{PKG}/convert/retarget/hand_pose.py",
                "R_HAND_TOOL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])",
                "R_HAND_TOOL = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])",
            ),
        ),
        (CONVENTIONS,),
    ),
    Mutation(
        "approach-flip",
        "approach axis flipped (tool z = −e2)",
        (
            (
                f"{PKG}/convert/retarget/hand_pose.py",
                "R_HAND_TOOL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])",
                "R_HAND_TOOL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])",
            ),
        ),
        (CONVENTIONS,),
    ),
    Mutation(
        "tool-offset-sign",
        "tool point offset applied backwards (behind the knuckles)",
        (
            (
                f"{PKG}/convert/retarget/hand_pose.py",
                "T[ok, :3, 3] = c[ok] + R_base_tool[ok] @",
                "T[ok, :3, 3] = c[ok] - R_base_tool[ok] @",
            ),
        ),
        (CONVENTIONS,),
    ),
    Mutation(
        "jaw-axis-thumb-index",
        "jaw axis back to the paper's thumb MCP → index MCP (runs along a real hand's fingers)",
        (
            (
                f"{PKG}/convert/retarget/hand_pose.py",
                'jaw_axis: Literal["knuckles", "thumb_index"] = "knuckles"',
                'jaw_axis: Literal["knuckles", "thumb_index"] = "thumb_index"',
            ),
        ),
        (CONVENTIONS,),
    ),
    Mutation(
        "thumb-base-mcp",
        "the thumb's direction starts at its MCP whatever thumb_base says (the default is the CMC)",
        (
            (
                f"{PKG}/convert/retarget/hand_pose.py",
                'thumb_base = THUMB_CMC if config.thumb_base == "cmc" else THUMB_MCP',
                "thumb_base = THUMB_MCP",
            ),
        ),
        ("tests/convert/retarget/test_hand_pose.py",),
    ),
    Mutation(
        "jaw-width-thumb-index",
        "the jaw line's length checked on thumb → index MCP whatever the jaw axis (a palm view with the "
        "thumb MCP on the index MCP loses its target)",
        (
            (
                f"{PKG}/convert/retarget/hand_pose.py",
                "width = np.where(valid[:, PINKY_MCP], knuckle_width, width)",
                "width = np.where(valid[:, PINKY_MCP], width, width)",
            ),
        ),
        ("tests/convert/retarget/test_hand_pose.py",),
    ),
    Mutation(
        "bones-ignored",
        "bone depths never chosen (a joint under the palm's edge keeps the occluder's depth)",
        (
            (
                f"{PKG}/convert/lift/fit.py",
                "candidates = np.concatenate([candidates, ends], axis=2)",
                "candidates = np.concatenate([candidates, ends[..., :0]], axis=2)",
            ),
        ),
        ("tests/convert/lift/test_fit.py",),
    ),
    Mutation(
        "skin-bone-away",
        "a bone running away from the camera (not towards it) hides its joint's skin",
        (
            (
                f"{PKG}/convert/lift/skin.py",
                "along = np.where(cos > 0.0,",
                "along = np.where(cos < 0.0,",
            ),
        ),
        ("tests/convert/lift/test_skin.py", "tests/convert/lift/test_fit.py"),
    ),
    Mutation(
        "skin-back-from-palm",
        "the back of the hand's offsets are applied when the palm faces the camera",
        (
            (
                f"{PKG}/convert/lift/skin.py",
                "return sure * np.clip(cos_back / config.back_full_cos, 0.0, 1.0)",
                "return sure * np.clip(-cos_back / config.back_full_cos, 0.0, 1.0)",
            ),
        ),
        ("tests/convert/lift/test_skin.py", "tests/convert/lift/test_fit.py"),
    ),
    Mutation(
        "skin-side-from-cmc",
        "the palmar side read from the thumb's CMC alone (MediaPipe puts it on either side of the palm)",
        (
            (
                f"{PKG}/convert/lift/skin.py",
                "p_cam_m[:, PALMAR_EVIDENCE] - wrist[:, None]",
                "p_cam_m[:, [1]] - wrist[:, None]",
            ),
        ),
        ("tests/convert/lift/test_skin.py",),
    ),
    Mutation(
        "skin-no-cap",
        "a bone seen along the ray hides its joint by any depth (no two-radii cap)",
        (
            (
                f"{PKG}/convert/lift/skin.py",
                "along = np.minimum(along, config.capsule_max_radii * radius)",
                "along = along",
            ),
        ),
        ("tests/convert/lift/test_skin.py",),
    ),
    Mutation(
        "band-hard-edge",
        "the consistency band's edges are steps again (a residual crossing one makes the landmark jump)",
        (
            (
                f"{PKG}/convert/lift/fit.py",
                "return np.clip(np.minimum(front, back), 0.0, 1.0)",
                "return np.where(np.isnan(front), np.nan, (np.minimum(front, back) >= 0.5).astype(float))",
            ),
        ),
        ("tests/convert/lift/test_fit.py",),
    ),
    Mutation(
        "bone-not-flat",
        "a bone gives candidates even when its samples do not lie on one surface",
        (
            (
                f"{PKG}/convert/lift/bones.py",
                "usable = np.isfinite(deviation) & (deviation <= flat_m)",
                "usable = np.isfinite(deviation)",
            ),
        ),
        ("tests/convert/lift/test_bones.py",),
    ),
    Mutation(
        "gripper-reversed",
        "gripper 0–100 reversed (100 = closed)",
        (
            (
                f"{PKG}/robot/so101.py",
                "return np.concatenate([arm, (g_norm * 100.0)[..., None]], axis=-1)",
                "return np.concatenate([arm, ((1.0 - g_norm) * 100.0)[..., None]], axis=-1)",
            ),
        ),
        (
            f"{E2E}::test_actions_match_the_ground_truth_trajectory",
            f"{UNITS_E2E}::test_written_actions_are_lerobots_reading_of_the_joint_angles",
            CONVENTIONS,
        ),
    ),
    Mutation(
        "degrees-zero-at-lower",
        "arm degrees zero at the lower limit, not mid-range",
        ((f"{PKG}/robot/so101.py", "arm = np.rad2deg(q_rad)", "arm = np.rad2deg(q_rad - lower[:5])"),),
        (
            f"{E2E}::test_actions_match_the_ground_truth_trajectory",
            f"{UNITS_E2E}::test_written_actions_are_lerobots_reading_of_the_joint_angles",
        ),
    ),
    Mutation(
        "paper-range-halved",
        "paper units: (a_norm − 0.5)·100 instead of ·200",
        (
            (
                f"{PKG}/robot/so101.py",
                "arm = ((q_rad - lower[:5]) / (upper[:5] - lower[:5]) - 0.5) * 200.0",
                "arm = ((q_rad - lower[:5]) / (upper[:5] - lower[:5]) - 0.5) * 100.0",
            ),
        ),
        (f"{E2E}::test_cli_replays_landmarks_with_the_paper_config", "tests/convert/test_units.py"),
    ),
    Mutation(
        "gap-backfill-next",
        "long gaps back-filled with the next action instead of holding the last",
        (
            (
                f"{PKG}/convert/actions.py",
                "last = np.maximum.accumulate(np.where(valid, np.arange(len(valid)), -1))",
                "last = np.minimum(np.minimum.accumulate(np.where(valid, np.arange(len(valid)), len(valid))"
                "[::-1])[::-1], idx[-1])",
            ),
        ),
        (UNITS_E2E,),
    ),
    Mutation(
        "gap-no-limit",
        "every gap bridged, whatever its length (max_gap_s ignored)",
        (
            (
                f"{PKG}/convert/retarget/gaps.py",
                "short = t_s[nxt] - t_s[prev] - period_s <= config.max_gap_s + 1e-9 * period_s",
                "short = np.ones(len(rows), dtype=bool)",
            ),
        ),
        (UNITS_E2E, "tests/convert/retarget/test_gaps.py"),
    ),
    Mutation(
        "held-count",
        "quality report counts held frames wrongly (only bridged ones)",
        (
            (
                f"{PKG}/convert/quality.py",
                "held_frames=int((keep & ~target).sum()),",
                "held_frames=int((keep & ~target & traj.bridged).sum()),",
            ),
        ),
        (UNITS_E2E,),
    ),
    Mutation(
        "bridge-weights-swapped",
        "gap interpolation weights swapped (runs backwards)",
        (
            (
                f"{PKG}/convert/retarget/gaps.py",
                "out[rows, cols] = (1.0 - w) * x0 + w * x1",
                "out[rows, cols] = w * x0 + (1.0 - w) * x1",
            ),
        ),
        ("tests/convert/retarget/test_gaps.py",),
    ),
    Mutation(
        "extrinsic-both-invert",
        "bag writer and reader both invert the depth→colour extrinsic",
        (
            (
                f"{PKG}/convert/recording/bag_writer.py",
                "self._transform(self.depth_to_color)",
                "self._transform(self.depth_to_color.inverse())",
            ),
            (
                f"{PKG}/convert/recording/bag_reader.py",
                "RigidTransform(R, np.array([t.x, t.y, t.z], dtype=np.float64))",
                "RigidTransform(R, np.array([t.x, t.y, t.z], dtype=np.float64)).inverse()",
            ),
        ),
        (EXTRINSICS, "tests/convert/recording/test_bag_reader.py -k round_trip"),
    ),
    Mutation(
        "extrinsic-both-transpose",
        "bag writer and reader both transpose the extrinsic rotation",
        (
            (
                f"{PKG}/convert/recording/bag_writer.py",
                "x, y, z, w = quaternion_xyzw(transform.R)",
                "x, y, z, w = quaternion_xyzw(transform.R.T)",
            ),
            (  # alternatives: the reader before / after main's refactor
                (
                    f"{PKG}/convert/recording/bag_reader.py",
                    "R = _rotation_from_quaternion(q.x, q.y, q.z, q.w)",
                    "R = _rotation_from_quaternion(q.x, q.y, q.z, q.w).T",
                ),
                (
                    f"{PKG}/convert/recording/bag_reader.py",
                    "R = rotation_from_quaternion(q.x, q.y, q.z, q.w)",
                    "R = rotation_from_quaternion(q.x, q.y, q.z, q.w).T",
                ),
            ),
        ),
        (EXTRINSICS, "tests/convert/recording/test_bag_reader.py -k round_trip"),
    ),
    Mutation(
        "depth-units-fixed",
        "depth units hard-coded to 1 mm (the reference code's mistake)",
        (
            (
                f"{PKG}/convert/recording/bag_reader.py",
                "self.depth_units_m = self._depth_units()",
                "self.depth_units_m = 0.001",
            ),
        ),
        ("tests/convert/recording/test_bag_reader.py -k round_trip",),
    ),
    Mutation(
        "gripper-offset-sign",
        "gripper offset +0.175 rad instead of −0.175",
        (
            (
                f"{PKG}/convert/retarget/gripper.py",
                'angle = phi + config.offset_rad if config.mode == "offset" else phi',
                'angle = phi - config.offset_rad if config.mode == "offset" else phi',
            ),
        ),
        ("tests/convert/retarget/test_gripper.py",),
    ),
    Mutation(
        "hysteresis-off",
        "binary gripper without its hysteresis band",
        ((f"{PKG}/convert/retarget/gripper.py", "half = 0.5 * config.binary_hysteresis_rad", "half = 0.0"),),
        ("tests/convert/retarget/test_gripper.py",),
    ),
    Mutation(
        "replay-ignores-use-degrees",
        "the replay teleoperator ignores use_degrees",
        (
            (
                f"{PKG}/robot/handshadow.py",
                "ActionUnits.DEGREES if config.use_degrees else ActionUnits.RANGE_M100_100",
                "ActionUnits.DEGREES",
            ),
        ),
        ("tests/robot/test_replay_units.py", "tests/robot/test_replay_real_bus.py -k expected_servo_ticks"),
    ),
    Mutation(
        "replay-no-step-cap",
        "the replay teleoperator ignores max_step",
        (
            (
                f"{PKG}/robot/handshadow.py",
                "target = self._last + np.clip(target - self._last, -self.config.max_step, "
                "self.config.max_step)",
                "target = target",
            ),
        ),
        ("tests/robot/test_handshadow_teleop.py",),
    ),
    Mutation(
        "replay-no-clamp",
        "the replay teleoperator's joint-limit clamp widened to ±1000",
        (
            (
                f"{PKG}/robot/handshadow.py",
                "self._low, self._high = action_limits(self.units)",
                "self._low, self._high = (action_limits(self.units)[0] - 1000.0, "
                "action_limits(self.units)[1] + 1000.0)",
            ),
        ),
        ("tests/robot/test_replay_units.py", "tests/robot/test_handshadow_teleop.py"),
    ),
    Mutation(
        "ik-tolerance-4x",
        "IK tol_m 1e-4 → 4e-4 (seen-frame max 0.33 mm: within the old 0.5 mm round-trip bounds)",
        ((f"{PKG}/robot/ik.py", "tol_m: float = 1e-4", "tol_m: float = 4e-4"),),
        ("tests/convert/test_retarget_roundtrip.py",),
    ),
    Mutation(
        "sim-physics-120hz",
        "preview / sim physics at 120 Hz instead of 240 Hz (tracking max 0.67°: within the old 1° bound)",
        ((f"{PKG}/robot/sim_config.py", "physics_hz: float = 240.0", "physics_hz: float = 120.0"),),
        ("tests/preview/test_preview.py -k mp4_has_every",),
    ),
    Mutation(
        "not-atomic",
        "a failed conversion leaves its partial dataset behind",
        (
            (  # alternatives: before / after main's dataset_root.py
                (
                    f"{PKG}/convert/dataset/dataset_writer.py",
                    "    except BaseException:\n        shutil.rmtree(staging, ignore_errors=True)",
                    "    except BaseException:\n        pass",
                ),
                (
                    f"{PKG}/convert/dataset/dataset_root.py",
                    "err.written):\n            shutil.rmtree(path, ignore_errors=True)",
                    "err.written):\n            pass",
                ),
            ),
        ),
        (f"{E2E} -k leave",),
    ),
    Mutation(
        "state-is-action",
        "observation.state is the action itself, not the previous action",
        (
            (
                f"{PKG}/convert/dataset/writer_child.py",
                "state = np.vstack([action[:1], action[:-1]])",
                "state = action",
            ),
        ),
        (f"{E2E}::test_actions_match_the_ground_truth_trajectory",),
    ),
)


def _copy_tree(dst: Path) -> None:
    ignore = shutil.ignore_patterns(
        ".git", ".venv", "__pycache__", "outputs", "*.egg-info", ".pytest_cache", ".ruff_cache"
    )
    shutil.copytree(REPO, dst, ignore=ignore, symlinks=True)


def _pytest(copy: Path, selections: list[str]) -> tuple[int, list[str], float]:
    """Run pytest in ``copy`` on the selections; returns (exit code, failed test ids, seconds)."""
    failed: list[str] = []
    code, t0 = 0, time.perf_counter()
    env = {
        **os.environ,
        "PYTHONPATH": str(copy),
        "HF_HUB_OFFLINE": "1",
        "HF_DATASETS_OFFLINE": "1",
        "HANDSHADOW_SHARED": os.environ.get("HANDSHADOW_SHARED", str(REPO.parent / "shared")),
    }
    for selection in selections:
        args = selection.split(" -k ")
        cmd = [sys.executable, "-m", "pytest", "-q", "-rf", "-p", "no:cacheprovider", args[0]]
        if len(args) > 1:
            cmd += ["-k", args[1]]
        proc = subprocess.run(cmd, cwd=copy, env=env, capture_output=True, text=True, timeout=1800)
        code = max(code, proc.returncode)
        failed += re.findall(r"^FAILED (.+?)(?: - .*)?$", proc.stdout, flags=re.MULTILINE)
        if proc.returncode not in (0, 1):
            failed.append(f"{args[0]} (pytest exit {proc.returncode})")
    return code, failed, time.perf_counter() - t0


def _alternatives(patch: tuple) -> tuple[tuple[str, str, str], ...]:
    return patch if isinstance(patch[0], tuple) else (patch,)


def _apply(copy: Path, mutation: Mutation) -> dict[Path, str]:
    originals: dict[Path, str] = {}
    for patch in mutation.patches:
        for file, old, new in _alternatives(patch):
            path = copy / file
            if path.is_file() and path.read_text().count(old) == 1:
                originals.setdefault(path, path.read_text())
                path.write_text(path.read_text().replace(old, new))
                break
        else:
            raise SystemExit(f"mutation {mutation.name}: {patch!r} does not occur exactly once; update it")
    return originals


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", default=None, help="mutation names to run (default: all)")
    parser.add_argument("--markdown", type=Path, default=None, help="also write the table to this file")
    parser.add_argument("--no-baseline", action="store_true", help="skip the unmutated run")
    args = parser.parse_args(argv)
    mutations = [m for m in MUTATIONS if args.only is None or m.name in args.only]
    rows = []
    with tempfile.TemporaryDirectory(prefix="mutation_check-") as tmp:
        copy = Path(tmp) / "repo"
        _copy_tree(copy)
        if not args.no_baseline:
            selections = sorted({s for m in mutations for s in m.tests})
            code, failed, seconds = _pytest(copy, selections)
            print(f"baseline: {len(selections)} selections, exit {code}, {seconds:.0f} s", flush=True)
            if failed or code:
                print("baseline fails; fix the suite first:\n  " + "\n  ".join(failed))
                return 2
        for m in mutations:
            originals = _apply(copy, m)
            try:
                code, failed, seconds = _pytest(copy, list(m.tests))
            finally:
                for path, text in originals.items():
                    path.write_text(text)
            caught = bool(failed) or code != 0
            rows.append((m, caught, failed, seconds))
            print(
                f"{m.name:28s} {'caught' if caught else 'NOT CAUGHT'} ({seconds:.0f} s) "
                f"{', '.join(failed[:3])}",
                flush=True,
            )
    lines = ["| # | planted error | file | caught | by (failing tests) |", "|---|---|---|---|---|"]
    for k, (m, caught, failed, _) in enumerate(rows, 1):
        files = ", ".join(
            sorted({Path(p[0][0] if isinstance(p[0], tuple) else p[0]).name for p in m.patches})
        )
        by = "<br>".join(f.replace("tests/", "") for f in failed[:4]) + (
            f" (+{len(failed) - 4})" if len(failed) > 4 else ""
        )
        lines.append(
            f"| {k} | {m.what} (`{m.name}`) | {files} | {'yes' if caught else '**no**'} | {by or '—'} |"
        )
    table = "\n".join(lines)
    print(table)
    if args.markdown:
        args.markdown.write_text(table + "\n")
    return 0 if all(caught for _, caught, _, _ in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
