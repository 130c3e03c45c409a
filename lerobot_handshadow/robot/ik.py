"""Prioritised damped-least-squares IK for a 5-joint arm (any ``SerialChain``).

Task levels, each solved in the null space of the ones above (damped pseudo-inverses):

1. tool position (base frame, m) — exact when reachable;
2. approach direction (tool z): what the arm can reach of it once the position is fixed, i.e. the
   requested approach projected onto the reachable directions;
3. roll about the approach (angle of the requested x/y axes in the tool's xy plane);
4. posture: the freedom left (directions the orientation hardly depends on) stays near the anchor
   (the previous frame), instead of drifting far for a negligible orientation gain.

Joint limits hold inside the solver: a joint at a limit whose step would push it out is dropped for
that iteration (active set, per level: the position level keeps joints only lower levels push out),
and every iterate is clipped, so no result ever leaves the limits. Unreachable positions converge to
the nearest reachable point (Sugihara's error-dependent damping) and are flagged per frame; a trust
radius halves after any step that made things worse. Targets below ``z_min_m`` are raised to it and
flagged. Singular configurations (arm stretched, wrist above the base) stay finite through damping.
A problem stops once its position is met and its last step did what the linearisation predicted,
so a warm-started frame usually needs one step. Everything is vectorised over N independent
problems; trajectories are warm-started along time (keyframes in order, the frames between them in
one batch from interpolated neighbours), which keeps the elbow and roll branch.
"""

from __future__ import annotations

import functools
import itertools
import logging
from dataclasses import dataclass, fields

import numpy as np

from lerobot_handshadow.robot.kinematics import SerialChain

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class IKConfig:
    """Solver parameters (units in the names)."""

    max_iters: int = 100
    """Iteration cap per frame."""
    tol_m: float = 1e-4
    """Position residual below which the position task counts as met."""
    step_tol_rad: float = 1e-3
    """Converged once the next joint step would be below this with the position within ``tol_m`` (or no
    longer improving: stalled at the nearest reachable point); that last small step is not taken."""
    damping_m: float = 1e-3
    """Position-level damping λ (m): keeps steps bounded near singularities (arm stretched, wrist above
    the base)."""
    error_damping: float = 0.5
    """Adds ``error_damping · |position error|`` to λ: large far from / beyond reach, ~0 at convergence."""
    orientation_weight: float = 1.0
    """Gain of the approach and roll levels in [0, 1]; 0 solves for position only."""
    orientation_damping: float = 0.05
    """Damping of the approach and roll levels (dimensionless, like the angular Jacobian)."""
    posture_gain: float = 0.3
    """Gain in [0, 1] pulling the joints left free by all tasks towards the anchor (previous frame);
    higher holds weakly determined directions steadier, lower couples frames less."""
    max_step_rad: float = 0.3
    """Largest joint change per iteration (initial trust radius; it halves after a step that made the
    errors worse and grows back after one that helped)."""
    reach_tol_m: float = 1e-3
    """A frame is ``reachable`` when its final position error is at most this."""
    extrapolate_seed: bool = True
    """Trajectories: seed each keyframe at constant joint velocity from the two previous ones (the
    posture level still pulls towards the previous one); fewer iterations."""
    keyframe_stride: int = 8
    """Trajectories: every this many frames one is solved after the other (warm start); the frames in
    between are then solved in one vectorised batch from interpolated neighbours. 1 = all in turn."""
    z_min_m: float | None = 0.05
    """Targets below this base-frame height are raised to it (``clamped_to_floor``); None disables."""

    def __post_init__(self) -> None:
        if self.max_iters < 1 or self.keyframe_stride < 1:
            raise ValueError(
                f"IKConfig.max_iters and keyframe_stride must be ≥ 1, got {self.max_iters} and "
                f"{self.keyframe_stride}"
            )
        if not 0.0 <= self.orientation_weight <= 1.0:
            raise ValueError(
                f"IKConfig.orientation_weight must be in [0, 1], got {self.orientation_weight}"
            )
        if self.damping_m <= 0.0 or self.orientation_damping <= 0.0:
            raise ValueError("IKConfig.damping_m and orientation_damping must be > 0")


