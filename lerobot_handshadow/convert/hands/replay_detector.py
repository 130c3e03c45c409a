"""Landmark files: save detections once, replay them as a :class:`HandDetector`.

A recording can then be retargeted again without re-running the detector, and tests can
inject ground truth (e.g. flipped labels, dropped frames). Two formats, chosen by suffix.

JSON (``.json``)::

    {"format": "lerobot_handshadow.landmarks", "version": 1,
     "frames": [{"index": 0, "t_s": 0.0,
                 "hands": [{"uv_px": [[u, v], ... 21 rows],   # float pixels, origin = centre of
                            "presence": [p0, ... p20],         #   the top-left pixel
                            "handedness": "Right",             # anatomical, non-mirrored image
                            "score": 0.98,
                            "z_rel": [z0, ... z20] or null,
                            "p_world_m": [[x, y, z], ... 21 rows] or null}]}, ...]}

NPZ (``.npz``), F frames and N hands in all, hands stored flat:

* ``t_s`` (F,) float64 s, ``index`` (F,) int64 frame indices;
* ``hand_frame`` (N,) int64: row of ``t_s`` each hand belongs to;
* ``uv_px`` (N, 21, 2) float64 px, ``presence`` (N, 21) float64, ``handedness`` (N,) str
  (``"Left"`` / ``"Right"``), ``score`` (N,) float64, ``z_rel`` (N, 21) float64 (NaN if none),
  ``p_world_m`` (N, 21, 3) float64 m (NaN if none);
* ``format`` / ``version`` as in JSON.

``p_world_m`` (the detector's metric 3-D hand, ``HandDetection.p_world_m``) is optional in both
formats: files written before it existed load with ``p_world_m = None``.

Lookup: :meth:`ReplayDetector.detect` returns the hands of the stored frame nearest to ``t_s``
when it lies within half a frame period (the median spacing of the stored ``t_s``), else none.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lerobot_handshadow.convert.hands.detector import HandDetector
from lerobot_handshadow.types import NUM_LANDMARKS, HandDetection

FORMAT = "lerobot_handshadow.landmarks"
VERSION = 1
_SUFFIXES = (".json", ".npz")


def _check_suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in _SUFFIXES:
        raise ValueError(f"landmark file {path} must end in .json or .npz, got {suffix!r}")
    return suffix


def _hand_from_arrays(
    path: Path, where: str, uv_px: object, presence: object, handedness: object, score: object, z_rel: object,
    p_world_m: object = None,
) -> HandDetection:
    uv = np.asarray(uv_px, dtype=np.float64)
    pres = np.asarray(presence, dtype=np.float64)
    if uv.shape != (NUM_LANDMARKS, 2) or pres.shape != (NUM_LANDMARKS,):
        raise ValueError(
            f"{path}: {where} needs uv_px ({NUM_LANDMARKS}, 2) and presence ({NUM_LANDMARKS},), "
            f"got {uv.shape} and {pres.shape}"
        )
    if handedness not in ("Left", "Right"):
        raise ValueError(f"{path}: {where} has handedness {handedness!r}, expected 'Left' or 'Right'")
    z = None if z_rel is None else np.asarray(z_rel, dtype=np.float64)
    if z is not None and np.isnan(z).all():
        z = None
    world = None if p_world_m is None else np.asarray(p_world_m, dtype=np.float64)
    if world is not None and world.shape != (NUM_LANDMARKS, 3):
        raise ValueError(f"{path}: {where} needs p_world_m ({NUM_LANDMARKS}, 3), got {world.shape}")
    if world is not None and np.isnan(world).all():
        world = None
    return HandDetection(uv_px=uv, presence=pres, handedness=str(handedness), score=float(score), z_rel=z,
                         p_world_m=world)


def save_detections(
    path: str | Path,
    t_s: Sequence[float] | np.ndarray,
    detections_per_frame: Sequence[Sequence[HandDetection]],
) -> Path:
    """Write the hands detected at each frame time ``t_s`` (s) to ``path`` (``.json`` or ``.npz``)."""
    path = Path(path)
    suffix = _check_suffix(path)
    t = np.asarray(t_s, dtype=np.float64)
    if t.ndim != 1 or len(t) != len(detections_per_frame):
        raise ValueError(
            f"save_detections needs one list of hands per frame time: {t.shape} times, "
            f"{len(detections_per_frame)} frames"
        )
    if len(t) > 1 and np.any(np.diff(t) <= 0.0):
        raise ValueError(f"save_detections: t_s must increase strictly (writing {path})")
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".json":
        frames = [
            {
                "index": i,
                "t_s": float(t[i]),
                "hands": [
                    {
                        "uv_px": d.uv_px.tolist(),
                        "presence": d.presence.tolist(),
                        "handedness": d.handedness,
                        "score": float(d.score),
                        "z_rel": None if d.z_rel is None else d.z_rel.tolist(),
                        "p_world_m": None if d.p_world_m is None else d.p_world_m.tolist(),
                    }
                    for d in hands
                ],
            }
            for i, hands in enumerate(detections_per_frame)
        ]
        path.write_text(json.dumps({"format": FORMAT, "version": VERSION, "frames": frames}))
        return path
    hands = [(i, d) for i, frame in enumerate(detections_per_frame) for d in frame]
    nan21 = np.full(NUM_LANDMARKS, np.nan)
    np.savez_compressed(
        path,
        format=np.array(FORMAT),
        version=np.array(VERSION),
        t_s=t,
        index=np.arange(len(t), dtype=np.int64),
        hand_frame=np.array([i for i, _ in hands], dtype=np.int64),
        uv_px=np.array([d.uv_px for _, d in hands], dtype=np.float64).reshape(-1, NUM_LANDMARKS, 2),
        presence=np.array([d.presence for _, d in hands], dtype=np.float64).reshape(-1, NUM_LANDMARKS),
        handedness=np.array([d.handedness for _, d in hands], dtype="<U5"),
        score=np.array([d.score for _, d in hands], dtype=np.float64),
        z_rel=np.array([nan21 if d.z_rel is None else d.z_rel for _, d in hands]).reshape(-1, NUM_LANDMARKS),
        p_world_m=np.array(
            [np.full((NUM_LANDMARKS, 3), np.nan) if d.p_world_m is None else d.p_world_m for _, d in hands]
        ).reshape(-1, NUM_LANDMARKS, 3),
    )
    return path


def load_detections(path: str | Path) -> tuple[np.ndarray, list[list[HandDetection]]]:
    """Read a landmark file: ``(t_s (F,) s, hands per frame)``."""
    path = Path(path)
    suffix = _check_suffix(path)
    if not path.is_file():
        raise FileNotFoundError(f"landmark file {path} does not exist")
    if suffix == ".json":
        data = json.loads(path.read_text())
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise ValueError(f"{path} is not a landmark file: expected 'format': {FORMAT!r} at the top level")
        frames = data["frames"]
        t_s = np.array([frame["t_s"] for frame in frames], dtype=np.float64)
        per_frame = [
            [
                _hand_from_arrays(
                    path, f"frame {i} hand {k}", h["uv_px"], h["presence"], h["handedness"], h["score"],
                    h.get("z_rel"), h.get("p_world_m"),
                )
                for k, h in enumerate(frame["hands"])
            ]
            for i, frame in enumerate(frames)
        ]
    else:
        with np.load(path, allow_pickle=False) as data:
            if "format" not in data or str(data["format"]) != FORMAT:
                raise ValueError(f"{path} is not a landmark file: expected a 'format' entry {FORMAT!r}")
            t_s = data["t_s"].astype(np.float64)
            per_frame = [[] for _ in range(len(t_s))]
            world = data.get("p_world_m", None)
            for k, frame in enumerate(data["hand_frame"]):
                per_frame[int(frame)].append(
                    _hand_from_arrays(
                        path, f"hand {k}", data["uv_px"][k], data["presence"][k], str(data["handedness"][k]),
                        data["score"][k], data["z_rel"][k], None if world is None else world[k],
                    )
                )
    if len(t_s) > 1 and np.any(np.diff(t_s) <= 0.0):
        raise ValueError(f"{path}: frame times t_s must increase strictly")
    return t_s, per_frame


class ReplayDetector(HandDetector):
    """Replays a landmark file: the hands of the stored frame nearest to ``t_s`` (± half a frame)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.t_s, self._frames = load_detections(self.path)
        self.frame_period_s = float(np.median(np.diff(self.t_s))) if len(self.t_s) > 1 else np.inf

    def detect(self, color_rgb: np.ndarray | None, t_s: float) -> list[HandDetection]:
        """Stored hands for time ``t_s``; ``color_rgb`` is ignored (may be None)."""
        if len(self.t_s) == 0:
            return []
        i = int(np.clip(np.searchsorted(self.t_s, t_s), 1, max(len(self.t_s) - 1, 1)))
        nearest = i if len(self.t_s) > 1 and abs(self.t_s[i] - t_s) < abs(self.t_s[i - 1] - t_s) else i - 1
        if abs(self.t_s[nearest] - t_s) > 0.5 * self.frame_period_s * (1.0 + 1e-9):
            return []
        return list(self._frames[nearest])

    def close(self) -> None:
        """Nothing to release."""
