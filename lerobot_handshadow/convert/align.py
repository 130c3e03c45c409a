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

Work is limited to colour *target rectangles* (the whole image, an ROI, or small windows around
landmarks): each gets the *box* of depth pixels that can reach it (the slab of its rays between
the depths present, grown by ``AlignConfig.window_margin_px``), all boxes are splatted at once,
and inside a rectangle the result equals the full-frame alignment bit for bit.

Pixel coordinates: ``u`` right, ``v`` down, origin at the centre of the top-left pixel.
Lens distortion: :mod:`lerobot_handshadow.convert.lens`.
"""

from __future__ import annotations

import functools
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
    """Extra depth pixels around the depth box a colour ROI or window can see (footprints, neighbours)."""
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
    (metres). All per-pixel rays are computed once here; the alignment is vectorised numpy.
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
        hc, wc = color_intr.height, color_intr.width
        it = cfg.undistort_iterations
        # Depth rays rotated into the colour frame's orientation, so that p_color = z · ray + t.
        # (7, Hd, Wd) planes: z of the pixel centre's ray, then x, y, z of the rays through the
        # pixel's top-left and bottom-right corners (offset ∓0.5) as (tl_x, br_x, tl_y, …).
        ray = _grid_rays(depth_intr, 0.0, (hd, wd), it) @ self._R.T
        corner = _grid_rays(depth_intr, -0.5, (hd + 1, wd + 1), it) @ self._R.T
        corners = np.stack([corner[:-1, :-1], corner[1:, 1:]], axis=-1).reshape(hd, wd, 6)
        self._pixel_rays = _planes(np.concatenate([ray[..., 2:], corners], axis=-1))
        # Tangent-plane terms. With dz/du = a, dz/dv = b at depth z the surface tangents are
        # a·ray + z·dray_du and b·ray + z·dray_dv, so the normal ∝ a·(ray × dray_dv) +
        # b·(dray_du × ray) + z·(dray_du × dray_dv), and normal·ray = z·(dray_du × dray_dv)·ray.
        # Stored as (10, Hd, Wd) planes: the a, b and z terms (x, y, z each), then (dray_du × dray_dv)·ray.
        dray_du = 0.5 * (corner[:-1, 1:] + corner[1:, 1:] - corner[:-1, :-1] - corner[1:, :-1])
        dray_dv = 0.5 * (corner[1:, :-1] + corner[1:, 1:] - corner[:-1, :-1] - corner[:-1, 1:])
        cross_uv = np.cross(dray_du, dray_dv)
        n_z_dot_ray = np.einsum("hwc,hwc->hw", cross_uv, ray)[..., None]
        terms = np.concatenate([np.cross(ray, dray_dv), np.cross(dray_du, ray), cross_uv, n_z_dot_ray], -1)
        self._normal_terms = _planes(terms)
        # Undistorted colour pixel rays (x, y) with z = 1, as (2, Hc·Wc) rows.
        color_rays = _grid_rays(color_intr, 0.0, (hc, wc), it)
        self._color_rays = _planes(color_rays[..., :2]).reshape(2, hc * wc)
        # Where colour pixel rays cross the depth image: p_d = Rᵀ(s·r_c − t), so at depth-frame
        # inverse depth w (1/m) the normalised depth-image point is A + B·w, affine in w.
        # (4, Hc, Wc) planes A_x, A_y, B_x, B_y (float32: a far smaller error than the box margins).
        dir_d = color_rays @ self._R  # Rᵀ r_c
        origin_d = self._t @ self._R  # Rᵀ t
        a = dir_d[..., :2] / dir_d[..., 2:]
        self._reach = _planes(np.concatenate([a, a * origin_d[2] - origin_d[:2]], axis=-1))
        # Inverse depth-frame depths (1/m) of the valid range: (far, near).
        self._w_span = (1.0 / (self._raw_max * depth_units_m), 1.0 / (self._raw_min * depth_units_m))
        # Narrowing a box to the depths present pays only where depth moves the point (t ≠ 0).
        parallax_px = np.abs(self._reach[2:]).max(axis=(1, 2)) * [depth_intr.fx, depth_intr.fy]
        self._narrow_to_present = bool(parallax_px.max() * (self._w_span[1] - self._w_span[0]) >= 1.0)
        self._depth_f = np.array([[depth_intr.fx], [depth_intr.fy]])
        self._depth_c = np.array([[depth_intr.cx], [depth_intr.cy]])
        self._depth_size = np.array([[wd], [hd]])
        self._t_xy = np.array(self._t32[:2], dtype=np.float32).reshape(2, 1, 1)
        self._color_f = np.array([color_intr.fx, color_intr.fy], dtype=np.float32).reshape(2, 1, 1)
        self._color_c = np.array([color_intr.cx, color_intr.cy], dtype=np.float32).reshape(2, 1, 1)
        self._color_end = np.array([[wc], [hc]], dtype=np.float32)
        self._color_size = np.array([wc, hc])
        self._window_tables: dict[int, np.ndarray] = {}

    def align(self, depth_raw: np.ndarray, roi_px: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """Raw depth (Hd, Wd) uint16 → (Hc, Wc) float32 metres along the colour optical axis, 0 = hole.

        ``roi_px = (u0, v0, u1, v1)`` (colour pixels, end exclusive) limits the work to that region;
        pixels outside it are 0. Inside it the result equals the full-frame alignment.
        """
        self._check_depth(depth_raw)
        hc, wc = self.color_intr.height, self.color_intr.width
        out = np.zeros((hc, wc), dtype=np.float32)
        u0, v0, u1, v1 = (0, 0, wc, hc) if roi_px is None else (int(x) for x in roi_px)
        u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, wc), min(v1, hc)
        if u1 <= u0 or v1 <= v0:
            return out
        reach = self._reach[:, v0:v1, u0:u1]
        bounds = np.concatenate([reach.min(axis=(1, 2)), reach.max(axis=(1, 2))])[:, None]
        target_px = np.array([[u0], [v0]], dtype=np.int32)
        out[v0:v1, u0:u1] = self._align_rects(depth_raw, bounds, target_px, (v1 - v0, u1 - u0))
        return out

    def align_windows(self, depth_raw: np.ndarray, uv_px: np.ndarray, window_px: int) -> np.ndarray:
        """Raw depth (Hd, Wd) uint16 → (Hc, Wc) float32 metres along the colour optical axis, 0 = hole,
        aligned only in the ``window_px``-squares centred on ``np.rint(uv_px)`` (colour pixels).

        ``uv_px`` (N, 2) colour pixel coordinates (NaN rows are ignored); windows are clipped to the
        image. Inside the windows the result equals the full-frame :meth:`align`; elsewhere it is 0.
        """
        stack, usable, first_px = self._window_stack(depth_raw, uv_px, window_px)
        hc, wc = self.color_intr.height, self.color_intr.width
        out = np.zeros((hc, wc), dtype=np.float32)
        offsets = np.arange(window_px)
        uu = first_px[0, :, None, None] + offsets
        vv = first_px[1, :, None, None] + offsets[:, None]
        inside = (uu >= 0) & (uu < wc) & (vv >= 0) & (vv < hc)
        out.ravel()[(vv * wc + uu)[inside]] = stack[usable][inside]
        return out

    def align_window_stack(self, depth_raw: np.ndarray, uv_px: np.ndarray, window_px: int) -> np.ndarray:
        """Raw depth (Hd, Wd) uint16 → (N, w, w) float32 metres along the colour optical axis, 0 = hole:
        the full-frame alignment in the ``w = window_px`` square around ``np.rint(uv_px[i])``.

        Element ``[i, j, k]`` is colour pixel ``(u, v) = rint(uv_px[i]) + (k, j) - w // 2``; it is 0
        where that pixel lies outside the image or ``uv_px[i]`` is NaN. The layout of
        ``deproject.sample_depth``'s window gather, so ``stack.reshape(N, w * w)`` can replace it.
        """
        return self._window_stack(depth_raw, uv_px, window_px)[0]

    def _window_stack(
        self, depth_raw: np.ndarray, uv_px: np.ndarray, window_px: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`align_window_stack`, with (N,) which windows are a finite landmark's and overlap
        the image, and their first colour pixels (2, K) int32 ``(u, v)``."""
        self._check_depth(depth_raw)
        uv_px = np.asarray(uv_px, dtype=np.float64)
        if uv_px.ndim != 2 or uv_px.shape[1] != 2:
            raise ValueError(
                f"uv_px must be an (N, 2) array of colour pixel coordinates, got shape {uv_px.shape}"
            )
        if isinstance(window_px, bool) or not isinstance(window_px, int | np.integer) or not (
            window_px > 0 and window_px % 2 == 1
        ):
            raise ValueError(f"window_px must be a positive odd number of colour pixels, got {window_px!r}")
        w = int(window_px)
        stack = np.zeros((len(uv_px), w, w), dtype=np.float32)
        origin = np.rint(uv_px) - w // 2
        usable = ((origin > -w) & (origin < self._color_size)).all(axis=1)  # False for NaN
        first_px = origin[usable].T.astype(np.int32)
        if usable.any():
            center = np.minimum(np.maximum(first_px + w // 2, 0), self._color_size[:, None] - 1)
            table = self._window_table(w).take(center[1] * self.color_intr.width + center[0], axis=1)
            full_box = table[8:].astype(np.int64).reshape(2, 2, -1)
            stack[usable] = self._align_rects(depth_raw, table[:8], first_px, (w, w), full_box)
        return stack, usable, first_px

    def _window_table(self, window_px: int) -> np.ndarray:
        """(12, Hc·Wc) float32, for the ``window_px``-square centred on each colour pixel (clipped to
        the image): the minimum (4 rows) and maximum (4 rows) of :attr:`_reach` over it, then its
        depth box for the whole valid depth range (first col, row; end col, row). Made once per size."""
        table = self._window_tables.get(window_px)
        if table is None:
            half = window_px // 2
            lo = _sliding(self._reach, half, np.fmin, np.inf).reshape(4, -1)
            hi = _sliding(self._reach, half, np.fmax, -np.inf).reshape(4, -1)
            table = np.concatenate([lo, hi, *self._slab(lo, hi, *self._w_span)]).astype(np.float32)
            self._window_tables[window_px] = table
        return table

    def _check_depth(self, depth_raw: np.ndarray) -> None:
        hd, wd = self.depth_intr.height, self.depth_intr.width
        if depth_raw.shape != (hd, wd) or depth_raw.dtype != np.uint16:
            raise ValueError(
                f"depth_raw must be a ({hd}, {wd}) uint16 image as declared by the depth stream's "
                f"intrinsics, got shape {depth_raw.shape} dtype {depth_raw.dtype}"
            )

    def _align_rects(
        self,
        depth_raw: np.ndarray,
        bounds: np.ndarray,
        target_px: np.ndarray,
        target_shape: tuple[int, int],
        full_box: np.ndarray | None = None,
    ) -> np.ndarray:
        """Aligned depth (K, rows, cols) of K colour rectangles of one shape, their first pixels
        ``target_px`` (2, K) int32 ``(u, v)`` (maybe outside the image); ``bounds`` (8, K): the
        minimum and maximum of :attr:`_reach` over each rectangle's pixels inside the image;
        ``full_box`` (2, 2, K): their depth boxes (first pixel, end) for the whole depth range, if known."""
        count = target_px.shape[1]
        start, size = self._depth_boxes(depth_raw, bounds, full_box)
        if size.min() <= 0:
            return np.zeros((count, *target_shape), dtype=np.float32)
        index = _box_index(start, size, self.depth_intr.width)
        raw, rays = _cut(depth_raw, start, size, index), _cut(self._pixel_rays, start, size, index)
        # One large box (ROI, full frame) is mostly winners: its tangent-plane terms are a view.
        terms = _cut(self._normal_terms, start, size) if count == 1 else None
        return self._splat(raw, rays, index, terms, target_px, target_shape).reshape(count, *target_shape)

    def _depth_boxes(
        self, depth_raw: np.ndarray, bounds: np.ndarray, full_box: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Equal-sized depth-image boxes holding every depth pixel (with its neighbours) that can
        land in K colour rectangles (see :meth:`_align_rects`): first for the whole valid depth
        range, then narrowed to the depths present there. Returns each box's first pixel (2, K)
        ``(col, row)`` and the shared size (2,) ``(cols, rows)``."""
        lo, hi = bounds[:4], bounds[4:]
        start, size = self._fit(*(self._slab(lo, hi, *self._w_span) if full_box is None else full_box))
        if not self._narrow_to_present or size.min() <= 0:
            return start, size
        raw = _cut(depth_raw, start, size).reshape(start.shape[1], -1)
        valid = (raw >= self._raw_min) & (raw <= self._raw_max)
        # Windows without valid depth keep a one-depth slab (no depth pixel there can reach them).
        far = np.maximum(np.where(valid, raw, 0).max(axis=1), self._raw_min)
        near = np.minimum(np.where(valid, raw, self._raw_max).min(axis=1), far)
        units = self.depth_units_m
        return self._fit(*self._slab(lo, hi, 1.0 / (far * units), 1.0 / (near * units)))

    def _slab(
        self, lo: np.ndarray, hi: np.ndarray, w_far: np.ndarray | float, w_near: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Depth-image boxes, first pixel and end (2, K) ``(col, row)``, of the slabs of colour rays
        whose :attr:`_reach` values lie within ``lo``..``hi`` (4, K), between depth-frame inverse
        depths ``w_far``..``w_near`` (1/m), grown by ``window_margin_px`` (+1 for pixel edges)."""
        a_lo, b_lo, a_hi, b_hi = lo[:2], lo[2:], hi[:2], hi[2:]
        xy_lo = a_lo + np.minimum(b_lo * w_far, b_lo * w_near)
        xy_hi = a_hi + np.maximum(b_hi * w_far, b_hi * w_near)
        if self.depth_intr.has_distortion:
            # The distorted box: its corners, edge midpoints and centre bound it (mild lenses).
            mid = 0.5 * (xy_lo + xy_hi)
            xd, yd = distort_normalized(
                self.depth_intr,
                np.stack([xy_lo[0], mid[0], xy_hi[0]])[:, None],
                np.stack([xy_lo[1], mid[1], xy_hi[1]])[None],
            )
            points = np.stack([xd.reshape(9, -1), yd.reshape(9, -1)])
            xy_lo, xy_hi = points.min(axis=1), points.max(axis=1)
        m = self.config.window_margin_px + 1
        start = np.maximum(np.floor(xy_lo * self._depth_f + self._depth_c) - m, 0)
        end = np.minimum(np.ceil(xy_hi * self._depth_f + self._depth_c) + m + 1, self._depth_size)
        return start.astype(np.int64), end.astype(np.int64)

    def _fit(self, start: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One size (the largest) for boxes ``start``..``end`` (2, K) ``(col, row)``: each grows
        from its start, moved back where it would leave the depth image."""
        size = (end - start).max(axis=1)
        return np.minimum(start, self._depth_size - size[:, None]), size

    def _splat(
        self,
        raw: np.ndarray,
        rays: np.ndarray,
        depth_index: np.ndarray,
        box_terms: np.ndarray | None,
        target_px: np.ndarray,
        target_shape: tuple[int, int],
    ) -> np.ndarray:
        """Z-buffered footprint splatting of K depth boxes, each into its colour target rectangle.

        ``raw`` (K, rows, cols) uint16 and ``rays`` (7, K, rows, cols) (:attr:`_pixel_rays`) of
        boxes of the depth pixels ``depth_index`` (K, rows, cols) (flat), optionally with their
        tangent-plane terms ``box_terms`` (10, K, rows, cols) (else gathered for the winners only);
        the rectangles start at colour pixels ``target_px`` (2, K) ``(u, v)``. Returns
        (K · th · tw,) float32 colour-frame depth (m), 0 = hole. Footprints are clipped to the
        colour image and capped as in the full frame, so a rectangle pixel gets the full-frame
        winner when its box holds every depth pixel that can reach it, with its neighbours.

        Everything runs on the flattened boxes (contiguous 1-D arrays are far faster than small
        sliced 3-D ones): the right neighbour of pixel ``p`` is ``p + 1``, the lower ``p + cols``.
        """
        cfg = self.config
        count, rows, cols = raw.shape
        size = count * rows * cols
        th, tw = target_shape
        raw = raw.reshape(size)
        valid = (raw >= self._raw_min) & (raw <= self._raw_max)
        z = raw.astype(np.float32) * np.float32(self.depth_units_m)
        planes = rays.reshape(7, size)
        z_center = z * planes[0] + self._t32[2]
        ok = valid & (z_center > 1e-6)
        same_r = self._same_surface(z, ok, 1, _not_last(count * rows, cols))
        same_d = self._same_surface(z, ok, cols, _not_last(count, rows * cols, cols))
        with np.errstate(divide="ignore", invalid="ignore"):  # holes (z = 0) give inf / NaN, masked by ok
            # (u, v) × (top-left, bottom-right corner) → first and last covered colour column / row.
            uv = self._project(z, planes[1:].reshape(3, 2, size))
            lo, hi = np.ceil(np.fmin(uv[:, 0], uv[:, 1])), np.floor(np.fmax(uv[:, 0], uv[:, 1]))
            # Crack filling: stretch a footprint to meet its same-surface right / lower neighbour.
            hi[0, :-1] = np.where(same_r, np.fmax(hi[0, :-1], lo[0, 1:] - 1), hi[0, :-1])
            hi[1, :-cols] = np.where(same_d, np.fmax(hi[1, :-cols], lo[1, cols:] - 1), hi[1, :-cols])
            # The footprint [first, end) as in the full frame (clipped to the image, capped; exact
            # integers in float32) …
            first = np.maximum(lo, 0)
            end = np.minimum(np.minimum(hi + 1, self._color_end), first + np.float32(cfg.max_footprint_px))
            # … then its part inside its box's target rectangle.
            rect = target_px.astype(np.float32)[:, :, None]
            covered = np.maximum(first.reshape(2, count, -1), rect)
            n = np.minimum(end.reshape(2, count, -1), rect + np.array([[[tw]], [[th]]], np.float32)) - covered
            hit = np.flatnonzero(ok & (np.minimum(n[0], n[1]) > 0).reshape(size))  # False for NaN
        values = np.zeros(count * th * tw, dtype=np.float32)
        if hit.size == 0:
            return values
        nx, ny = n.reshape(2, size).take(hit, axis=1).astype(np.int64)
        du, dv = (covered - rect).reshape(2, size).take(hit, axis=1).astype(np.int64)
        # Positive float32 bit patterns order like the values: key = depth bits | box-stack index
        # (row-major inside a box, so depth ties go to the same pixel as in the full frame).
        key = (z_center[hit].view(np.int32).astype(np.int64) << 32) | hit
        base = (hit // (rows * cols)) * (th * tw) + dv * tw + du
        targets, keys = [base], [key]  # every footprint covers at least its first pixel
        foot = np.arange(hit.size)
        for dy in range(int(ny.max())):
            foot = foot[ny[foot] > dy] if dy else foot  # footprints at least dy + 1 pixels tall
            wide = foot
            for dx in range(int(nx[foot].max())):
                wide = wide[nx[wide] > dx] if dx else wide  # … and dx + 1 pixels wide
                if dx or dy:
                    targets.append(base[wide] + (dy * tw + dx))
                    keys.append(key[wide])
        zbuf = np.full(count * th * tw, _NO_SURFACE, dtype=np.int64)
        np.minimum.at(zbuf, np.concatenate(targets), np.concatenate(keys))
        pix = np.flatnonzero(zbuf != _NO_SURFACE)
        src = zbuf[pix] & 0xFFFFFFFF
        depth_c = z_center[src]
        if cfg.refine:
            wc = self.color_intr.width
            target, rest = np.divmod(pix, th * tw)
            offsets = (np.arange(th)[:, None] * wc + np.arange(tw)).ravel()
            color = (target_px[1] * wc + target_px[0]).take(target) + offsets.take(rest)
            color_rays = self._color_rays.take(color, axis=1)
            a, b = _surface_step(z, same_r, 1), _surface_step(z, same_d, cols)
            if box_terms is not None:  # the normal over the boxes, then at the winners
                terms = box_terms.reshape(10, size)
                normal = (a * terms[0:3] + b * terms[3:6] + z * terms[6:9]).take(src, axis=1)
                n_z_dot_ray = terms[9].take(src)
            else:  # the winners' terms
                terms = self._normal_terms.reshape(10, -1).take(depth_index.ravel().take(src), axis=1)
                normal = a.take(src) * terms[0:3] + b.take(src) * terms[3:6] + z.take(src) * terms[6:9]
                n_z_dot_ray = terms[9]
            depth_c = self._refine(z.take(src), normal, n_z_dot_ray, color_rays, depth_c)
        values[pix] = depth_c
        return values

    def _same_surface(self, z: np.ndarray, ok: np.ndarray, stride: int, inside: np.ndarray) -> np.ndarray:
        """(N − stride,) whether flat pixels ``p`` and ``p + stride`` are neighbours (``inside``) of
        one surface: both valid, depth step below ``same_surface_rel``."""
        rel = np.float32(self.config.same_surface_rel)
        near, far = z[:-stride], z[stride:]
        return ok[:-stride] & ok[stride:] & (np.abs(far - near) <= rel * near) & inside

    def _project(self, z: np.ndarray, rays: np.ndarray) -> np.ndarray:
        """Colour pixels (2, 2, N) ``(u, v)`` of the points ``z · rays + t`` (rays: (3, 2, N) planes);
        call under ``np.errstate``: holes (z = 0) give inf / NaN."""
        intr = self.color_intr
        inv_z = np.float32(1.0) / (z * rays[2] + self._t32[2])
        xy = (z * rays[:2] + self._t_xy) * inv_z
        if intr.has_distortion:
            xy = np.stack(distort_normalized(intr, xy[0], xy[1]))
        return xy * self._color_f + self._color_c

    def _refine(
        self,
        z_src: np.ndarray,
        normal: np.ndarray,
        n_z_dot_ray: np.ndarray,
        color_rays: np.ndarray,
        depth_c: np.ndarray,
    ) -> np.ndarray:
        """Depth where each colour ray ``(x, y, 1)`` (``color_rays``: (2, M)) meets the tangent plane
        (``normal`` (3, M), see ``__init__``) of its winning depth pixel (raw depth ``z_src`` m);
        ``depth_c`` where that is ill-posed."""
        tx, ty, tz = self._t32
        # normal · p_center with p_center = z·ray + t.
        num = z_src * z_src * n_z_dot_ray
        num += normal[0] * tx + normal[1] * ty + normal[2] * tz
        den = normal[0] * color_rays[0] + normal[1] * color_rays[1] + normal[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = num / den
        good = np.abs(s - depth_c) <= np.float32(self.config.refine_max_rel) * depth_c  # False for NaN
        return np.where(good, s, depth_c)


def _planes(a: np.ndarray) -> np.ndarray:
    """(H, W, C) → contiguous float32 (C, H, W) component planes."""
    return np.ascontiguousarray(np.moveaxis(a, -1, 0), dtype=np.float32)


@functools.lru_cache(maxsize=32)
def _not_last(blocks: int, length: int, stride: int = 1) -> np.ndarray:
    """(blocks · length − stride,) read-only flat mask: False where ``p`` is within ``stride`` of the
    end of its block of ``length`` (its ``p + stride`` neighbour lies in the next block)."""
    mask = np.ones((blocks, length), dtype=bool)
    mask[:, length - stride :] = False
    mask.flags.writeable = False
    return mask.reshape(-1)[:-stride]


def _box_index(start: np.ndarray, size: np.ndarray, width: int) -> np.ndarray:
    """(K, rows, cols) flat indices into an image ``width`` pixels wide of the boxes with first
    pixels ``start`` (2, K) ``(col, row)`` and ``size`` (2,) ``(cols, rows)``."""
    cols, rows = size.tolist()
    first = start[1] * width + start[0]
    return first[:, None, None] + (np.arange(rows)[:, None] * width + np.arange(cols))


def _cut(
    image: np.ndarray, start: np.ndarray, size: np.ndarray, index: np.ndarray | None = None
) -> np.ndarray:
    """(..., H, W) image → (..., K, rows, cols) boxes (see :func:`_box_index`; ``index``: theirs if
    already made). One box is a view, several are gathered."""
    if start.shape[1] == 1:
        (c0, r0), (cols, rows) = start[:, 0].tolist(), size.tolist()
        return image[..., None, r0 : r0 + rows, c0 : c0 + cols]
    index = _box_index(start, size, image.shape[-1]) if index is None else index
    return image.reshape(*image.shape[:-2], -1).take(index, axis=-1)


def _sliding(planes: np.ndarray, half: int, op: np.ufunc, fill: float) -> np.ndarray:
    """``op``-reduction (e.g. ``np.fmin``) of (C, H, W) planes over the (2·half + 1)-square around
    each pixel, ignoring what lies outside the image (padded with ``fill``)."""
    _, h, w = planes.shape
    padded = np.pad(planes, ((0, 0), (half, half), (half, half)), constant_values=fill)
    rows = padded[:, :, : w].copy()
    for shift in range(1, 2 * half + 1):
        op(rows, padded[:, :, shift : shift + w], out=rows)
    out = rows[:, :h].copy()
    for shift in range(1, 2 * half + 1):
        op(out, rows[:, shift : shift + h], out=out)
    return out


def _surface_step(z: np.ndarray, same: np.ndarray, stride: int) -> np.ndarray:
    """dz per step of ``stride`` flat pixels (1: u, cols: v): the mean of the steps to the
    same-surface neighbours (``same``: (N − stride,) between ``p`` and ``p + stride``), a central
    difference, one-sided where only one neighbour is, 0 where none is."""
    size = z.size
    step = np.zeros(size + stride, dtype=np.float32)
    count = np.zeros(size + stride, dtype=np.float32)
    step[stride:size] = np.where(same, z[stride:] - z[:-stride], np.float32(0.0))
    count[stride:size] = same
    return (step[:size] + step[stride:]) / np.maximum(count[:size] + count[stride:], np.float32(1.0))