@dataclass(frozen=True)
class IKResult:
    """One solved frame."""

    q_rad: np.ndarray
    """(n,) joint angles, always within the chain's limits."""
    position_error_m: float
    """Distance from the achieved tool point to the (floor-clamped) target."""
    orientation_error_rad: float
    """Geodesic angle between the achieved and requested tool orientation."""
    approach_error_rad: float
    """Angle between achieved and requested approach (tool z) directions."""
    reachable: bool
    """Position met within ``reach_tol_m``."""
    clamped_to_floor: bool
    """The target was below ``z_min_m`` and was raised to it."""
    iterations: int


@dataclass(frozen=True)
class IKBatchResult:
    """N solved frames (arrays with a leading N axis). Unsolved frames (``solved`` False) hold NaN."""

    q_rad: np.ndarray
    position_error_m: np.ndarray
    orientation_error_rad: np.ndarray
    approach_error_rad: np.ndarray
    reachable: np.ndarray
    clamped_to_floor: np.ndarray
    iterations: np.ndarray
    solved: np.ndarray
    """Frames that had a target (trajectory input ``valid``)."""

    def __getitem__(self, k: int) -> IKResult:
        return IKResult(
            q_rad=self.q_rad[k], position_error_m=float(self.position_error_m[k]),
            orientation_error_rad=float(self.orientation_error_rad[k]),
            approach_error_rad=float(self.approach_error_rad[k]), reachable=bool(self.reachable[k]),
            clamped_to_floor=bool(self.clamped_to_floor[k]), iterations=int(self.iterations[k]),
        )


# Hot-loop helpers: numpy calls on 3×3 / 3×5 arrays cost microseconds each, so everything below is
# written as few whole-array operations (no np.linalg, einsum or np.cross on tiny arrays).
_C1, _C2 = np.array([1, 2, 0]), np.array([2, 0, 1])
_I2, _I3 = np.eye(2), np.eye(3)
_TILT_ROWS, _TILT_SIGN = np.array([1, 0]), np.array([[-1.0], [1.0]])


@functools.cache
def _eye(n: int) -> np.ndarray:
    return np.eye(n)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product along the last axis of (..., 3) arrays."""
    return a[..., _C1] * b[..., _C2] - a[..., _C2] * b[..., _C1]


def _inv_sym3(M: np.ndarray) -> np.ndarray:
    """Inverse of symmetric positive-definite (..., 3, 3) matrices by the adjugate."""
    adj = _cross(M[..., _C1, :], M[..., _C2, :])  # rows r1×r2, r2×r0, r0×r1 = adj(M) (M symmetric)
    return adj / (M[..., :1, :] * adj[..., :1, :]).sum(axis=-1, keepdims=True)


def _inv_sym2(S: np.ndarray) -> np.ndarray:
    """Inverse of symmetric positive-definite (N, 2, 2) matrices (Cayley–Hamilton)."""
    a, b, d = S[:, 0, 0], S[:, 0, 1], S[:, 1, 1]
    return ((a + d)[:, None, None] * _I2 - S) / (a * d - b * b)[:, None, None]


@dataclass
class _Evaluation:
    """FK, task errors and Jacobians at the current iterate of each active problem."""

    e_p: np.ndarray
    """(N, 3, 1) position error, base frame (m)."""
    e_a: np.ndarray
    """(N, 2, 1) rotation vector about tool x, y turning the achieved approach onto the requested one."""
    e_r: np.ndarray
    """(N, 1, 1) roll about the approach: angle of the requested x/y axes in the tool's xy plane."""
    R_rel: np.ndarray
    """(N, 3, 3) requested orientation in tool coordinates."""
    J_p: np.ndarray
    """(N, 3, n) position Jacobian, base frame."""
    J_o: np.ndarray
    """(N, 3, n) angular Jacobian in tool coordinates."""


def _evaluate(chain: SerialChain, q: np.ndarray, p_t: np.ndarray, R_t: np.ndarray) -> _Evaluation:
    T, p_joints, w = chain.frames(q)
    R = T[:, :3, :3]
    R_rel = R.transpose(0, 2, 1) @ R_t  # requested axes in tool coordinates
    tilt = R_rel[:, _TILT_ROWS, 2:] * _TILT_SIGN  # (−v, u): tool z × requested approach
    sin = np.sqrt((tilt * tilt).sum(axis=1, keepdims=True))
    approach = np.arctan2(sin, R_rel[:, 2:, 2:])
    roll = np.arctan2(R_rel[:, 1:2, :1] - R_rel[:, :1, 1:2], R_rel[:, :1, :1] + R_rel[:, 1:2, 1:2])
    return _Evaluation(
        e_p=p_t - T[:, :3, 3:],
        e_a=tilt * (approach / np.maximum(sin, 1e-12)),
        e_r=roll,
        R_rel=R_rel,
        J_p=_cross(w, T[:, None, :3, 3] - p_joints).transpose(0, 2, 1),
        J_o=(w @ R).transpose(0, 2, 1),
    )


