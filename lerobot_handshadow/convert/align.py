"""Depth → colour alignment: every colour pixel gets the metric depth of the surface it sees.

Forward mapping with a z-buffer. Each valid depth pixel is lifted to 3-D in the depth optical
frame (``p_depth_m = z · ray``), moved to the colour optical frame (``p_color_m = R p + t``)
and its *footprint* (the pixel square, through its two opposite corners) is projected into the
colour image; every colour pixel centre inside the footprint is a candidate, and the nearest
surface wins (``np.minimum.at`` on a key ordered by depth). Footprints of neighbouring depth
pixels of one surface (relative depth step below ``AlignConfig.same_surface_rel``) are stretched
to meet, which closes the cracks forward mapping leaves; nothing is stretched into a hole or
across a depth discontinuity, so holes stay holes. Finally each winning colour pixel's depth is
refined by intersecting its own ray with the local tangent plane of the surface (exact for
planes, instead of copying the depth-pixel centre's value over the whole footprint).

Pixel coordinates: ``u`` right, ``v`` down, origin at the centre of the top-left pixel.
Lens distortion: :mod:`lerobot_handshadow.convert.lens`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_handshadow.convert.lens import check_model, distort_normalized, pixel_rays
from lerobot_handshadow.types import Intrinsics, RigidTransform

_NO_SURFACE = np.iinfo(np.int64).max


@dataclass(frozen=True)
class AlignConfig:
    """Parameters of :class:`DepthAligner`."""

    min_depth_m: float = 0.1
    """Raw depth nearer than this is a hole (D400 cameras cannot measure nearer; the paper's 0.1 m)."""
    max_depth_m: float = 5.0
    """Raw depth farther than this is a hole (the paper's 5 m validity limit)."""
    same_surface_rel: float = 0.03
    """Neighbouring depth pixels whose depths differ by less than this fraction are one surface:
    their footprints are joined (crack filling) and used for the tangent plane."""
    max_footprint_px: int = 8
    """Cap on the colour pixels one depth footprint may cover per axis (guards degenerate poses)."""
    window_margin_px: int = 2
    """Extra depth pixels around the depth window an ROI can see (footprints and neighbours)."""
    refine: bool = True
    """Intersect each colour pixel's ray with the local surface plane (else: footprint-centre depth)."""
    refine_max_rel: float = 0.05
    """Refined depth may differ from the footprint-centre depth by at most this fraction."""
    undistort_iterations: int = 20
    """Fixed-point iterations when inverting a lens distortion model."""


def _grid_rays(intr: Intrinsics, offset_px: float, shape: tuple[int, int], iterations: int) -> np.ndarray:
    """Rays through a regular grid of pixel positions ``(col + offset, row + offset)``."""
    rows, cols = shape
    u, v = np.meshgrid(np.arange(cols) + offset_px, np.arange(rows) + offset_px)
    return pixel_rays(intr, np.stack([u, v], axis=-1), iterations)


class DepthAligner:
    """Align raw depth images of one stream to the image grid of a colour stream.

    ``depth_to_color`` maps points from the depth optical frame to the colour optical frame
    (metres). All per-pixel rays are computed once here; :meth:`align` is vectorised numpy.
    """

    def __init__(
        self,
        depth_intr: Intrinsics,
        color_intr: Intrinsics,
        depth_to_color: RigidTransform,
        depth_units_m: float,
        config: AlignConfig | None = None,
    ) -> None:
        if not np.isfinite(depth_units_m) or depth_units_m <= 0:
            raise ValueError(f"depth_units_m must be a positive number of metres, got {depth_units_m!r}")
        check_model(depth_intr, "depth")
        check_model(color_intr, "colour")
        self.depth_intr = depth_intr
        self.color_intr = color_intr
        self.depth_to_color = depth_to_color
        self.depth_units_m = float(depth_units_m)
        self.config = cfg = config or AlignConfig()
        self._R = np.asarray(depth_to_color.R, dtype=np.float64)
        self._t = np.asarray(depth_to_color.t_m, dtype=np.float64)
        self._t32 = [np.float32(x) for x in self._t]
        # Valid raw depth codes.
        self._raw_min = max(int(np.ceil(cfg.min_depth_m / depth_units_m)), 1)
        self._raw_max = min(int(np.floor(cfg.max_depth_m / depth_units_m)), np.iinfo(np.uint16).max)
        hd, wd = depth_intr.height, depth_intr.width
        it = cfg.undistort_iterations
        # Component planes (3, H, W) of depth rays rotated into the colour frame's orientation,
        # so that p_color = z · ray + t: pixel centres, and pixel corners (offset -0.5).
        ray = _grid_rays(depth_intr, 0.0, (hd, wd), it) @ self._R.T
        corner = _grid_rays(depth_intr, -0.5, (hd + 1, wd + 1), it) @ self._R.T
        self._ray = _planes(ray)
        self._corner = _planes(corner)
        # Tangent-plane terms. With dz/du = a, dz/dv = b at depth z the surface tangents are
        # a·ray + z·dray_du and b·ray + z·dray_dv, so the normal ∝ a·(ray × dray_dv) +
        # b·(dray_du × ray) + z·(dray_du × dray_dv), and normal·ray = z·(dray_du × dray_dv)·ray.
        dray_du = 0.5 * (corner[:-1, 1:] + corner[1:, 1:] - corner[:-1, :-1] - corner[1:, :-1])
        dray_dv = 0.5 * (corner[1:, :-1] + corner[1:, 1:] - corner[:-1, :-1] - corner[:-1, 1:])
        cross_uv = np.cross(dray_du, dray_dv)
        self._n_a = _planes(np.cross(ray, dray_dv))
        self._n_b = _planes(np.cross(dray_du, ray))
        self._n_z = _planes(cross_uv)
        self._n_z_dot_ray = np.ascontiguousarray(np.einsum("hwc,hwc->hw", cross_uv, ray), dtype=np.float32)
        # Undistorted colour pixel rays (x, y) with z = 1.
        self._color_rays = _planes(
            _grid_rays(color_intr, 0.0, (color_intr.height, color_intr.width), it)[..., :2]
        )

    def align(self, depth_raw: np.ndarray, roi_px: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """Raw depth (Hd, Wd) uint16 → (Hc, Wc) float32 metres along the colour optical axis, 0 = hole.

        ``roi_px = (u0, v0, u1, v1)`` (colour pixels, end exclusive) limits the work to that region;
        pixels outside it are 0. Inside it the result equals the full-frame alignment.
        """
        hd, wd = self.depth_intr.height, self.depth_intr.width
        hc, wc = self.color_intr.height, self.color_intr.width
        if depth_raw.shape != (hd, wd) or depth_raw.dtype != np.uint16:
            raise ValueError(
                f"depth_raw must be a ({hd}, {wd}) uint16 image as declared by the depth stream's "
                f"intrinsics, got shape {depth_raw.shape} dtype {depth_raw.dtype}"
            )
        out = np.zeros((hc, wc), dtype=np.float32)
        u0, v0, u1, v1 = (0, 0, wc, hc) if roi_px is None else (int(x) for x in roi_px)
        roi = (max(u0, 0), max(v0, 0), min(u1, wc), min(v1, hc))
        window = self._window(depth_raw, roi)
        if window is None:
            return out
        raw = depth_raw[window[0] : window[1], window[2] : window[3]]
        valid = (raw >= self._raw_min) & (raw <= self._raw_max)
        z = raw.astype(np.float32) * np.float32(self.depth_units_m)
        pix, src, depth_c, same_r, same_d = self._splat(z, valid, window, roi)
        if pix.size == 0:
            return out
        u0, v0, u1, v1 = roi
        roi_w = u1 - u0
        if self.config.refine:
            flat = (v0 + pix // roi_w) * wc + (u0 + pix % roi_w)
            color_rays = (self._color_rays[0].ravel().take(flat), self._color_rays[1].ravel().take(flat))
            depth_c = self._refine(z, same_r, same_d, window, src, color_rays, depth_c)
        roi_depth = np.zeros((v1 - v0) * roi_w, dtype=np.float32)
        roi_depth[pix] = depth_c
        out[v0:v1, u0:u1] = roi_depth.reshape(v1 - v0, roi_w)
        return out

    def _splat(
        self,
        z: np.ndarray,
        valid: np.ndarray,
        window: tuple[int, int, int, int],
        roi: tuple[int, int, int, int],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Z-buffered footprint splatting of the window's depth pixels into the ROI.

        Returns the covered ROI pixels (flat ROI indices), their winning depth pixels (flat
        window indices), the winners' colour-frame depth, and the same-surface masks.
        """
        cfg = self.config
        r0, r1, c0, c1 = window
        u0, v0, u1, v1 = roi
        z_center = z * self._ray[2, r0:r1, c0:c1] + self._t32[2]
        ua, va = self._project(z, self._corner[:, r0:r1, c0:c1])
        ub, vb = self._project(z, self._corner[:, r0 + 1 : r1 + 1, c0 + 1 : c1 + 1])
        x0, x1 = np.ceil(np.fmin(ua, ub)), np.floor(np.fmax(ua, ub))
        y0, y1 = np.ceil(np.fmin(va, vb)), np.floor(np.fmax(va, vb))
        ok = valid & (z_center > 1e-6)
        rel = np.float32(cfg.same_surface_rel)
        same_r = ok[:, :-1] & ok[:, 1:] & (np.abs(z[:, 1:] - z[:, :-1]) <= rel * z[:, :-1])
        same_d = ok[:-1, :] & ok[1:, :] & (np.abs(z[1:, :] - z[:-1, :]) <= rel * z[:-1, :])
        # Crack filling: stretch a footprint to meet its same-surface right / lower neighbour.
        x1[:, :-1] = np.where(same_r, np.fmax(x1[:, :-1], x0[:, 1:] - 1), x1[:, :-1])
        y1[:-1, :] = np.where(same_d, np.fmax(y1[:-1, :], y0[1:, :] - 1), y1[:-1, :])
        sel = np.flatnonzero(ok)
        fx0 = np.maximum(x0.ravel()[sel], u0).astype(np.int32)
        fy0 = np.maximum(y0.ravel()[sel], v0).astype(np.int32)
        nx = np.minimum(np.minimum(x1.ravel()[sel], u1 - 1) - fx0 + 1, cfg.max_footprint_px).astype(np.int32)
        ny = np.minimum(np.minimum(y1.ravel()[sel], v1 - 1) - fy0 + 1, cfg.max_footprint_px).astype(np.int32)
        hit = np.flatnonzero((nx > 0) & (ny > 0))
        empty = np.zeros(0, dtype=np.int64)
        if hit.size == 0:
            return empty, empty, np.zeros(0, dtype=np.float32), same_r, same_d
        sel, nx, ny = sel[hit], nx[hit], ny[hit]
        z_flat = z_center.ravel()
        # Positive float32 bit patterns order like the values: key = depth bits | window index.
        key = (z_flat[sel].view(np.int32).astype(np.int64) << 32) | sel
        roi_w = u1 - u0
        base = (fy0[hit] - v0) * roi_w + (fx0[hit] - u0)
        targets, keys = [base], [key]  # every footprint covers at least its first pixel
        rows = np.arange(sel.size)
        for dy in range(int(ny.max())):
            rows = rows[ny[rows] > dy] if dy else rows  # footprints at least dy + 1 pixels tall
            cols = rows
            for dx in range(int(nx[rows].max())):
                cols = cols[nx[cols] > dx] if dx else cols  # … and dx + 1 pixels wide
                if dx or dy:
                    targets.append(base[cols] + (dy * roi_w + dx))
                    keys.append(key[cols])
        zbuf = np.full((v1 - v0) * roi_w, _NO_SURFACE, dtype=np.int64)
        np.minimum.at(zbuf, np.concatenate(targets), np.concatenate(keys))
        pix = np.flatnonzero(zbuf != _NO_SURFACE)
        src = zbuf[pix] & 0xFFFFFFFF
        return pix, src, z_flat[src], same_r, same_d

    def _project(self, z: np.ndarray, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Colour pixels (u, v) of the points ``z · rays + t`` (rays: (3, h, w) planes)."""
        intr = self.color_intr
        tx, ty, tz = self._t32
        with np.errstate(divide="ignore", invalid="ignore"):  # holes (z = 0) give inf / NaN
            inv_z = np.float32(1.0) / (z * rays[2] + tz)
            x = (z * rays[0] + tx) * inv_z
            y = (z * rays[1] + ty) * inv_z
            x, y = distort_normalized(intr, x, y)
        return x * np.float32(intr.fx) + np.float32(intr.cx), y * np.float32(intr.fy) + np.float32(intr.cy)

    def _refine(
        self,
        z: np.ndarray,
        same_r: np.ndarray,
        same_d: np.ndarray,
        window: tuple[int, int, int, int],
        src: np.ndarray,
        color_rays: tuple[np.ndarray, np.ndarray],
        depth_c: np.ndarray,
    ) -> np.ndarray:
        """Depth where each colour ray ``(x, y, 1)`` meets the tangent plane of its winning depth
        pixel ``src`` (flat window index); ``depth_c`` where that is ill-posed."""
        r0, r1, c0, c1 = window
        win = (slice(r0, r1), slice(c0, c1))
        a = _surface_step(z, same_r, axis=1)
        b = _surface_step(z, same_d, axis=0)
        normal = [
            (a * self._n_a[i][win] + b * self._n_b[i][win] + z * self._n_z[i][win]).ravel().take(src)
            for i in range(3)
        ]
        z_src = z.ravel().take(src)
        tx, ty, tz = self._t32
        # normal · p_center with p_center = z·ray + t.
        num = z_src * z_src * self._n_z_dot_ray[win].ravel().take(src)
        num += normal[0] * tx + normal[1] * ty + normal[2] * tz
        den = normal[0] * color_rays[0] + normal[1] * color_rays[1] + normal[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = num / den
        good = np.abs(s - depth_c) <= np.float32(self.config.refine_max_rel) * depth_c  # False for NaN
        return np.where(good, s, depth_c)

    def _window(
        self, depth_raw: np.ndarray, roi: tuple[int, int, int, int]
    ) -> tuple[int, int, int, int] | None:
        """Depth rows/cols ``(r0, r1, c0, c1)`` whose pixels can land in the colour ROI: first for
        the whole valid depth range, then narrowed to the depths present in that window."""
        u0, v0, u1, v1 = roi
        if u1 <= u0 or v1 <= v0:
            return None
        units = self.depth_units_m
        window = self._slab_window(roi, self._raw_min * units, self._raw_max * units)
        if window is None:
            return None
        raw = depth_raw[window[0] : window[1], window[2] : window[3]]
        present = raw[(raw >= self._raw_min) & (raw <= self._raw_max)]
        if present.size == 0:
            return None
        return self._slab_window(roi, int(present.min()) * units, int(present.max()) * units)

    def _slab_window(
        self, roi: tuple[int, int, int, int], z_min_m: float, z_max_m: float
    ) -> tuple[int, int, int, int] | None:
        """Depth-image window of the slab of ROI rays between depth-frame depths z_min_m, z_max_m.

        The slab is convex: the projections of its vertices (and edge midpoints, for distorted
        lenses) bound it; ``window_margin_px`` (+1 for the ROI's pixel edges) is added around.
        Plain floats: 18 points are cheaper in Python than in numpy.
        """
        u0, v0, u1, v1 = roi
        us = (u0, (u0 + u1 - 1) // 2, u1 - 1)
        vs = (v0, (v0 + v1 - 1) // 2, v1 - 1)
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self._R.tolist()
        tx, ty, tz = self._t.tolist()
        rt_t_z = tx * r02 + ty * r12 + tz * r22  # (R^T t)_z
        di = self.depth_intr
        xs, ys = [], []
        for v in vs:
            for u in us:
                x, y = float(self._color_rays[0, v, u]), float(self._color_rays[1, v, u])
                rt_r_z = x * r02 + y * r12 + r22  # (R^T r_c)_z with r_c = (x, y, 1)
                for z_d in (z_min_m, z_max_m):
                    # Colour-frame depth s where the ray's depth-frame depth is z_d; p_d = R^T (s r_c - t).
                    s = (z_d + rt_t_z) / rt_r_z
                    px, py, pz = s * x - tx, s * y - ty, s - tz
                    dz = px * r02 + py * r12 + pz * r22
                    if dz > 1e-6:
                        xs.append((px * r00 + py * r10 + pz * r20) / dz)
                        ys.append((px * r01 + py * r11 + pz * r21) / dz)
        if not xs:
            return None
        xd, yd = distort_normalized(di, np.array(xs), np.array(ys))
        m = self.config.window_margin_px + 1
        c0 = max(int(np.floor(xd.min() * di.fx + di.cx)) - m, 0)
        c1 = min(int(np.ceil(xd.max() * di.fx + di.cx)) + m + 1, di.width)
        r0 = max(int(np.floor(yd.min() * di.fy + di.cy)) - m, 0)
        r1 = min(int(np.ceil(yd.max() * di.fy + di.cy)) + m + 1, di.height)
        if c1 <= c0 or r1 <= r0:
            return None
        return r0, r1, c0, c1


def _planes(a: np.ndarray) -> np.ndarray:
    """(H, W, C) → contiguous float32 (C, H, W) component planes."""
    return np.ascontiguousarray(np.moveaxis(a, -1, 0), dtype=np.float32)


def _surface_step(z: np.ndarray, same: np.ndarray, axis: int) -> np.ndarray:
    """dz per pixel step along ``axis`` (1: u, 0: v): the mean of the steps to the same-surface
    neighbours (a central difference), one-sided where only one neighbour is, 0 where none is."""
    h, w = z.shape
    shape = (h, w + 1) if axis == 1 else (h + 1, w)
    inner = (slice(None), slice(1, -1)) if axis == 1 else (slice(1, -1), slice(None))
    lo = (slice(None), slice(None, -1)) if axis == 1 else (slice(None, -1), slice(None))
    hi = (slice(None), slice(1, None)) if axis == 1 else (slice(1, None), slice(None))
    step = np.zeros(shape, dtype=np.float32)
    count = np.zeros(shape, dtype=np.float32)
    step[inner] = np.where(same, z[hi] - z[lo], np.float32(0.0))
    count[inner] = same
    return (step[lo] + step[hi]) / np.maximum(count[lo] + count[hi], np.float32(1.0))
