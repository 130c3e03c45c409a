"""How deep each joint lies under the skin the camera sees, from the fitted hand's pose.

A fixed skin → joint-centre offset (``LiftConfig.surface_offset_m``, half the finger's thickness)
holds only for a joint seen broadside. Two views put the seen skin much nearer the camera:

* **A finger bone pointing at the camera** (a curled fingertip seen from above): the ray through
  the joint runs along the bone and meets its surface ``r / sin θ`` before the joint (bone radius
  ``r``, angle ``θ`` between the ray and the bone), at most where the bone ends (``L·cos θ + r``)
  and at most ``capsule_max_radii`` radii (at a small ``θ`` the depth grows fast with the fitted
  bone's direction error). The bones are cylinders of the mean radius of their two joints;
  applied to ``LiftConfig.capsule_landmarks`` (the thumb's IP, the DIPs and the tips: the joints
  of the distal bones, which curl away from the camera). The proximal bones lie in the palm or
  along it, where a cylinder is the wrong shape.
* **The back of the hand towards the camera**: the thumb's CMC and MCP lie palmar of the knuckle
  plane (the thumb is opposed), under the back of the palm and its edge, so the seen skin is the
  hand's thickness above them, not the thumb's (``LiftConfig.back_offset_m``). The palmar side is
  the side of the wrist → index MCP → little-finger MCP plane on which the thumb's joints and the
  fingers' PIPs, DIPs and tips lie on average (no handedness needed; the CMC alone will not do:
  MediaPipe puts it within a few millimetres of that plane, on either side). The back offset takes
  over linearly as the cosine between the viewing ray and the palmar normal rises from 0 to
  ``back_full_cos``, scaled down where that mean height is under ``palmar_full_m`` (a flat hand
  has no side to tell), so the weight never jumps.

Camera optical frame; metres.
"""

from __future__ import annotations

import numpy as np

from lerobot_handshadow.convert.lift.bones import BONES
from lerobot_handshadow.convert.lift.config_lift import LiftConfig
from lerobot_handshadow.types import NUM_LANDMARKS

WRIST, INDEX_MCP, PINKY_MCP = 0, 5, 17
PALMAR_EVIDENCE = np.array([1, 2, 3, 4, 6, 7, 8, 10, 11, 12, 14, 15, 16, 18, 19, 20])
"""The thumb and the fingers' PIPs, DIPs and tips: they lie palmar of the knuckle plane in every
grasp (the thumb is opposed, the fingers flex palmar)."""
_CHAIN = np.array(BONES[:20])
"""The 20 finger and metacarpal bones (wrist → MCP → PIP → DIP → tip, thumb CMC → MCP → IP → tip)."""
_FROM = np.concatenate([_CHAIN[:, 0], _CHAIN[:, 1]])
_TO = np.concatenate([_CHAIN[:, 1], _CHAIN[:, 0]])
"""Each bone both ways: the joint ``_FROM[k]`` and the bone's other joint ``_TO[k]``."""


def back_weight(p_cam_m: np.ndarray, ray_unit: np.ndarray, config: LiftConfig) -> np.ndarray:
    """(B,) how far B fitted hands ``p_cam_m`` (B, 21, 3) show their back along the unit rays
    ``ray_unit`` (B, 3) through their wrists: 0 (palm or side towards the camera, or a flat hand)
    … 1 (the back, ``back_full_cos`` or more, the palmar side clear)."""
    wrist = p_cam_m[:, WRIST]
    normal = np.cross(p_cam_m[:, INDEX_MCP] - wrist, p_cam_m[:, PINKY_MCP] - wrist)
    normal /= np.maximum(np.linalg.norm(normal, axis=1), 1e-12)[:, None]
    height_m = np.einsum("bk,bnk->bn", normal, p_cam_m[:, PALMAR_EVIDENCE] - wrist[:, None]).mean(axis=1)
    sure = np.clip(np.abs(height_m) / config.palmar_full_m, 0.0, 1.0)
    cos_back = np.sign(height_m) * np.einsum("bk,bk->b", normal, ray_unit)  # > 0: the ray enters at the back
    return sure * np.clip(cos_back / config.back_full_cos, 0.0, 1.0)


def seen_skin_depth_m(p_cam_m: np.ndarray, ray_unit: np.ndarray, config: LiftConfig) -> np.ndarray:
    """(B, 21) distance (m, along the ray) from the skin the camera sees at each landmark's pixel to
    its joint centre, for B fitted hands ``p_cam_m`` (B, 21, 3) seen along the unit pixel rays
    ``ray_unit`` (B, 21, 3): the larger of the bone-along-the-ray depth (capsule landmarks) and the
    view's offset, front (``surface_offset_m``) blended into back (``back_offset_m``)."""
    front = np.asarray(config.surface_offset_m)
    w_back = back_weight(p_cam_m, ray_unit[:, WRIST], config)[:, None]
    depth = (1.0 - w_back) * front + w_back * np.asarray(config.back_offset_m)

    capsule = np.isin(_FROM, config.capsule_landmarks)
    if not capsule.any():
        return depth
    i, j = _FROM[capsule], _TO[capsule]
    bone = p_cam_m[:, j] - p_cam_m[:, i]
    length = np.maximum(np.linalg.norm(bone, axis=2), 1e-9)
    cos = -np.einsum("bpk,bpk->bp", bone, ray_unit[:, i]) / length  # > 0: the bone comes towards the camera
    sin = np.sqrt(np.clip(1.0 - cos**2, 1e-6, 1.0))
    radius = 0.5 * (front[i] + front[j])
    along = np.where(cos > 0.0, np.minimum(radius / sin, length * cos + radius), 0.0)
    along = np.minimum(along, config.capsule_max_radii * radius)
    member = i[None, :] == np.arange(NUM_LANDMARKS)[:, None]  # (21, P)
    along_max = np.where(member[None], along[:, None, :], 0.0).max(axis=2)
    return np.maximum(depth, along_max)
