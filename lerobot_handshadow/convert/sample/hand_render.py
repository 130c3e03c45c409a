"""Deterministic ray-cast renderer of a 3-D human hand for synthetic RGB-D recordings.

Input: the 21 MediaPipe landmarks of one hand in the camera optical frame (metres; x right,
y down, z forward) and the colour stream's ``Intrinsics``. Output: the colour image (H, W, 3)
uint8 sRGB and the metric depth image (H, W) float32 (z along the optical axis, metres; 0 = no
surface) of exactly the same scene, so the RGB-D pair is consistent to the pixel.

Geometry (all analytic, no meshes):

* fingers: one *round cone* (two spheres joined by their tangent cone) per phalanx, tapering
  from each joint's radius to the next, the last one ending at the fingertip landmark;
* palm: a flat ellipsoid, a wider "heel" ellipsoid near the wrist, and round cones along the
  palm's borders and knuckle row, the thenar mass and the thumb–index web;
* forearm: a round cone from the wrist towards the elbow, covered by a sleeve;
* optional boxes (an object to pick) and a static background of textured planes (a table, a
  wall), ray-cast once per renderer and reused.

Hot path: primitives are culled by their projected footprints (camera rays: 2-D capsules per
image tile, then per pixel; shadow rays, cast from every other pixel: cells of a plane ⟂ the
light), then every (ray, primitive) pair left is intersected in one vectorised pass.

Shading in linear RGB: albedo (dorsal skin darker than palmar skin, joint creases, fingernails)
× (ambient with grazing-angle darkening + wrapped Lambert with soft cast shadows), a red
"subsurface" tint at the terminator and a soft highlight; then sRGB, a slight blur and seeded
sensor noise (colour only: depth stays exact).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import cv2
import numpy as np

from lerobot_handshadow.types import NUM_LANDMARKS, Intrinsics

logger = logging.getLogger(__name__)

FINGER_CHAINS: tuple[tuple[int, ...], ...] = (
    (1, 2, 3, 4),
    (5, 6, 7, 8),
    (9, 10, 11, 12),
    (13, 14, 15, 16),
    (17, 18, 19, 20),
)
"""Landmark chains of thumb, index, middle, ring and pinky (MediaPipe indexing)."""
TIP_LANDMARKS = (4, 8, 12, 16, 20)
CREASE_LANDMARKS = (2, 3, 5, 6, 7, 9, 10, 11, 13, 14, 15, 17, 18, 19)
"""Joints whose skin folds into a crease (finger MCP, PIP, DIP; thumb MCP, IP)."""
PALM_BORDER: tuple[tuple[int, int], ...] = ((0, 5), (0, 17), (5, 9), (9, 13), (13, 17))
"""Palm round cones between landmark pairs: radial and ulnar borders, knuckle row."""

MATERIAL_SKIN, MATERIAL_NAIL, MATERIAL_SLEEVE, MATERIAL_BOX = 0, 1, 2, 3
KIND_CONE, KIND_ELLIPSOID, KIND_BOX = 0, 1, 2
_SRGB_LUT_SIZE = 8192
"""Entries of the linear → sRGB table (finer than one 8-bit step everywhere but the deepest blacks)."""
_SHADOW_EPS_M = 5e-4
"""Shadow rays start this far off the surface (along its normal)."""


@dataclass(frozen=True)
class HandLookConfig:
    """Shape and appearance of the rendered hand. Lengths in metres for a hand whose wrist →
    middle-MCP distance is ``reference_palm_length_m``; they scale with the actual hand."""

    handedness: str = "Right"
    """Anatomical side, ``"Right"`` or ``"Left"`` (decides which side is the back of the hand)."""
    reference_palm_length_m: float = 0.09
    landmark_radius_m: tuple[float, ...] = (
        0.0200,  # 0 wrist (unused: the palm and forearm cover it)
        0.0150,
        0.0112,
        0.0098,
        0.0086,  # thumb CMC, MCP, IP, tip
        0.0096,
        0.0087,
        0.0079,
        0.0071,  # index MCP, PIP, DIP, tip
        0.0098,
        0.0089,
        0.0080,
        0.0072,  # middle
        0.0092,
        0.0083,
        0.0075,
        0.0068,  # ring
        0.0082,
        0.0074,
        0.0067,
        0.0061,  # pinky
    )
    """Finger-tube radius at each landmark (the tip value is the fingertip's rounding)."""
    palm_wrist_radius_m: float = 0.0120
    palm_knuckle_radius_m: float = 0.0100
    thenar_radius_m: tuple[float, float] = (0.0150, 0.0115)
    """Thenar round cone radii at the wrist and at the thumb MCP."""
    web_radius_m: tuple[float, float] = (0.0085, 0.0075)
    """Thumb–index web: from the thumb MCP to the radial palm border…"""
    web_position: float = 0.35
    """…this fraction of the way from the index MCP back to the wrist."""
    finger_web_fraction: float = 0.35
    """Webs join neighbouring fingers this fraction along their proximal phalanges…"""
    finger_web_radius_m: float = 0.0070
    """…as tubes of this radius."""
    palm_half_thickness_m: float = 0.0135
    heel_semi_m: tuple[float, float, float] = (0.034, 0.028, 0.0160)
    """Heel of the hand (ellipsoid across, along, through the palm)…"""
    heel_position: float = 0.2
    """…centred this fraction of the way from the wrist to the middle MCP."""
    forearm_length_m: float = 0.26
    forearm_radius_m: tuple[float, float] = (0.0215, 0.0320)
    """Forearm radii at the wrist and at the far end."""
    sleeve_start_m: float = 0.05
    """Distance from the wrist where the sleeve starts (≥ forearm_length_m: bare arm)."""
    sleeve_thickness_m: float = 0.004
    dorsal_skin_srgb: tuple[float, float, float] = (0.83, 0.61, 0.49)
    palmar_skin_srgb: tuple[float, float, float] = (0.93, 0.71, 0.64)
    nail_srgb: tuple[float, float, float] = (0.93, 0.70, 0.68)
    nail_edge_srgb: tuple[float, float, float] = (0.97, 0.93, 0.88)
    sleeve_srgb: tuple[float, float, float] = (0.16, 0.22, 0.36)
    subsurface_srgb: tuple[float, float, float] = (0.75, 0.20, 0.12)
    subsurface_strength: float = 0.35
    specular: float = 0.06
    shininess: float = 24.0
    grazing_darkening: float = 0.35
    """Fraction of light lost at grazing view angles (separates touching fingers)."""
    crease_depth: tuple[float, float] = (0.45, 0.25)
    """Darkening at a joint crease on the palmar and the dorsal side…"""
    crease_width_m: float = 0.0015
    """…over this half-width along the finger."""
    nail_cos_min: float = 0.5
    """A distal-phalanx point is nail where its normal · dorsal direction exceeds this…"""
    nail_from_fraction: float = 0.3
    """…and it lies beyond this fraction of the phalanx, from the DIP (IP) joint;"""
    nail_edge_fraction: float = 0.88
    """beyond this fraction the nail is its pale free edge (blended over ``nail_edge_blend``)."""
    nail_edge_blend: float = 0.04
    dorsal_blend_cos: float = 0.3
    """Palmar and dorsal skin blend where the normal · dorsal direction is within ± this."""


@dataclass(frozen=True)
class LightingConfig:
    """One directional light plus ambient, in the camera frame."""

    to_light_cam: tuple[float, float, float] = (-0.35, -0.80, -0.50)
    """Direction from the surface towards the light (camera frame, need not be unit)."""
    intensity: float = 0.95
    ambient: float = 0.28
    wrap: float = 0.3
    """Wrapped-Lambert softness: 0 = Lambert, larger = softer terminator."""
    shadows: bool = True
    shadow_softness_px: float = 1.5
    """Gaussian blur (σ, pixels) of the shadow mask: a soft penumbra."""
    shadow_cell_m: float = 0.006
    """Culling cell size on the plane ⟂ the light (metres)."""
    exposure: float = 1.0


@dataclass(frozen=True)
class SensorConfig:
    """Colour-camera imperfections; depth is always exact."""

    blur_sigma_px: float = 0.6
    noise_std: float = 1.5
    """Additive Gaussian noise on 8-bit values (seeded per frame)."""
    seed: int = 0


@dataclass(frozen=True)
class TexturedPlane:
    """Infinite plane ``{p : normal·p = offset_m}`` in the camera frame with a procedural texture.

    ``u_axis_cam`` / ``v_axis_cam`` span the plane (texture coordinates in metres from
    ``origin_cam_m``); ``pattern`` is ``"wood"``, ``"checker"`` or ``"plain"``.
    """

    normal_cam: tuple[float, float, float]
    offset_m: float
    origin_cam_m: tuple[float, float, float]
    u_axis_cam: tuple[float, float, float]
    v_axis_cam: tuple[float, float, float]
    albedo_srgb: tuple[float, float, float]
    pattern: str = "plain"
    period_m: float = 0.05
    contrast: float = 0.15
    decal: Decal | None = None
    """A printed image lying on the plane (e.g. a marker board), drawn over the pattern."""


@dataclass(frozen=True)
class Decal:
    """A grey image printed on a plane: texel ``[0, 0]``'s outer corner at ``origin_cam_m``, columns
    along ``u_axis_cam``, rows along ``v_axis_cam`` (unit, in the plane), ``size_m`` = (width,
    height) of the whole image. Pixels it covers are supersampled (``supersample``² rays each), so
    its edges are anti-aliased like a camera's pixel area integration."""

    texture: np.ndarray
    """(H, W) uint8, 0 = ink, 255 = paper."""
    origin_cam_m: tuple[float, float, float]
    u_axis_cam: tuple[float, float, float]
    v_axis_cam: tuple[float, float, float]
    size_m: tuple[float, float]
    paper_srgb: float = 0.90
    ink_srgb: float = 0.08
    supersample: int = 3


@dataclass(frozen=True)
class Box:
    """A box (the object to pick) in the camera frame: ``p_cam = R_cam_box @ p_box + centre``."""

    centre_cam_m: np.ndarray
    R_cam_box: np.ndarray
    half_extent_m: np.ndarray
    albedo_srgb: tuple[float, float, float] = (0.80, 0.12, 0.10)


@dataclass(frozen=True)
class SceneConfig:
    """Static background planes plus the colour where no plane is hit."""

    planes: tuple[TexturedPlane, ...] = ()
    void_srgb: tuple[float, float, float] = (0.35, 0.35, 0.37)
    max_depth_m: float = 6.0
    """Surfaces farther than this give depth 0 (no return), like a RealSense."""


@dataclass(frozen=True)
class HandRenderConfig:
    """Everything the renderer needs besides the per-frame geometry."""

    look: HandLookConfig = field(default_factory=HandLookConfig)
    light: LightingConfig = field(default_factory=LightingConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    tile_px: int = 8
    """Culling tile size for camera rays (pixels)."""


@dataclass
class RenderedFrame:
    """One rendered RGB-D frame, both images in the colour camera's pixel grid."""

    color_rgb: np.ndarray
    """(H, W, 3) uint8 sRGB."""
    depth_m: np.ndarray
    """(H, W) float32 metres along the optical axis; 0 where no surface."""
    hand_mask: np.ndarray
    """(H, W) bool, pixels whose first surface is the hand or arm."""


@dataclass
class HandPrimitives:
    """The hand as analytic primitives in the camera frame (metres)."""

    cone_a_m: np.ndarray
    """(P, 3) round-cone start sphere centres."""
    cone_b_m: np.ndarray
    """(P, 3) end sphere centres."""
    cone_ra_m: np.ndarray
    """(P,) start radii."""
    cone_rb_m: np.ndarray
    """(P,) end radii."""
    cone_material: np.ndarray
    """(P,) material id (skin or sleeve)."""
    cone_dorsal_a: np.ndarray
    """(P, 3) unit direction of the back of the hand at the start of each cone…"""
    cone_dorsal_b: np.ndarray
    """(P, 3) …and at its end (interpolated along the cone)."""
    cone_crease: np.ndarray
    """(P, 2) bool: a skin crease at the start / end joint."""
    cone_has_nail: np.ndarray
    """(P,) bool: distal phalanx."""
    ellipsoid_centre_m: np.ndarray
    """(E, 3)."""
    ellipsoid_axes: np.ndarray
    """(E, 3, 3) rows are the unit axes (camera frame); the third one is the dorsal normal."""
    ellipsoid_semi_m: np.ndarray
    """(E, 3) semi-axis lengths."""


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1)


def _in_capsule(p_px: np.ndarray, ends_px: np.ndarray, radius_px: np.ndarray) -> np.ndarray:
    """Whether 2-D points (M, 2) lie within ``radius_px`` (M,) of the segments ``ends_px`` (M, 2, 2)."""
    a = ends_px[:, 0]
    ab = ends_px[:, 1] - a
    ap = p_px - a
    ab_ab = ab[:, 0] * ab[:, 0] + ab[:, 1] * ab[:, 1]
    s = np.clip((ap[:, 0] * ab[:, 0] + ap[:, 1] * ab[:, 1]) / np.maximum(ab_ab, 1e-12), 0.0, 1.0)
    dx, dy = ap[:, 0] - s * ab[:, 0], ap[:, 1] - s * ab[:, 1]
    return dx * dx + dy * dy <= radius_px * radius_px


def _rowdot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of two (M, 3) arrays (faster than ``_dot`` for long arrays)."""
    return np.einsum("ij,ij->i", a, b)


def _srgb_to_linear(c: np.ndarray | tuple[float, ...]) -> np.ndarray:
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _linear_to_srgb(c: np.ndarray) -> np.ndarray:
    c = np.clip(c, 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)


def hand_primitives(
    p_cam_m: np.ndarray, look: HandLookConfig = HandLookConfig(), forearm_dir_cam: np.ndarray | None = None
) -> HandPrimitives:
    """Round cones and ellipsoids of the hand whose 21 landmarks are ``p_cam_m`` (21, 3) m.

    ``forearm_dir_cam`` is the direction from the wrist towards the elbow (camera frame);
    default: straight back from the middle knuckle through the wrist.
    """
    p = np.asarray(p_cam_m, dtype=np.float64)
    palm_len = float(np.linalg.norm(p[9] - p[0]))
    scale = palm_len / look.reference_palm_length_m
    r = np.asarray(look.landmark_radius_m) * scale
    if r.shape != (NUM_LANDMARKS,):
        raise ValueError(f"HandLookConfig.landmark_radius_m has {r.size} values, expected {NUM_LANDMARKS}")
    if look.handedness not in ("Right", "Left"):
        raise ValueError(f"HandLookConfig.handedness {look.handedness!r}: expected 'Right' or 'Left'")

    # Hand axes: width (pinky → index), length (wrist → middle MCP), dorsal normal.
    e_w = _unit(p[5] - p[17])
    e_l = _unit(p[9] - p[0] - np.dot(p[9] - p[0], e_w) * e_w)
    side = 1.0 if look.handedness == "Right" else -1.0
    n_dorsal = side * np.cross(e_l, e_w)

    chains = np.array(FINGER_CHAINS)
    starts, ends = chains[:, :-1].ravel(), chains[:, 1:].ravel()
    a, b = p[starts], p[ends]
    ra, rb = r[starts], r[ends]
    bone_dir = _unit(b - a)
    is_tip = np.isin(ends, TIP_LANDMARKS)
    b = np.where(is_tip[:, None], b - bone_dir * rb[:, None], b)  # the finger ends at the tip landmark
    # Back of each phalanx: ⟂ to the bone in the flexion plane (fingers flex about e_w); the
    # thumb flexes about another axis, so it takes the hand's dorsal normal made ⟂ to the bone.
    finger_dorsal = side * np.cross(bone_dir, e_w)
    thumb_dorsal = n_dorsal - _dot(n_dorsal, bone_dir)[:, None] * bone_dir
    dorsal = _unit(np.where((starts < 5)[:, None], thumb_dorsal, finger_dorsal)).reshape(5, 3, 3)
    # At a joint the two phalanges share the mean direction (no colour seam); the MCP end
    # takes the phalanx's own one, the tip end too.
    joint = _unit(dorsal[:, :-1] + dorsal[:, 1:])
    dorsal_a = np.concatenate([dorsal[:, :1], joint], axis=1).reshape(-1, 3)
    dorsal_b = np.concatenate([joint, dorsal[:, -1:]], axis=1).reshape(-1, 3)
    crease = np.stack([np.isin(starts, CREASE_LANDMARKS), np.isin(ends, CREASE_LANDMARKS)], axis=1)

    border = np.array(PALM_BORDER)
    border_ra = np.where(border[:, 0] == 0, look.palm_wrist_radius_m, look.palm_knuckle_radius_m)
    # Skin webs between the fingers, across their proximal phalanges (where they part).
    web = p[[5, 9, 13, 17]] + look.finger_web_fraction * (p[[6, 10, 14, 18]] - p[[5, 9, 13, 17]])
    palm_a = np.vstack([p[border[:, 0]], p[0], p[2], web[:-1]])
    palm_b = np.vstack([p[border[:, 1]], p[2], p[5] + look.web_position * (p[0] - p[5]), web[1:]])
    n_webs = len(web) - 1
    palm_ra = scale * np.concatenate(
        [
            border_ra,
            [look.thenar_radius_m[0], look.web_radius_m[0]],
            np.full(n_webs, look.finger_web_radius_m),
        ]
    )
    palm_rb = scale * np.concatenate(
        [
            np.full(len(border), look.palm_knuckle_radius_m),
            [look.thenar_radius_m[1], look.web_radius_m[1]],
            np.full(n_webs, look.finger_web_radius_m),
        ]
    )

    back = -e_l if forearm_dir_cam is None else _unit(np.asarray(forearm_dir_cam, dtype=np.float64))
    length = look.forearm_length_m * scale
    sleeve = min(look.sleeve_start_m * scale, length)
    r0, r1 = (x * scale for x in look.forearm_radius_m)
    r_sleeve = r0 + (r1 - r0) * sleeve / length
    fabric = look.sleeve_thickness_m * scale
    arm_a = np.vstack([p[0], p[0] + back * sleeve])
    arm_b = np.vstack([p[0] + back * sleeve, p[0] + back * length])
    arm_ra = np.array([r0, r_sleeve + fabric])
    arm_rb = np.array([r_sleeve, r1 + fabric])
    keep_arm = np.array([sleeve > 1e-6, length - sleeve > 1e-6])

    n_other = len(palm_ra) + int(keep_arm.sum())
    palm_centre = 0.5 * p[0] + 0.125 * (p[5] + p[9] + p[13] + p[17])
    heel_centre = p[0] + look.heel_position * (p[9] - p[0])
    semi_w = 0.5 * float(np.linalg.norm(p[5] - p[17])) + 0.5 * look.palm_knuckle_radius_m * scale
    axes = np.stack([e_w, e_l, n_dorsal])
    return HandPrimitives(
        cone_a_m=np.vstack([a, palm_a, arm_a[keep_arm]]),
        cone_b_m=np.vstack([b, palm_b, arm_b[keep_arm]]),
        cone_ra_m=np.concatenate([ra, palm_ra, arm_ra[keep_arm]]),
        cone_rb_m=np.concatenate([rb, palm_rb, arm_rb[keep_arm]]),
        cone_material=np.concatenate(
            [
                np.full(len(a) + len(palm_ra), MATERIAL_SKIN),
                np.array([MATERIAL_SKIN, MATERIAL_SLEEVE])[keep_arm],
            ]
        ),
        cone_dorsal_a=np.vstack([dorsal_a, np.tile(n_dorsal, (n_other, 1))]),
        cone_dorsal_b=np.vstack([dorsal_b, np.tile(n_dorsal, (n_other, 1))]),
        cone_crease=np.vstack([crease, np.zeros((n_other, 2), dtype=bool)]),
        cone_has_nail=np.concatenate([is_tip, np.zeros(n_other, dtype=bool)]),
        ellipsoid_centre_m=np.stack([palm_centre, heel_centre]),
        ellipsoid_axes=np.stack([axes, axes]),
        ellipsoid_semi_m=np.array(
            [
                [semi_w, 0.5 * palm_len, look.palm_half_thickness_m * scale],
                np.asarray(look.heel_semi_m) * scale,
            ]
        ),
    )


# -- ray / primitive intersections. Rays start at the origin (translate the primitives by
# -- minus the ray origin otherwise) with unit directions ``rd``; all arguments broadcast.
def _round_cone_t(
    m0: np.ndarray,
    m1: np.ndarray,
    m2: np.ndarray,
    m3: np.ndarray,
    m5: np.ndarray,
    m6: np.ndarray,
    m7: np.ndarray,
    ra: np.ndarray,
    rb: np.ndarray,
) -> np.ndarray:
    """Quilez's closed-form ray / round-cone distance from the dot products of ``ba = b − a``,
    ``oa = o − a``, ``ob = o − b`` and the unit ray direction ``rd``: m0 = ba·ba, m1 = ba·oa,
    m2 = ba·rd, m3 = rd·oa, m5 = oa·oa, m6 = ob·rd, m7 = ob·ob. inf = miss."""
    rr = ra - rb
    d2 = m0 - rr * rr
    k2 = d2 - m2 * m2
    k1 = d2 * m3 - m1 * m2 + m2 * rr * ra
    k0 = d2 * m5 - m1 * m1 + 2.0 * m1 * rr * ra - m0 * ra * ra
    h = k1 * k1 - k0 * k2
    with np.errstate(invalid="ignore", divide="ignore"):
        t_body = (-np.sqrt(h) - k1) / k2
        y = m1 - ra * rr + t_body * m2
        h1 = m3 * m3 - m5 + ra * ra
        h2 = m6 * m6 - m7 + rb * rb
        t1 = -m3 - np.sqrt(h1)
        t2 = -m6 - np.sqrt(h2)
    body = (h >= 0.0) & (np.abs(k2) > 1e-12) & (y > 0.0) & (y < d2) & (t_body > 0.0)
    t_caps = np.minimum(
        np.where((h1 > 0.0) & (t1 > 0.0), t1, np.inf), np.where((h2 > 0.0) & (t2 > 0.0), t2, np.inf)
    )
    return np.where(body, t_body, t_caps)


def round_cone_normal(
    p_m: np.ndarray, a: np.ndarray, b: np.ndarray, ra: np.ndarray, rb: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Outward unit normals at surface points ``p_m`` of their round cones, and each point's
    axial fraction in [0, 1] from a to b."""
    ba = b - a
    rr = ra - rb
    d2 = _dot(ba, ba) - rr * rr
    pa = p_m - a
    y = _dot(ba, pa) - ra * rr
    n_body = d2[..., None] * pa - ba * y[..., None]
    n = np.where((y <= 0.0)[..., None], pa, np.where((y >= d2)[..., None], p_m - b, n_body))
    return _unit(n), np.clip(y / np.maximum(d2, 1e-12), 0.0, 1.0)


def ray_ellipsoid(rd: np.ndarray, centre: np.ndarray, axes: np.ndarray, semi: np.ndarray) -> np.ndarray:
    """Distance along unit rays from the origin to ellipsoids (``axes`` rows = unit axes); inf = miss."""
    ro = np.einsum("...ij,...j->...i", axes, -centre) / semi
    rdl = np.einsum("...ij,...j->...i", axes, rd) / semi
    qa, qb, qc = _dot(rdl, rdl), _dot(rdl, ro), _dot(ro, ro) - 1.0
    disc = qb * qb - qa * qc
    with np.errstate(invalid="ignore"):
        t = (-qb - np.sqrt(disc)) / qa
    return np.where((disc >= 0.0) & (t > 0.0), t, np.inf)


def ellipsoid_normal(p_m: np.ndarray, centre: np.ndarray, axes: np.ndarray, semi: np.ndarray) -> np.ndarray:
    """Outward unit normals at surface points of ellipsoids."""
    q = np.einsum("...ij,...j->...i", axes, p_m - centre) / (semi * semi)
    return _unit(np.einsum("...ji,...j->...i", axes, q))


def ray_box(
    rd: np.ndarray, centre: np.ndarray, R: np.ndarray, half: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Distance along unit rays from the origin to oriented boxes (inf = miss) and the hit
    face's outward normal (camera frame)."""
    ro = np.einsum("...ji,...j->...i", R, -centre)
    rdl = np.einsum("...ji,...j->...i", R, rd)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_lo = (-half - ro) / rdl
        t_hi = (half - ro) / rdl
    t_near = np.minimum(t_lo, t_hi)
    axis = np.argmax(t_near, axis=-1)
    tn = np.max(t_near, axis=-1)
    tf = np.min(np.maximum(t_lo, t_hi), axis=-1)
    n_local = (np.arange(3) == axis[..., None]) * -np.sign(np.take_along_axis(rdl, axis[..., None], axis=-1))
    return np.where((tn <= tf) & (tn > 0.0), tn, np.inf), np.einsum("...ij,...j->...i", R, n_local)


@dataclass
class _Primitives:
    """All per-frame primitives (hand + boxes) flattened, with bounding spheres."""

    hand: HandPrimitives | None
    box_centre_m: np.ndarray
    """(B, 3) box centres (camera frame)."""
    box_R: np.ndarray
    """(B, 3, 3) box orientations."""
    box_half_m: np.ndarray
    """(B, 3) box half extents."""
    box_albedo_srgb: np.ndarray
    """(B, 3) box colours."""
    kind: np.ndarray
    """(Q,) KIND_* of each primitive."""
    local: np.ndarray
    """(Q,) index within its kind."""
    centres_m: np.ndarray
    """(Q, K, 3) bounding sphere centres (K = 2; repeated for one-sphere primitives)."""
    radii_m: np.ndarray
    """(Q, K) bounding sphere radii."""

    @staticmethod
    def build(hand: HandPrimitives | None, boxes: tuple[Box, ...]) -> _Primitives:
        kinds, centres, radii = [], [np.zeros((0, 2, 3))], [np.zeros((0, 2))]
        if hand is not None:
            kinds += [
                np.full(len(hand.cone_ra_m), KIND_CONE),
                np.full(len(hand.ellipsoid_semi_m), KIND_ELLIPSOID),
            ]
            centres += [
                np.stack([hand.cone_a_m, hand.cone_b_m], axis=1),
                np.repeat(hand.ellipsoid_centre_m[:, None], 2, axis=1),
            ]
            radii += [
                np.stack([hand.cone_ra_m, hand.cone_rb_m], axis=1),
                np.repeat(hand.ellipsoid_semi_m.max(axis=1)[:, None], 2, axis=1),
            ]
        box_centre = np.array([bx.centre_cam_m for bx in boxes], dtype=np.float64).reshape(-1, 3)
        box_R = np.array([bx.R_cam_box for bx in boxes], dtype=np.float64).reshape(-1, 3, 3)
        box_half = np.array([bx.half_extent_m for bx in boxes], dtype=np.float64).reshape(-1, 3)
        box_albedo = np.array([bx.albedo_srgb for bx in boxes], dtype=np.float64).reshape(-1, 3)
        if boxes:
            kinds.append(np.full(len(boxes), KIND_BOX))
            centres.append(np.repeat(box_centre[:, None], 2, axis=1))
            radii.append(np.repeat(np.linalg.norm(box_half, axis=1)[:, None], 2, axis=1))
        kind = np.concatenate(kinds) if kinds else np.zeros(0, int)
        local = np.concatenate([np.arange(len(k)) for k in kinds]) if kinds else np.zeros(0, int)
        return _Primitives(
            hand,
            box_centre,
            box_R,
            box_half,
            box_albedo,
            kind,
            local,
            np.concatenate(centres),
            np.concatenate(radii),
        )

    def _boxes(self, k: np.ndarray, origin_m: np.ndarray, rd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return ray_box(rd, self.box_centre_m[k] - origin_m, self.box_R[k], self.box_half_m[k])

    def intersect_camera(self, rd: np.ndarray, prim: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distances along camera rays (origin 0, unit ``rd`` (M, 3)) to primitives ``prim`` (M,)
        (inf = miss) and, for boxes, the hit face normal (zeros otherwise)."""
        t = np.full(len(prim), np.inf)
        box_normal = np.zeros((len(prim), 3))
        kind, local, hand = self.kind[prim], self.local[prim], self.hand
        sel = kind == KIND_CONE
        if sel.any():
            k, d = local[sel], rd[sel]
            a, b, ba = hand.cone_a_m, hand.cone_b_m, hand.cone_b_m - hand.cone_a_m
            m0, m1, m5, m7 = _dot(ba, ba)[k], -_dot(ba, a)[k], _dot(a, a)[k], _dot(b, b)[k]
            t[sel] = _round_cone_t(
                m0,
                m1,
                _rowdot(ba[k], d),
                -_rowdot(a[k], d),
                m5,
                -_rowdot(b[k], d),
                m7,
                hand.cone_ra_m[k],
                hand.cone_rb_m[k],
            )
        sel = kind == KIND_ELLIPSOID
        if sel.any():
            k = local[sel]
            t[sel] = ray_ellipsoid(
                rd[sel], hand.ellipsoid_centre_m[k], hand.ellipsoid_axes[k], hand.ellipsoid_semi_m[k]
            )
        sel = kind == KIND_BOX
        if sel.any():
            t[sel], box_normal[sel] = self._boxes(local[sel], np.zeros((int(sel.sum()), 3)), rd[sel])
        return t, box_normal

    def intersect_light(self, origin_m: np.ndarray, to_light: np.ndarray, prim: np.ndarray) -> np.ndarray:
        """Distances along rays ``origin_m + t·to_light`` (one unit direction) to primitives ``prim``."""
        t = np.full(len(prim), np.inf)
        kind, local, hand = self.kind[prim], self.local[prim], self.hand
        sel = kind == KIND_CONE
        if sel.any():
            k, o = local[sel], origin_m[sel]
            a, b, ba = hand.cone_a_m, hand.cone_b_m, hand.cone_b_m - hand.cone_a_m
            o_l, o_o = o @ to_light, _rowdot(o, o)
            t[sel] = _round_cone_t(
                _dot(ba, ba)[k],
                _rowdot(ba[k], o) - _dot(ba, a)[k],
                (ba @ to_light)[k],
                o_l - (a @ to_light)[k],
                o_o - 2.0 * _rowdot(a[k], o) + _dot(a, a)[k],
                o_l - (b @ to_light)[k],
                o_o - 2.0 * _rowdot(b[k], o) + _dot(b, b)[k],
                hand.cone_ra_m[k],
                hand.cone_rb_m[k],
            )
        sel = kind == KIND_ELLIPSOID
        if sel.any():
            k = local[sel]
            t[sel] = ray_ellipsoid(
                to_light,
                hand.ellipsoid_centre_m[k] - origin_m[sel],
                hand.ellipsoid_axes[k],
                hand.ellipsoid_semi_m[k],
            )
        sel = kind == KIND_BOX
        if sel.any():
            t[sel], _ = self._boxes(local[sel], origin_m[sel], np.broadcast_to(to_light, (int(sel.sum()), 3)))
        return t


def _expand_ranges(starts: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Concatenation of ``arange(s, s + c)`` over all ranges, and the range index of each element."""
    owner = np.repeat(np.arange(len(counts)), counts)
    offsets = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
    return np.repeat(starts, counts) + offsets, owner


def _cell_pairs(cell_xy: np.ndarray, rects: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(element, primitive) index pairs of elements in integer cells ``cell_xy`` (N, 2) that lie
    inside a primitive's integer cell rectangle ``rects`` (Q, 4) = x0, x1, y0, y1 (inclusive)."""
    if len(cell_xy) == 0 or len(rects) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    lo = cell_xy.min(axis=0)
    span = cell_xy.max(axis=0) - lo + 1
    key = (cell_xy[:, 1] - lo[1]) * span[0] + (cell_xy[:, 0] - lo[0])
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    x0 = np.clip(rects[:, 0] - lo[0], 0, span[0])
    x1 = np.clip(rects[:, 1] - lo[0], -1, span[0] - 1)
    y0 = np.clip(rects[:, 2] - lo[1], 0, span[1])
    y1 = np.clip(rects[:, 3] - lo[1], -1, span[1] - 1)
    rows = np.maximum(y1 - y0 + 1, 0)
    # One contiguous key range per (primitive, cell row).
    row_idx, prim = _expand_ranges(y0, rows)
    first = np.searchsorted(sorted_key, row_idx * span[0] + x0[prim], side="left")
    last = np.searchsorted(sorted_key, row_idx * span[0] + x1[prim], side="right")
    elements, owner = _expand_ranges(first, np.maximum(last - first, 0))
    return order[elements], prim[owner]


class HandRenderer:
    """Renders RGB-D frames of a hand (and boxes) in front of a static background.

    The background (planes) is ray-cast once here; each ``render`` call ray-casts only the
    pixels of the tiles that the hand's and boxes' projected bounds touch, plus the shadow rays.
    """

    def __init__(
        self,
        intrinsics: Intrinsics,
        config: HandRenderConfig = HandRenderConfig(),
        scene: SceneConfig = SceneConfig(),
    ) -> None:
        if intrinsics.has_distortion:
            raise ValueError(
                f"HandRenderer renders an ideal pinhole camera; got distortion model {intrinsics.model!r} "
                f"with coefficients {intrinsics.coeffs}: pass Intrinsics(model='none')"
            )
        self.intrinsics = intrinsics
        self.config = config
        self.scene = scene
        u, v = np.meshgrid(
            np.arange(intrinsics.width, dtype=np.float64), np.arange(intrinsics.height, dtype=np.float64)
        )
        rays = np.stack(
            [(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, np.ones_like(u)],
            axis=-1,
        )
        self._rd = _unit(rays).reshape(-1, 3)
        self._pixel_tile = np.stack([u.ravel(), v.ravel()], axis=1).astype(np.int64) // config.tile_px
        self._to_light = _unit(np.asarray(config.light.to_light_cam, dtype=np.float64))
        helper = np.array([1.0, 0.0, 0.0]) if abs(self._to_light[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = _unit(np.cross(self._to_light, helper))
        self._light_basis = np.stack([e1, np.cross(self._to_light, e1)])
        self._srgb_lut = (_linear_to_srgb(np.linspace(0.0, 1.0, _SRGB_LUT_SIZE)) * 255.0).astype(np.float32)
        noise_rng = np.random.default_rng(config.sensor.seed)
        self._noise = config.sensor.noise_std * noise_rng.standard_normal(
            (2 * intrinsics.height, intrinsics.width, 3), dtype=np.float32
        )
        self._render_background()
        logger.debug(
            "hand renderer %dx%d, %d background plane(s)",
            intrinsics.width,
            intrinsics.height,
            len(scene.planes),
        )

    # -- background --------------------------------------------------------------------
    def _render_background(self) -> None:
        rd = self._rd
        n_px = len(rd)
        self._bg_ambient = np.broadcast_to(_srgb_to_linear(self.scene.void_srgb), rd.shape).copy()
        self._bg_direct = np.zeros((n_px, 3))
        self._bg_normal = np.zeros((n_px, 3))
        t_best = np.full(n_px, np.inf)
        for plane in self.scene.planes:  # a handful of planes, once per renderer
            n = _unit(np.asarray(plane.normal_cam, dtype=np.float64))
            with np.errstate(divide="ignore"):
                t = plane.offset_m / (rd @ n)
            hit = (t > 0.0) & (t < t_best)
            if not hit.any():
                continue
            p = rd[hit] * t[hit, None]
            normal = np.broadcast_to(n if plane.offset_m < 0.0 else -n, p.shape)  # faces the camera
            albedo = self._plane_albedo(plane, p)
            if plane.decal is not None:
                self._apply_decal(plane, n, np.flatnonzero(hit), p, albedo)
            self._bg_ambient[hit], self._bg_direct[hit] = self._shade(albedo, normal, rd[hit])
            self._bg_normal[hit] = normal
            t_best[hit] = t[hit]
        self._bg_t = t_best
        w = self.intrinsics.width
        self._shadow_px = ((np.arange(n_px) % w) % 2 == 0) & ((np.arange(n_px) // w) % 2 == 0)
        """Shadow rays are cast from every other pixel in both directions (the mask is blurred)."""
        self._bg_index = np.flatnonzero(np.isfinite(t_best) & self._shadow_px)
        bg_points = rd[self._bg_index] * t_best[self._bg_index, None]
        self._bg_light_uv = bg_points @ self._light_basis.T
        self._bg_light_depth = bg_points @ self._to_light
        self._bg_shadow_origin = bg_points + _SHADOW_EPS_M * self._bg_normal[self._bg_index]
        depth = np.where(np.isfinite(t_best), t_best * rd[:, 2], 0.0)
        depth[depth > self.scene.max_depth_m] = 0.0
        self._bg_depth_m = depth.astype(np.float32)

    def set_scene(self, scene: SceneConfig) -> None:
        """Replace the static background (e.g. for a camera that moved: the planes are given in the
        camera frame) and ray-cast it again (≈ 0.1 s at 640×480)."""
        self.scene = scene
        self._render_background()

    def _apply_decal(
        self, plane: TexturedPlane, n: np.ndarray, pix: np.ndarray, p_m: np.ndarray, albedo: np.ndarray
    ) -> None:
        """Overwrite ``albedo`` (linear, of the plane's hit pixels ``pix`` at points ``p_m``) where the
        decal covers a pixel: the mean over ``supersample``² sub-pixel rays of the decal's (or, off its
        edge, the plane's own) albedo."""
        decal, intr = plane.decal, self.intrinsics
        origin = np.asarray(decal.origin_cam_m)
        u_axis, v_axis = np.asarray(decal.u_axis_cam), np.asarray(decal.v_axis_cam)
        w_m, h_m = decal.size_m
        margin = 0.02 * max(w_m, h_m)
        s, t = (p_m - origin) @ u_axis, (p_m - origin) @ v_axis
        near = (s > -margin) & (s < w_m + margin) & (t > -margin) & (t < h_m + margin)
        if not near.any():
            return
        sel = pix[near]
        k = decal.supersample
        sub = (np.arange(k) + 0.5) / k - 0.5
        du, dv = (g.ravel() for g in np.meshgrid(sub, sub))
        u = (sel % intr.width)[:, None] + du
        v = (sel // intr.width)[:, None] + dv
        rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], axis=-1)
        rays = rays.reshape(-1, 3)
        points = rays * (plane.offset_m / (rays @ n))[:, None]
        s, t = (points - origin) @ u_axis, (points - origin) @ v_axis
        tex = decal.texture
        inside = (s >= 0.0) & (s < w_m) & (t >= 0.0) & (t < h_m)
        col = np.clip((s / w_m * tex.shape[1]).astype(np.int64), 0, tex.shape[1] - 1)
        row = np.clip((t / h_m * tex.shape[0]).astype(np.int64), 0, tex.shape[0] - 1)
        paper, ink = _srgb_to_linear(decal.paper_srgb), _srgb_to_linear(decal.ink_srgb)
        sub_albedo = np.repeat((ink + (paper - ink) * (tex[row, col] / 255.0))[:, None], 3, axis=1)
        sub_albedo[~inside] = self._plane_albedo(plane, points[~inside])
        albedo[near] = sub_albedo.reshape(len(sel), k * k, 3).mean(axis=1)

    @staticmethod
    def _plane_albedo(plane: TexturedPlane, p_m: np.ndarray) -> np.ndarray:
        rel = p_m - np.asarray(plane.origin_cam_m)
        s = rel @ np.asarray(plane.u_axis_cam) / plane.period_m
        t = rel @ np.asarray(plane.v_axis_cam) / plane.period_m
        if plane.pattern == "wood":
            grain = np.sin(2.0 * np.pi * (t + 0.35 * np.sin(0.7 * s) + 0.08 * np.sin(5.3 * s + 1.7 * t)))
            mod = 1.0 + plane.contrast * grain + 0.5 * plane.contrast * np.sin(0.9 * t + 0.2 * s)
        elif plane.pattern == "checker":
            mod = 1.0 + plane.contrast * np.where((np.floor(s) + np.floor(t)) % 2 == 0, 1.0, -1.0)
        elif plane.pattern == "plain":
            mod = np.ones(len(p_m))
        else:
            raise ValueError(
                f"TexturedPlane.pattern {plane.pattern!r}: expected 'wood', 'checker' or 'plain'"
            )
        return _srgb_to_linear(plane.albedo_srgb)[None] * mod[:, None]

    # -- shading -----------------------------------------------------------------------
    def _shade(
        self,
        albedo_lin: np.ndarray,
        normal: np.ndarray,
        rd: np.ndarray,
        subsurface: np.ndarray | None = None,
        specular: np.ndarray | None = None,
        grazing: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Ambient and direct (shadowable) linear RGB of surface points; ``subsurface`` weights
        the skin tint per point."""
        light, look = self.config.light, self.config.look
        ndl = normal @ self._to_light
        wrapped = np.clip((ndl + light.wrap) / (1.0 + light.wrap), 0.0, 1.0)
        facing = np.clip(-_dot(normal, rd), 0.0, 1.0)
        occlusion = 1.0 - grazing * (1.0 - np.sqrt(facing))
        ambient = albedo_lin * (light.ambient * occlusion)[:, None]
        direct = albedo_lin * (light.intensity * wrapped * occlusion)[:, None]
        if subsurface is not None:
            terminator = np.clip(wrapped - np.clip(ndl, 0.0, 1.0), 0.0, 1.0)
            weight = subsurface * look.subsurface_strength * light.intensity * terminator
            direct += weight[:, None] * _srgb_to_linear(look.subsurface_srgb)[None]
        if specular is not None:
            half = _unit(self._to_light[None] - rd)
            direct += (light.intensity * specular * np.clip(_dot(normal, half), 0.0, 1.0) ** look.shininess)[
                :, None
            ]
        return ambient * light.exposure, direct * light.exposure

    # -- per frame ---------------------------------------------------------------------
    def render(
        self,
        p_cam_m: np.ndarray | None,
        boxes: tuple[Box, ...] = (),
        frame_index: int = 0,
        forearm_dir_cam: np.ndarray | None = None,
    ) -> RenderedFrame:
        """Render the hand with landmarks ``p_cam_m`` (21, 3) m (None: no hand) and ``boxes``.

        ``frame_index`` seeds the colour noise, so equal inputs give identical bytes;
        ``forearm_dir_cam`` points from the wrist to the elbow (see ``hand_primitives``).
        """
        hand = None
        if p_cam_m is not None:
            p = np.asarray(p_cam_m, dtype=np.float64)
            if p.shape != (NUM_LANDMARKS, 3) or not np.all(np.isfinite(p)):
                raise ValueError(
                    f"p_cam_m must be a finite ({NUM_LANDMARKS}, 3) array in metres, got shape "
                    f"{p.shape} with {int(np.sum(~np.isfinite(p)))} non-finite values"
                )
            if np.any(p[:, 2] <= 0.05):
                raise ValueError(
                    f"hand landmarks must lie in front of the camera (z > 0.05 m); min z = "
                    f"{p[:, 2].min():.3f} m"
                )
            hand = hand_primitives(p, self.config.look, forearm_dir_cam)
        prims = _Primitives.build(hand, boxes)
        ambient, direct = self._bg_ambient.copy(), self._bg_direct.copy()
        depth = self._bg_depth_m.copy()
        mask = np.zeros(len(depth), dtype=bool)
        fg_pix, fg_points, fg_normals = self._render_foreground(prims, ambient, direct, depth, mask)
        h, w = self.intrinsics.height, self.intrinsics.width
        if self.config.light.shadows and len(prims.kind):
            direct *= self._visibility(prims, fg_pix, fg_points, fg_normals).reshape(-1, 1)
        color = (ambient + direct).reshape(h, w, 3)
        return RenderedFrame(self._encode(color, frame_index), depth.reshape(h, w), mask.reshape(h, w))

    def _screen_capsules(self, prims: _Primitives) -> tuple[np.ndarray, np.ndarray]:
        """Each primitive's image footprint as a 2-D capsule: the projections (Q, 2, 2) px of its two
        bounding spheres' centres and a radius (Q,) px that contains both spheres' silhouettes.

        A sphere seen at angle θ off the optical axis with angular radius α projects inside the
        circle of radius f·(tan(θ + α) − tan θ) around its projected centre."""
        intr = self.intrinsics
        c, r = prims.centres_m, prims.radii_m
        dist = np.linalg.norm(c, axis=-1)
        theta = np.arccos(np.clip(c[..., 2] / np.maximum(dist, 1e-12), -1.0, 1.0))
        alpha = np.arcsin(np.clip(r / np.maximum(dist, 1e-12), 0.0, 1.0))
        far = theta + alpha
        ok = (far < np.radians(89.0)) & (c[..., 2] > 1e-3)
        radius = np.where(ok, max(intr.fx, intr.fy) * (np.tan(np.where(ok, far, 0.0)) - np.tan(theta)), 1e6)
        z = np.maximum(c[..., 2], 1e-3)
        uv = np.stack([intr.fx * c[..., 0] / z + intr.cx, intr.fy * c[..., 1] / z + intr.cy], axis=-1)
        return uv, radius.max(axis=1) + 0.5

    def _camera_pairs(self, prims: _Primitives) -> tuple[np.ndarray, np.ndarray]:
        """(pixel, primitive) pairs whose pixel centre lies in the primitive's footprint capsule:
        tiles first (their rectangles), then per pixel."""
        intr, tile = self.intrinsics, self.config.tile_px
        uv, radius = self._screen_capsules(prims)
        lo, hi = uv.min(axis=1) - radius[:, None], uv.max(axis=1) + radius[:, None]
        limit = np.array([intr.width, intr.height]) + 1.0
        lo, hi = np.clip(lo, -1.0, limit), np.clip(hi, -1.0, limit)
        rects = np.floor(np.stack([lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1]], axis=1) / tile).astype(np.int64)
        nx, ny = -(-intr.width // tile), -(-intr.height // tile)
        tile_xy = np.stack(np.meshgrid(np.arange(nx), np.arange(ny)), axis=-1).reshape(-1, 2)
        tile_id, prim = _cell_pairs(tile_xy, rects)
        # Tiles whose centre is within the capsule grown by the tile's half diagonal, then their pixels.
        centre = tile_xy[tile_id] * tile + 0.5 * (tile - 1)
        near = _in_capsule(centre, uv[prim], radius[prim] + tile / np.sqrt(2.0))
        tile_id, prim = tile_id[near], prim[near]
        oy, ox = np.divmod(np.arange(tile * tile), tile)
        u = (tile_xy[tile_id, 0][:, None] * tile + ox).ravel()
        v = (tile_xy[tile_id, 1][:, None] * tile + oy).ravel()
        prim = np.repeat(prim, tile * tile)
        keep = (u < intr.width) & (v < intr.height)
        u, v, prim = u[keep], v[keep], prim[keep]
        keep = _in_capsule(np.stack([u, v], axis=1).astype(np.float64), uv[prim], radius[prim])
        return v[keep] * intr.width + u[keep], prim[keep]

    def _render_foreground(
        self, prims: _Primitives, ambient: np.ndarray, direct: np.ndarray, depth: np.ndarray, mask: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ray-cast hand and boxes into the flat (H·W, ...) buffers; returns the covered pixels,
        their surface points (camera frame, m) and normals."""
        empty = (np.zeros(0, int), np.zeros((0, 3)), np.zeros((0, 3)))
        if not len(prims.kind):
            return empty
        pix, prim = self._camera_pairs(prims)
        rd = self._rd[pix]
        t, box_normal = prims.intersect_camera(rd, prim)
        hit = np.isfinite(t) & (t < self._bg_t[pix])
        pix, prim, t, rd, box_normal = pix[hit], prim[hit], t[hit], rd[hit], box_normal[hit]
        # Nearest hit per pixel (exact ties: the later pair wins, deterministically).
        t_best = np.full(len(depth), np.inf)
        np.minimum.at(t_best, pix, t)
        win = np.flatnonzero(t == t_best[pix])
        winner = np.full(len(depth), -1)
        winner[pix[win]] = win
        pix = np.flatnonzero(winner >= 0)
        win = winner[pix]
        prim, t, rd, box_normal = prim[win], t[win], rd[win], box_normal[win]
        points = rd * t[:, None]
        normals, (amb, dir_) = self._shade_foreground(prims, prim, points, rd, box_normal)
        ambient[pix], direct[pix] = amb, dir_
        z = t * rd[:, 2]
        depth[pix] = np.where(z > self.scene.max_depth_m, 0.0, z)
        mask[pix] = prims.kind[prim] != KIND_BOX
        return (pix, points, normals) if len(pix) else empty

    def _shade_foreground(
        self, prims: _Primitives, prim: np.ndarray, p_hit: np.ndarray, rd: np.ndarray, box_normal: np.ndarray
    ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        look, hand = self.config.look, prims.hand
        kind, local = prims.kind[prim], prims.local[prim]
        n_px = len(prim)
        normal = box_normal.copy()
        dorsal_cos = np.zeros(n_px)
        crease = np.zeros(n_px)
        material = np.full(n_px, MATERIAL_BOX)
        frac_all = np.zeros(n_px)
        sel = kind == KIND_CONE
        if sel.any():
            k = local[sel]
            a, b = hand.cone_a_m[k], hand.cone_b_m[k]
            n, frac = round_cone_normal(p_hit[sel], a, b, hand.cone_ra_m[k], hand.cone_rb_m[k])
            dorsal = _unit(
                (1.0 - frac)[:, None] * hand.cone_dorsal_a[k] + frac[:, None] * hand.cone_dorsal_b[k]
            )
            normal[sel], dorsal_cos[sel], frac_all[sel] = n, _dot(n, dorsal), frac
            length = np.linalg.norm(b - a, axis=1)
            gap_m = np.where(hand.cone_crease[k, 0], frac * length, np.inf)
            gap_m = np.minimum(gap_m, np.where(hand.cone_crease[k, 1], (1.0 - frac) * length, np.inf))
            crease[sel] = np.exp(-0.5 * (gap_m / look.crease_width_m) ** 2)
            nail = (
                hand.cone_has_nail[k]
                & (dorsal_cos[sel] > look.nail_cos_min)
                & (frac > look.nail_from_fraction)
            )
            material[sel] = np.where(nail, MATERIAL_NAIL, hand.cone_material[k])
        sel = kind == KIND_ELLIPSOID
        if sel.any():
            k = local[sel]
            n = ellipsoid_normal(
                p_hit[sel], hand.ellipsoid_centre_m[k], hand.ellipsoid_axes[k], hand.ellipsoid_semi_m[k]
            )
            normal[sel], dorsal_cos[sel], material[sel] = n, _dot(n, hand.ellipsoid_axes[k, 2]), MATERIAL_SKIN
        # Skin: palmar colour blending into the darker dorsal colour around the hand's sides,
        # darker in the joint creases (deeper on the palm side).
        w_dorsal = np.clip(0.5 + 0.5 * dorsal_cos / look.dorsal_blend_cos, 0.0, 1.0)
        skin = (1.0 - w_dorsal)[:, None] * _srgb_to_linear(look.palmar_skin_srgb) + w_dorsal[
            :, None
        ] * _srgb_to_linear(look.dorsal_skin_srgb)
        palmar_depth, dorsal_depth = look.crease_depth
        skin *= (1.0 - crease * ((1.0 - w_dorsal) * palmar_depth + w_dorsal * dorsal_depth))[:, None]
        is_skin, is_nail = material == MATERIAL_SKIN, material == MATERIAL_NAIL
        albedo = np.where(is_skin[:, None], skin, 0.0)
        edge = np.clip((frac_all - look.nail_edge_fraction) / look.nail_edge_blend, 0.0, 1.0)[:, None]
        nail_colour = (1.0 - edge) * _srgb_to_linear(look.nail_srgb) + edge * _srgb_to_linear(
            look.nail_edge_srgb
        )
        albedo = np.where(is_nail[:, None], nail_colour, albedo)
        albedo[material == MATERIAL_SLEEVE] = _srgb_to_linear(look.sleeve_srgb)
        is_box = material == MATERIAL_BOX
        if is_box.any():
            albedo[is_box] = _srgb_to_linear(prims.box_albedo_srgb[local[is_box]])
        specular = look.specular * np.select([is_nail, material == MATERIAL_SLEEVE], [3.0, 0.0], 1.0)
        return normal, self._shade(
            albedo, normal, rd, is_skin.astype(np.float64), specular, look.grazing_darkening
        )

    def _visibility(
        self, prims: _Primitives, fg_pix: np.ndarray, fg_points: np.ndarray, fg_normals: np.ndarray
    ) -> np.ndarray:
        """(H·W,) soft light visibility in [0, 1]: shadow rays from the hand's surface and from the
        background points that the hand's light-space footprint covers, at every other pixel,
        blurred and upsampled."""
        light, L, basis = self.config.light, self._to_light, self._light_basis
        cell = light.shadow_cell_m
        # Primitive footprints on the plane ⟂ the light (orthographic: sphere → disc).
        c_uv = prims.centres_m @ basis.T  # (Q, K, 2)
        r = prims.radii_m
        rects = np.floor(
            np.stack(
                [
                    (c_uv[..., 0] - r).min(1),
                    (c_uv[..., 0] + r).max(1),
                    (c_uv[..., 1] - r).min(1),
                    (c_uv[..., 1] + r).max(1),
                ],
                axis=1,
            )
            / cell
        )
        rects = rects.astype(np.int64)
        reach = float(np.max(prims.centres_m @ L + r))  # nothing beyond this along L casts a shadow
        lo, hi = rects[:, [0, 2]].min(0) * cell, (rects[:, [1, 3]].max(0) + 1) * cell
        near = np.all((self._bg_light_uv >= lo) & (self._bg_light_uv < hi), axis=1) & (
            self._bg_light_depth < reach
        )
        covered = np.zeros(len(self._rd), dtype=bool)
        covered[fg_pix] = True
        near &= ~covered[self._bg_index]
        fg = self._shadow_px[fg_pix]
        pix = np.concatenate([fg_pix[fg], self._bg_index[near]])
        origin = np.concatenate(
            [fg_points[fg] + _SHADOW_EPS_M * fg_normals[fg], self._bg_shadow_origin[near]]
        )
        cells = np.floor(origin @ basis.T / cell).astype(np.int64)
        element, prim = _cell_pairs(cells, rects)
        t = prims.intersect_light(origin[element], L, prim)
        h, w = self.intrinsics.height, self.intrinsics.width
        shadowed = np.zeros((h, w), dtype=np.float32)
        shadowed.ravel()[pix[element[np.isfinite(t)]]] = 1.0
        half = shadowed[::2, ::2]
        if light.shadow_softness_px > 0.0:
            half = cv2.GaussianBlur(half, (0, 0), 0.5 * light.shadow_softness_px)
        full = cv2.resize(half, (2 * half.shape[1], 2 * half.shape[0]), interpolation=cv2.INTER_LINEAR)[
            :h, :w
        ]
        return 1.0 - full.ravel().astype(np.float64)

    def _encode(self, color_linear: np.ndarray, frame_index: int) -> np.ndarray:
        sensor = self.config.sensor
        levels = len(self._srgb_lut) - 1
        srgb = self._srgb_lut[np.rint(np.clip(color_linear, 0.0, 1.0) * levels).astype(np.int32)]
        if sensor.blur_sigma_px > 0.0:
            srgb = cv2.GaussianBlur(srgb, (0, 0), sensor.blur_sigma_px)
        if sensor.noise_std > 0.0:
            # A frame's noise is a window of a fixed noise bank at a seeded row offset: per-frame
            # different, reproducible, and much cheaper than drawing H·W·3 normals every frame.
            offset = int(
                np.random.default_rng([sensor.seed, frame_index]).integers(len(self._noise) - len(srgb))
            )
            srgb += self._noise[offset : offset + len(srgb)]
        return np.clip(np.rint(srgb), 0, 255).astype(np.uint8)