def _prioritised_step(
    ev: _Evaluation, d: np.ndarray, lam_p2: np.ndarray, lam_o2: float, config: IKConfig,
    free_p: np.ndarray | None = None, free_o: np.ndarray | None = None, position_only: bool = False,
) -> np.ndarray:
    """Joint step (N, n, 1) for the task levels. ``d`` (N, n, 1) is the offset from the posture anchor,
    ``lam_p2`` (N, 1, 1) and ``lam_o2`` the squared position / orientation damping. Joints with
    ``free_p`` (N, 1, n) False are locked for the position level, those with ``free_o`` False (a
    superset) also for the lower levels."""
    J_p = ev.J_p if free_p is None else ev.J_p * free_p
    J_pT = J_p.transpose(0, 2, 1)
    JJt = J_p @ J_pT
    if position_only or config.orientation_weight == 0.0:
        return J_pT @ (_inv_sym3(JJt + lam_p2 * _I3) @ ev.e_p)
    # Two damped systems at once: the step's (large far from / beyond reach) and a lightly damped one
    # for the null-space projector, so lower levels never move the tool point.
    eye_n = _eye(J_p.shape[2])
    if free_o is None:
        J_n, JJt_n, keep = J_p, JJt, eye_n
        J_o = ev.J_o
    else:
        J_n = ev.J_p * free_o
        JJt_n = J_n @ J_n.transpose(0, 2, 1)
        keep = eye_n * free_o
        J_o, d = ev.J_o * free_o, d * free_o.transpose(0, 2, 1)
    M = np.stack([JJt + lam_p2 * _I3, JJt_n + config.damping_m**2 * _I3], axis=1)
    inv = _inv_sym3(M)
    dq = J_pT @ (inv[:, 0] @ ev.e_p)
    N1 = keep - J_n.transpose(0, 2, 1) @ inv[:, 1] @ J_n
    J_a, J_r = J_o[:, :2], J_o[:, 2:]
    A2 = J_a @ N1
    A2T = A2.transpose(0, 2, 1)
    X2 = N1 @ A2T @ _inv_sym2(A2 @ A2T + lam_o2 * _I2)
    dq = dq + X2 @ (config.orientation_weight * ev.e_a - J_a @ dq)
    N2 = N1 - X2 @ A2
    A3 = J_r @ N2
    X3 = (N2 @ A3.transpose(0, 2, 1)) / ((A3 * A3).sum(axis=2, keepdims=True) + lam_o2)
    dq = dq + X3 * (config.orientation_weight * ev.e_r - J_r @ dq)
    # Posture: whatever freedom is left (directions the orientation barely depends on, σ ≲ damping) is
    # pulled towards the anchor.
    return dq - config.posture_gain * ((N2 - X3 @ A3) @ (d + dq))


def _solve(
    chain: SerialChain, T_t: np.ndarray, q0: np.ndarray, config: IKConfig, q_anchor: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Iterate N problems from seeds ``q0`` (N, n); the posture level pulls towards ``q_anchor``
    (default: the seeds). A problem stops when its position is met and its last step did what the
    linearisation predicted (the next one would be negligible), or when its next step would be below
    ``step_tol_rad`` with the position met or no longer improving (nearest reachable point); that
    step is then not taken. Returns q (N, n) and, at that q, position error (N,), cosine of the
    orientation error (N,), approach error (N,), and the number of steps taken (N,)."""
    lo, hi = chain.lower_rad, chain.upper_rad
    N = len(q0)
    q = np.minimum(np.maximum(q0, lo), hi)
    anchor = q.copy() if q_anchor is None else np.asarray(q_anchor, dtype=np.float64)
    qa, p_ta, R_ta = q, T_t[:, :3, 3:], T_t[:, :3, :3]
    pos_err, cos_ori, app_err = np.empty(N), np.empty(N), np.empty(N)
    iterations = np.zeros(N, dtype=np.int64)
    active = np.arange(N)
    tol_m2, stall_rad = config.tol_m**2, 0.1 * config.step_tol_rad
    lam_o2 = config.orientation_damping**2
    radius = np.full((N, 1), config.max_step_rad)
    e2_prev, o_prev = np.full(N, np.inf), np.full(N, np.inf)
    predicted: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    ev = _evaluate(chain, qa, p_ta, R_ta)
    for it in range(config.max_iters + 1):
        e2 = (ev.e_p * ev.e_p).sum(axis=(1, 2))
        o = (ev.e_a * ev.e_a).sum(axis=(1, 2)) + ev.e_r[:, 0, 0] ** 2
        done = e2 < tol_m2
        if predicted is not None and config.orientation_weight > 0.0:
            pred_p, pred_a, pred_r = predicted
            done &= (np.abs(ev.e_p - pred_p).max(axis=(1, 2)) < config.tol_m) & (
                np.maximum(np.abs(ev.e_a - pred_a).max(axis=(1, 2)), np.abs(ev.e_r - pred_r)[:, 0, 0])
                < config.step_tol_rad
            )
        elif config.orientation_weight > 0.0:
            done[:] = False
        if it == config.max_iters:
            done[:] = True
        if done.any():
            _record(ev, active[done], done, pos_err, cos_ori, app_err)
            go = ~done
            if not go.any():
                break
            active, qa, anchor, p_ta, R_ta = active[go], qa[go], anchor[go], p_ta[go], R_ta[go]
            o_prev, e2_prev, radius, e2, o = o_prev[go], e2_prev[go], radius[go], e2[go], o[go]
            ev = _Evaluation(*(getattr(ev, f.name)[go] for f in fields(_Evaluation)))
        # Trust region: a step that made the position (beyond noise) or the orientation worse trusted the
        # linearisation too far (near singular / weakly determined directions): halve the step radius;
        # grow it again after a step that helped. Ends period-2 cycles between two configurations.
        worse = (e2 > 1.0001 * e2_prev + 1e-2 * tol_m2) | ((o > o_prev) & (e2 <= e2_prev))
        radius = np.where(worse[:, None], 0.5 * radius, np.minimum(1.5 * radius, config.max_step_rad))
        no_progress = e2 > 0.998 * e2_prev  # the position got < 0.1 % closer with the last step
        e2_prev, o_prev = e2, o
        # Sugihara's error-dependent position damping: bounded steps far from / beyond reach.
        lam_p2 = ((config.damping_m + config.error_damping * np.sqrt(e2)) ** 2)[:, None, None]
        d = (qa - anchor)[:, :, None]
        dq = _prioritised_step(ev, d, lam_p2, lam_o2, config)[:, :, 0]
        at_lo, at_hi = qa <= lo, qa >= hi
        pushing = (at_lo & (dq < 0.0)) | (at_hi & (dq > 0.0))
        if pushing.any():
            # Active set per level: the position level drops only the joints its own step pushes out of
            # their limits; the lower levels also drop those the full step pushes out.
            dq_p = _prioritised_step(ev, d, lam_p2, lam_o2, config, position_only=True)[:, :, 0]
            free_p = ~((at_lo & (dq_p < 0.0)) | (at_hi & (dq_p > 0.0)))
            free_o = free_p & ~pushing
            free_p, free_o = free_p[:, None, :], free_o[:, None, :]
            dq = _prioritised_step(ev, d, lam_p2, lam_o2, config, free_p, free_o)[:, :, 0]
        biggest = np.abs(dq).max(axis=1, keepdims=True)
        dq *= np.minimum(1.0, radius / (biggest + 1e-300))
        # Shorten the step to where the first joint reaches the limit it heads for: clipping that joint
        # alone would break the coordination the levels' null spaces rely on (the tool point jumps).
        # Joints at that limit, or within ``stall_rad`` of it, are clipped instead (the active set has
        # dropped those it pushes; a step shortened to that last sliver would stall short of the limit).
        room = np.where(dq > 0.0, hi - qa, lo - qa)
        heading = (dq != 0.0) & (np.abs(room) >= stall_rad)
        reach = np.where(heading, room / np.where(heading, dq, 1.0), np.inf).min(axis=1, keepdims=True)
        q_new = np.minimum(np.maximum(qa + dq * np.minimum(1.0, reach), lo), hi)
        step = q_new - qa
        moved = np.abs(step).max(axis=1)
        settled = (moved < config.step_tol_rad) & ((e2 < tol_m2) | no_progress | (moved < stall_rad))
        if settled.any():  # the next step would be negligible: stop here, without taking it
            _record(ev, active[settled], settled, pos_err, cos_ori, app_err)
            go = ~settled
            if not go.any():
                break
            active, q_new, step, anchor, p_ta, R_ta = (
                active[go], q_new[go], step[go], anchor[go], p_ta[go], R_ta[go])
            o_prev, e2_prev, radius = o_prev[go], e2_prev[go], radius[go]
            ev = _Evaluation(*(getattr(ev, f.name)[go] for f in fields(_Evaluation)))
        # What the linearisation says the errors will be after this step.
        step = step[:, :, None]
        turn = ev.J_o @ step
        predicted = (ev.e_p - ev.J_p @ step, ev.e_a - turn[:, :2], ev.e_r - turn[:, 2:])
        q[active] = qa = q_new
        iterations[active] += 1
        ev = _evaluate(chain, qa, p_ta, R_ta)
    return q, pos_err, cos_ori, app_err, iterations


def _record(
    ev: _Evaluation, index: np.ndarray, rows: np.ndarray, pos_err: np.ndarray, cos_ori: np.ndarray,
    app_err: np.ndarray,
) -> None:
    """Store the final errors of problems ``index`` (rows ``rows`` of ``ev``)."""
    e_p, R_rel = ev.e_p[rows], ev.R_rel[rows]
    pos_err[index] = np.sqrt((e_p * e_p).sum(axis=(1, 2)))
    cos_ori[index] = (np.trace(R_rel, axis1=1, axis2=2) - 1.0) * 0.5
    app_err[index] = np.arccos(np.clip(R_rel[:, 2, 2], -1.0, 1.0))


def _validated(
    chain: SerialChain, T_targets: np.ndarray, q_seed_rad: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    T_t = np.array(T_targets, dtype=np.float64)
    if T_t.ndim != 3 or T_t.shape[1:] != (4, 4):
        raise ValueError(f"T_targets must have shape (N, 4, 4), got {T_t.shape}")
    if not np.isfinite(T_t).all():
        raise ValueError("T_targets contain NaN/inf: pass only frames that have a target")
    seed = np.asarray(q_seed_rad, dtype=np.float64)
    if seed.ndim == 1:
        seed = np.broadcast_to(seed, (len(T_t), len(seed)))
    if seed.shape != (len(T_t), chain.n_joints) or not np.isfinite(seed).all():
        raise ValueError(
            f"q_seed_rad must be finite with shape ({chain.n_joints},) or (N, {chain.n_joints}), "
            f"got {seed.shape}"
        )
    return T_t, seed


def _run(
    chain: SerialChain, T_t: np.ndarray, seed: np.ndarray, config: IKConfig, anchor: np.ndarray | None = None
) -> IKBatchResult:
    """Floor rule, solve, results (``T_t`` is modified in place by the floor rule)."""
    clamped = np.zeros(len(T_t), dtype=bool)
    if config.z_min_m is not None:
        clamped = T_t[:, 2, 3] < config.z_min_m
        T_t[clamped, 2, 3] = config.z_min_m
    q, position_error_m, cos_ori, approach_error_rad, iterations = _solve(chain, T_t, seed, config, anchor)
    return IKBatchResult(
        q_rad=q, position_error_m=position_error_m,
        orientation_error_rad=np.arccos(np.clip(cos_ori, -1.0, 1.0)),
        approach_error_rad=approach_error_rad, reachable=position_error_m <= config.reach_tol_m,
        clamped_to_floor=clamped, iterations=iterations, solved=np.ones(len(T_t), dtype=bool),
    )


def solve_ik_batch(
    chain: SerialChain, T_targets: np.ndarray, q_seed_rad: np.ndarray, config: IKConfig = IKConfig()
) -> IKBatchResult:
    """Independent targets ``T_targets`` (N, 4, 4), seeds (n,) or (N, n) → vectorised solutions."""
    T_t, seed = _validated(chain, T_targets, q_seed_rad)
    return _run(chain, T_t, seed, config)


def solve_ik(
    chain: SerialChain, T_target: np.ndarray, q_seed_rad: np.ndarray, config: IKConfig = IKConfig()
) -> IKResult:
    """One target pose (4, 4) in the base frame from seed ``q_seed_rad`` (n,) (the previous frame)."""
    T_target = np.asarray(T_target, dtype=np.float64)
    if T_target.shape != (4, 4):
        raise ValueError(f"T_target must be a 4×4 pose, got shape {T_target.shape}")
    return solve_ik_batch(chain, T_target[None], np.asarray(q_seed_rad, dtype=np.float64), config)[0]


def solve_ik_trajectory(
    chain: SerialChain, T_targets: np.ndarray, valid: np.ndarray, q_seed_rad: np.ndarray,
    config: IKConfig = IKConfig(),
) -> IKBatchResult:
    """A recording: targets (T, 4, 4) with ``valid`` (T,), warm-started along time (the first frame from
    ``q_seed_rad``), which keeps the elbow and roll branch. Every ``keyframe_stride``-th frame of each
    run of valid frames is solved in order, seeded by the previous keyframe (extrapolated at constant
    joint velocity when ``extrapolate_seed``); the frames in between are then solved together, each
    seeded (and its posture anchored) by interpolating its two keyframes' solutions. Frames without a
    target are NaN / not solved."""
    valid = np.asarray(valid, dtype=bool)
    if valid.ndim != 1 or np.shape(T_targets)[:1] != valid.shape:
        raise ValueError(
            f"expected targets (T, 4, 4) and valid (T,), got {np.shape(T_targets)} and {valid.shape}"
        )
    frames_valid = np.flatnonzero(valid)
    seed0 = np.asarray(q_seed_rad, dtype=np.float64)
    T_valid, _ = _validated(chain, np.asarray(T_targets)[frames_valid], seed0)
    T_all = np.zeros((len(valid), 4, 4))
    T_all[frames_valid] = T_valid
    n_frames, nan = len(valid), np.full(len(valid), np.nan)
    out = IKBatchResult(
        q_rad=np.full((n_frames, chain.n_joints), np.nan), position_error_m=nan.copy(),
        orientation_error_rad=nan.copy(), approach_error_rad=nan.copy(),
        reachable=np.zeros(n_frames, dtype=bool), clamped_to_floor=np.zeros(n_frames, dtype=bool),
        iterations=np.zeros(n_frames, dtype=np.int64), solved=valid.copy(),
    )
    per_frame = [f.name for f in fields(IKBatchResult) if f.name != "solved"]

    def store(frames: np.ndarray, r: IKBatchResult) -> None:
        for name in per_frame:
            getattr(out, name)[frames] = getattr(r, name)

    previous, previous_t = seed0[None], -1
    before, before_t = previous, -1
    keyframes, between = [], []
    for start, stop in _runs(valid):
        keys = np.unique(np.r_[np.arange(start, stop, config.keyframe_stride), stop - 1])
        for t in keys:
            seed = previous
            if config.extrapolate_seed and before_t >= start:  # two earlier keyframes in this run
                seed = previous + (previous - before) * ((t - previous_t) / (previous_t - before_t))
            r = _run(chain, T_all[t : t + 1], seed, config, anchor=previous)
            store(np.array([t]), r)
            before, before_t, previous, previous_t = previous, previous_t, r.q_rad, int(t)
        keyframes.append(keys)
        between += [np.arange(k0 + 1, k1) for k0, k1 in itertools.pairwise(keys)]
    frames = np.concatenate(between) if between else np.zeros(0, dtype=np.int64)
    if frames.size:
        keys = np.concatenate(keyframes)
        after = np.searchsorted(keys, frames)
        t0, t1 = keys[after - 1], keys[after]
        w = ((frames - t0) / (t1 - t0))[:, None]
        seed = (1.0 - w) * out.q_rad[t0] + w * out.q_rad[t1]
        store(frames, _run(chain, T_all[frames], seed, config, anchor=seed))
    unreachable = int((valid & ~out.reachable).sum())
    logger.debug("IK: %d/%d frames solved, %d unreachable", valid.sum(), n_frames, unreachable)
    return out


def _runs(valid: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` of each run of True in ``valid``."""
    edges = np.diff(np.concatenate(([0], valid.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))
