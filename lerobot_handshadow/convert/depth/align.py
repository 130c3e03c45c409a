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
Lens distortion: :mod:`lerobot_handshadow.camera.lens`.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import as_strided

from lerobot_handshadow.camera.lens import check_model, distort_normalized, pixel_rays
from lerobot_handshadow.types import Intrinsics, RigidTransform

_NO_SURFACE = 0x7FFFFFFF << 32
"""Z-buffer key of a colour pixel no footprint covers: above every depth key, box index 0."""
_RAW_CODES = np.iinfo(np.uint16).max + 1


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
        self._raw_max = min(int(np.floor(cfg.max_depth_m / depth_units_m)), _RAW_CODES - 1)
        codes = np.arange(_RAW_CODES)
        valid = (codes >= self._raw_min) & (codes <= self._raw_max)
        # Raw code → the code where valid, else 0 (uint16); → depth (float32 m) where valid, else NaN.
        self._valid_code = np.where(valid, codes, 0).astype(np.uint16)
        z_m = codes.astype(np.float32) * np.float32(depth_units_m)
        self._code_z_m = np.where(valid, z_m, np.float32(np.nan))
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
        # A pixel whose raw depth is valid lies in front of the colour camera: then validity alone
        # marks the usable pixels (z_center is monotonic in z, so its value at min_depth_m decides).
        z_center_min = self._code_z_m[self._raw_min] * self._pixel_rays[0] + self._t32[2]
        self._valid_is_usable = bool((self._pixel_rays[0] > 0).all() and (z_center_min > 1e-6).all())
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
        # (4, Hc, Wc) float64 planes A_x, A_y, B_x, B_y (float64: boxes are not grown by rounding).
        dir_d = color_rays @ self._R  # Rᵀ r_c
        origin_d = self._t @ self._R  # Rᵀ t
        a = dir_d[..., :2] / dir_d[..., 2:]
        self._reach = np.stack([a[..., 0], a[..., 1], a[..., 0] * origin_d[2] - origin_d[0],
                                a[..., 1] * origin_d[2] - origin_d[1]])
        # Inverse depth-frame depths (1/m) of the valid range: (far, near).
        self._w_span = (1.0 / (self._raw_max * depth_units_m), 1.0 / (self._raw_min * depth_units_m))
        # Narrowing a box to the depths present pays only where depth moves the point (t ≠ 0).
        parallax_px = np.abs(self._reach[2:]).max(axis=(1, 2)) * [depth_intr.fx, depth_intr.fy]
        self._narrow_to_present = bool(parallax_px.max() * (self._w_span[1] - self._w_span[0]) >= 1.0)
        self._depth_f = np.array([[depth_intr.fx], [depth_intr.fy]])
        self._depth_c = np.array([[depth_intr.cx], [depth_intr.cy]])
        self._depth_size = np.array([[wd], [hd]])
        self._t_col = np.array(self._t32, dtype=np.float32).reshape(3, 1)
        self._color_fc = [np.float32(x) for x in (color_intr.fx, color_intr.cx, color_intr.fy, color_intr.cy)]
        self._color_end = np.array([[[wc]], [[hc]]], dtype=np.float32)
        self._color_size = np.array([wc, hc])
        self._max_footprint = np.float32(cfg.max_footprint_px)
        self._refine_max_rel = np.float32(cfg.refine_max_rel)
        self._window_tables: dict[int, tuple[np.ndarray | None, np.ndarray]] = {}

    @functools.cached_property
    def _pixel_ray_rows(self) -> np.ndarray:
        """:attr:`_pixel_rays` as (Hd·Wd, 8) rows (one pad column): 32-byte rows gather fastest
        when many small boxes are cut (made on the first use)."""
        rows = np.zeros((self.depth_intr.height * self.depth_intr.width, 8), dtype=np.float32)
        rows[:, :7] = self._pixel_rays.reshape(7, -1).T
        return rows

    @functools.cached_property
    def _normal_term_rows(self) -> np.ndarray:
        """:attr:`_normal_terms` as (Hd·Wd, 10) rows, to gather at the winners of small boxes
        (made on the first use)."""
        return np.ascontiguousarray(self._normal_terms.reshape(10, -1).T)

    @functools.cached_property
    def _reach_bounds(self) -> np.ndarray:
        """(8, 1) minimum and maximum of :attr:`_reach` over the whole colour image."""
        return np.concatenate([self._reach.min(axis=(1, 2)), self._reach.max(axis=(1, 2))])[:, None]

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
        if (u0, v0, u1, v1) == (0, 0, wc, hc):
            bounds = self._reach_bounds
        else:
            reach = self._reach[:, v0:v1, u0:u1]
            bounds = np.concatenate([reach.min(axis=(1, 2)), reach.max(axis=(1, 2))])[:, None]
        target_px = np.array([[u0], [v0]], dtype=np.int32)
        sources = _Sources([depth_raw], [1])
        out[v0:v1, u0:u1] = self._align_rects(sources, bounds, target_px, (v1 - v0, u1 - u0))
        return out

    def align_windows(self, depth_raw: np.ndarray, uv_px: np.ndarray, window_px: int) -> np.ndarray:
        """Raw depth (Hd, Wd) uint16 → (Hc, Wc) float32 metres along the colour optical axis, 0 = hole,
        aligned only in the ``window_px``-squares centred on ``np.rint(uv_px)`` (colour pixels).

        ``uv_px`` (N, 2) colour pixel coordinates (NaN rows are ignored); windows are clipped to the
        image. Inside the windows the result equals the full-frame :meth:`align`; elsewhere it is 0.
        """
        stack, usable, first_px = self._window_stack([depth_raw], _landmark_rows(uv_px)[None], window_px)
        hc, wc = self.color_intr.height, self.color_intr.width
        out = np.zeros((hc, wc), dtype=np.float32)
        offsets = np.arange(window_px)
        uu = first_px[0, :, None, None] + offsets
        vv = first_px[1, :, None, None] + offsets[:, None]
        inside = (uu >= 0) & (uu < wc) & (vv >= 0) & (vv < hc)
        out.ravel()[(vv * wc + uu)[inside]] = stack[0][usable[0]][inside]
        return out

    def align_window_stack(self, depth_raw: np.ndarray, uv_px: np.ndarray, window_px: int) -> np.ndarray:
        """Raw depth (Hd, Wd) uint16 → (N, w, w) float32 metres along the colour optical axis, 0 = hole:
        the full-frame alignment in the ``w = window_px`` square around ``np.rint(uv_px[i])``.

        Element ``[i, j, k]`` is colour pixel ``(u, v) = rint(uv_px[i]) + (k, j) - w // 2``; it is 0
        where that pixel lies outside the image or ``uv_px[i]`` is NaN. The layout of
        ``deproject.sample_depth``'s window gather, so ``stack.reshape(N, w * w)`` can replace it.
        """
        return self._window_stack([depth_raw], _landmark_rows(uv_px)[None], window_px)[0][0]

    def align_window_stacks(
        self, depth_raws: Sequence[np.ndarray], uv_px: np.ndarray, window_px: int
    ) -> np.ndarray:
        """:meth:`align_window_stack` of F frames in one call: raw depth images ``depth_raws`` (F of
        (Hd, Wd) uint16) and their landmarks ``uv_px`` (F, N, 2) colour pixels → (F, N, w, w) float32
        metres, 0 = hole; ``[f]`` equals ``align_window_stack(depth_raws[f], uv_px[f], window_px)``.

        All windows are splatted together, so numpy's per-call cost (most of a frame's ≈ 120 small
        operations) is paid once per call instead of once per frame.
        """
        uv_px = np.asarray(uv_px, dtype=np.float64)
        if uv_px.ndim != 3 or uv_px.shape[2] != 2 or uv_px.shape[0] != len(depth_raws):
            raise ValueError(
                f"uv_px must be an (F, N, 2) array of colour pixel coordinates for the F = {len(depth_raws)} "
                f"depth images, got shape {uv_px.shape}"
            )
        return self._window_stack(depth_raws, uv_px, window_px)[0]

    def _window_stack(
        self, depth_raws: Sequence[np.ndarray], uv_px: np.ndarray, window_px: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`align_window_stacks` of float64 ``uv_px`` (F, N, 2), with (F, N) which windows are a
        finite landmark's and overlap the image, and their first colour pixels (2, K) int32 ``(u, v)``
        (frame-major)."""
        for depth_raw in depth_raws:
            self._check_depth(depth_raw)
        if isinstance(window_px, bool) or not isinstance(window_px, int | np.integer) or not (
            window_px > 0 and window_px % 2 == 1
        ):
            raise ValueError(f"window_px must be a positive odd number of colour pixels, got {window_px!r}")
        w = int(window_px)
        frames, n = uv_px.shape[:2]
        origin = np.rint(uv_px.reshape(-1, 2)) - w // 2
        inside = (origin > -w) & (origin < self._color_size)  # False for NaN
        usable = inside[:, 0] & inside[:, 1]
        count = np.count_nonzero(usable)
        every = count == len(origin)
        first_px = (origin if every else origin[usable]).T.astype(np.int32)
        if count == 0:
            return np.zeros((frames, n, w, w), dtype=np.float32), usable.reshape(frames, n), first_px
        per_image = [n] * frames if every else usable.reshape(frames, n).sum(axis=1).tolist()
        bounds_table, box_table = self._window_table(w)
        slot_width = self.color_intr.width + w - 1
        slot = first_px[1] * slot_width + first_px[0] + (w - 1) * (slot_width + 1)
        bounds = None if bounds_table is None else bounds_table.take(slot, axis=1)
        full_box = box_table.take(slot, axis=1).reshape(2, 2, count)
        windows = self._align_rects(_Sources(depth_raws, per_image), bounds, first_px, (w, w), full_box)
        usable = usable.reshape(frames, n)
        if every:
            return windows.reshape(frames, n, w, w), usable, first_px
        stack = np.zeros((frames, n, w, w), dtype=np.float32)
        stack[usable] = windows
        return stack, usable, first_px

    def _window_table(self, window_px: int) -> tuple[np.ndarray | None, np.ndarray]:
        """For the ``window_px``-square at every first colour pixel ``(u0, v0)`` from which it
        overlaps the image (slot ``(v0 + w − 1)·(Wc + w − 1) + u0 + w − 1``), the minimum (4 rows)
        and maximum (4 rows) of :attr:`_reach` over the square of the same size centred on its
        centre clipped to the image (float32; only kept where boxes are narrowed to the depths
        present), and that square's depth box for the whole valid depth range (int32 first col,
        row; cols, rows; from the float64 values, so not grown by rounding). Made once per size."""
        tables = self._window_tables.get(window_px)
        if tables is None:
            half = window_px // 2
            hc, wc = self.color_intr.height, self.color_intr.width
            lo = _sliding(self._reach, half, np.fmin, np.inf).reshape(4, -1)
            hi = _sliding(self._reach, half, np.fmax, -np.inf).reshape(4, -1)
            cols = np.clip(np.arange(wc + window_px - 1) - half, 0, wc - 1)
            rows = np.clip(np.arange(hc + window_px - 1) - half, 0, hc - 1)
            slot_centre = (rows[:, None] * wc + cols).ravel()
            box = np.concatenate(self._slab(lo, hi, *self._w_span)).astype(np.int32).take(slot_centre, axis=1)
            bounds = None  # float32: the per-frame slabs need no more (the boxes have a pixel to spare)
            if self._narrow_to_present:
                bounds = np.concatenate([lo, hi]).astype(np.float32).take(slot_centre, axis=1)
            tables = self._window_tables[window_px] = bounds, box
        return tables

    def _check_depth(self, depth_raw: np.ndarray) -> None:
        hd, wd = self.depth_intr.height, self.depth_intr.width
        if depth_raw.shape != (hd, wd) or depth_raw.dtype != np.uint16:
            raise ValueError(
                f"depth_raw must be a ({hd}, {wd}) uint16 image as declared by the depth stream's "
                f"intrinsics, got shape {depth_raw.shape} dtype {depth_raw.dtype}"
            )

    def _align_rects(
        self,
        sources: _Sources,
        bounds: np.ndarray | None,
        target_px: np.ndarray,
        target_shape: tuple[int, int],
        full_box: np.ndarray | None = None,
    ) -> np.ndarray:
        """Aligned depth (K, rows, cols) of K colour rectangles of one shape, each in a depth image of
        ``sources``, their first pixels ``target_px`` (2, K) int32 ``(u, v)`` (maybe outside the
        image); ``bounds`` (8, K): the minimum and maximum of :attr:`_reach` over each rectangle's
        pixels inside the image (only needed where boxes are narrowed to the depths present or
        ``full_box`` is not given);
        ``full_box`` (2, 2, K): their depth boxes (first pixel, size) for the whole depth range, if known."""
        count = target_px.shape[1]
        start, size = self._depth_boxes(sources, bounds, full_box)
        if size.min() <= 0:
            return np.zeros((count, *target_shape), dtype=np.float32)
        cols, rows = size.tolist()
        if count == 1:  # one large box (ROI, full frame): views
            c0, r0 = start[:, 0].tolist()
            index = None
            raw = sources.images[0][r0 : r0 + rows, c0 : c0 + cols].reshape(-1)
            rays = self._pixel_rays[:, r0 : r0 + rows, c0 : c0 + cols].reshape(7, -1)
        else:  # many small boxes: gathered (the rays as rows, then planes for the vectorised maths)
            index = _box_index(start, cols, rows, self.depth_intr.width)
            raw = sources.take(index, rows * cols)
            rays = np.ascontiguousarray(self._pixel_ray_rows.take(index, axis=0).T)
        values = self._splat(raw, rays, index, start, (count, rows, cols), target_px, target_shape)
        return values.reshape(count, *target_shape)

    def _depth_boxes(
        self, sources: _Sources, bounds: np.ndarray | None, full_box: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Equal-sized depth-image boxes holding every depth pixel (with its neighbours) that can
        land in K colour rectangles (see :meth:`_align_rects`): first for the whole valid depth
        range, then narrowed to the depths present there. Returns each box's first pixel (2, K)
        ``(col, row)`` and the shared size (2,) ``(cols, rows)``."""
        if full_box is None:
            full_box = self._slab(bounds[:4], bounds[4:], *self._w_span)
        start, size = self._fit(*full_box)
        if not self._narrow_to_present or size.min() <= 0:
            return start, size
        cols, rows = size.tolist()
        code = self._valid_code.take(sources.boxes(start, cols, rows)).reshape(start.shape[1], -1)
        # Windows without valid depth keep a one-depth slab (no depth pixel there can reach them);
        # code − 1 wraps the holes (0) to the largest code, out of the minimum's way.
        far = np.maximum(code.max(axis=1), self._raw_min)
        near = np.minimum((code - np.uint16(1)).min(axis=1).astype(np.int64) + 1, far)
        units = self.depth_units_m
        return self._fit(*self._slab(bounds[:4], bounds[4:], 1.0 / (far * units), 1.0 / (near * units)))

    def _slab(
        self, lo: np.ndarray, hi: np.ndarray, w_far: np.ndarray | float, w_near: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Depth-image boxes, first pixel and size (2, K) ``(col, row)``, of the slabs of colour rays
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
        return start.astype(np.int64), (end - start).astype(np.int64)

    def _fit(self, start: np.ndarray, size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One size (the largest) for boxes of first pixel ``start`` and ``size`` (2, K) ``(col,
        row)``: each grows from its start, moved back where it would leave the depth image."""
        size = size.max(axis=1)
        return np.minimum(start, self._depth_size - size[:, None]), size

    def _splat(
        self,
        raw: np.ndarray,
        rays: np.ndarray,
        depth_index: np.ndarray | None,
        box_start: np.ndarray,
        box_shape: tuple[int, int, int],
        target_px: np.ndarray,
        target_shape: tuple[int, int],
    ) -> np.ndarray:
        """Z-buffered footprint splatting of K depth boxes, each into its colour target rectangle.

        ``raw`` (N,) uint16 and ``rays`` (7, N) (:attr:`_pixel_rays`) of the N = K · rows · cols
        depth pixels (flat indices ``depth_index`` (N,), None for one box) of K boxes of
        ``box_shape`` ``(K, rows, cols)`` (row-major) with first pixels ``box_start`` (2, K)
        ``(col, row)``; the rectangles start at colour pixels ``target_px`` (2, K) ``(u, v)``. Returns
        (K · th · tw,) float32 colour-frame depth (m), 0 = hole. Footprints are clipped to the
        colour image and capped as in the full frame, so a rectangle pixel gets the full-frame
        winner when its box holds every depth pixel that can reach it, with its neighbours.

        Everything runs on the flattened boxes (contiguous 1-D arrays are far faster than small
        sliced 3-D ones): the right neighbour of pixel ``p`` is ``p + 1``, the lower ``p + cols``.
        Holes carry depth NaN, which every comparison below rejects.
        """
        cfg = self.config
        count, rows, cols = box_shape
        size = raw.size
        th, tw = target_shape
        # Depth (m), NaN = hole, padded by holes (cols before, 2 · cols after) so that every pixel
        # has all four neighbours and both rows of pairs below are views.
        z_pad = np.empty(size + 3 * cols, dtype=np.float32)
        z_pad[:cols] = np.nan
        z_pad[cols + size :] = np.nan
        z = self._code_z_m.take(raw, out=z_pad[cols : cols + size], mode="clip")  # codes are always in range
        # Per pixel: the (u, v) size of its footprint's part in its target rectangle, its first
        # pixel there, and z_center.
        part = np.empty((5, count, rows * cols), dtype=np.float32)
        z_center = np.multiply(z, rays[0], out=part[4].reshape(size))
        z_center += self._t32[2]
        if not self._valid_is_usable:  # pixels behind the colour camera are holes too
            z[~(z_center > 1e-6)] = np.nan
        # Pairs (q, q + 1) (row 0) and (q, q + cols) (row 1) of padded pixels: their depth step and
        # whether they are one surface (same box row / box, both valid, step below
        # same_surface_rel; the gates are NaN where the pair is not neighbours in a box).
        gates = _neighbour_gates(count, rows, cols, cfg.same_surface_rel)
        pairs = gates.shape[1]
        step = np.empty((2, pairs), dtype=np.float32)
        np.subtract(z_pad[1 : pairs + 1], z_pad[:pairs], out=step[0])
        np.subtract(z_pad[cols : pairs + cols], z_pad[:pairs], out=step[1])
        same = np.abs(step) <= z_pad[:pairs] * gates
        same_r, same_d = same[0, cols : cols + size - 1], same[1, cols:size]  # of box pixel p, p + stride
        with np.errstate(divide="ignore", invalid="ignore"):  # holes give NaN, rays behind the camera inf
            # (u, v) × (top-left, bottom-right corner) → the covered colour columns / rows [lo, end).
            uv = self._project(z, rays[1:])
            lo, end = np.ceil(np.fmin(uv[0::2], uv[1::2])), np.floor(np.fmax(uv[0::2], uv[1::2]))
            end += 1
            # Crack filling: stretch a footprint to meet its same-surface right / lower neighbour.
            end_u, end_v = end[0, :-1], end[1, :-cols]
            np.putmask(end_u, same_r, np.fmax(end_u, lo[0, 1:]))
            np.putmask(end_v, same_d, np.fmax(end_v, lo[1, cols:]))
            # The footprint as in the full frame (clipped to the image, capped; exact integers in
            # float32) …
            first = np.maximum(lo, 0)
            np.minimum(end, first + self._max_footprint, out=end)
            # … then its part inside its box's target rectangle.
            rect = target_px.astype(np.float32)[:, :, None]
            rect_end = np.minimum(rect + _rect_size(tw, th), self._color_end)
            covered = np.maximum(first.reshape(2, count, -1), rect)
            n = np.subtract(np.minimum(end.reshape(2, count, -1), rect_end), covered, out=part[:2])
            np.subtract(covered, rect, out=part[2:4])
            hit = (np.minimum(n[0], n[1]) > 0).reshape(size).nonzero()[0]  # False for NaN
            if hit.size == 0:
                return np.zeros(count * th * tw, dtype=np.float32)
            at_hit = part.reshape(5, size).take(hit, axis=1)
            nx, ny, du, dv, z_hit = at_hit
            # Positive float32 bit patterns order like the values: key = depth bits | box-stack
            # index (row-major inside a box, so depth ties go to the same pixel as in the full frame).
            key = (z_hit.view(np.int32).astype(np.int64) << 32) | hit
            # Every footprint covers its first pixel (dv · tw + du < th · tw: exact in float32).
            base = (dv * tw + du).astype(np.int64) + _rect_bases(count, rows * cols, th * tw).take(hit)
            reach_x, reach_y = int(nx.max()), int(ny.max())
            if reach_x * reach_y > 1:  # the other pixels of the footprints that cover more than one
                dy, dx = _footprint_offsets(reach_x, reach_y)
                covers = (nx[:, None] > dx) & (ny[:, None] > dy)
                key = np.broadcast_to(key[:, None], covers.shape)[covers]
                base = (base[:, None] + (dy * tw + dx))[covers]
            zbuf = np.empty(count * th * tw, dtype=np.int64)
            zbuf.fill(_NO_SURFACE)
            np.minimum.at(zbuf, base, key)
            src = zbuf & 0xFFFFFFFF  # the winners; 0 (a valid index, masked at the end) where none is
            depth_c = z_center.take(src)
            if cfg.refine:
                wc = self.color_intr.width
                color = ((target_px[1] * wc + target_px[0])[:, None] + _box_offsets(th, tw, wc)).reshape(-1)
                z_src = z.take(src)
                if count == 1:  # one large box is mostly winners: tangent planes over it, then taken
                    a, b = _surface_steps(step, same, cols)
                    c0, r0 = box_start[:, 0].tolist()
                    terms = self._normal_terms[:, r0 : r0 + rows, c0 : c0 + cols].reshape(10, -1)
                    normal = (a * terms[0:3] + b * terms[3:6] + z * terms[6:9]).take(src, axis=1)
                    terms = terms[9:].take(src, axis=1)
                else:  # the winners' tangent planes
                    a, b = _surface_steps(step, same, cols, src)
                    terms = np.ascontiguousarray(self._normal_term_rows.take(depth_index.take(src), axis=0).T)
                    normal = a * terms[0:3] + b * terms[3:6] + z_src * terms[6:9]
                color_rays = self._color_rays.take(color, axis=1, mode="clip")  # off-image ones are masked
                depth_c = self._refine(z_src, normal, terms[-1], color_rays, depth_c)
        return np.where(zbuf != _NO_SURFACE, depth_c, np.float32(0.0))

    def _project(self, z: np.ndarray, rays: np.ndarray) -> np.ndarray:
        """Colour pixels (4, N) ``(u_tl, u_br, v_tl, v_br)`` of the corner points ``z · rays + t``
        (rays: (6, N) rows ``x_tl, x_br, y_tl, y_br, z_tl, z_br``); call under ``np.errstate``:
        holes (z NaN) give NaN."""
        intr = self.color_intr
        tx, ty, tz = self._t32
        p = rays * z
        p[0:2] += tx
        p[2:4] += ty
        p[4:6] += tz
        inv_z = np.float32(1.0) / p[4:6]
        xy = p[0:4].reshape(2, 2, -1)
        xy *= inv_z
        if intr.has_distortion:
            xy = np.stack(distort_normalized(intr, xy[0], xy[1]))
        fx, cx, fy, cy = self._color_fc
        xy[0] *= fx
        xy[0] += cx
        xy[1] *= fy
        xy[1] += cy
        return xy.reshape(4, -1)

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
        ``depth_c`` where that is ill-posed. Call under ``np.errstate`` (ill-posed: 0 / 0)."""
        # normal · p_center with p_center = z·ray + t.
        num = z_src * z_src * n_z_dot_ray
        n_t = normal * self._t_col
        num += n_t[0] + n_t[1] + n_t[2]
        n_xy = normal[:2] * color_rays
        den = n_xy[0] + n_xy[1] + normal[2]
        s = num / den
        good = np.abs(s - depth_c) <= self._refine_max_rel * depth_c  # False for NaN
        return np.where(good, s, depth_c)


def _landmark_rows(uv_px: np.ndarray) -> np.ndarray:
    """``uv_px`` as a float64 (N, 2) array of colour pixel coordinates (else ValueError)."""
    uv_px = np.asarray(uv_px, dtype=np.float64)
    if uv_px.ndim != 2 or uv_px.shape[1] != 2:
        raise ValueError(f"uv_px must be an (N, 2) array of colour pixel coordinates, got {uv_px.shape}")
    return uv_px


@dataclass(frozen=True)
class _Sources:
    """The depth images K boxes are cut from: ``counts[i]`` consecutive boxes of ``images[i]``."""

    images: Sequence[np.ndarray]
    counts: Sequence[int]

    def take(self, index: np.ndarray, box_pixels: int) -> np.ndarray:
        """The raw depth at flat pixel indices ``index`` (K · box_pixels,), box after box."""
        if len(self.images) == 1:
            return self.images[0].reshape(-1).take(index)
        ends = np.cumsum(self.counts[:-1]) * box_pixels
        return np.concatenate([image.reshape(-1).take(part)
                               for image, part in zip(self.images, np.split(index, ends), strict=True)])

    def boxes(self, start: np.ndarray, cols: int, rows: int) -> np.ndarray:
        """(K, rows, cols) boxes with first pixels ``start`` (2, K) ``(col, row)`` (see :func:`_boxes`)."""
        if len(self.images) == 1:
            return _boxes(self.images[0], start, cols, rows)
        ends = np.cumsum(self.counts[:-1])
        return np.concatenate([_boxes(image, part, cols, rows) for image, part
                               in zip(self.images, np.split(start, ends, axis=1), strict=True)])


def _planes(a: np.ndarray) -> np.ndarray:
    """(H, W, C) → contiguous float32 (C, H, W) component planes."""
    return np.ascontiguousarray(np.moveaxis(a, -1, 0), dtype=np.float32)


@functools.lru_cache(maxsize=8)
def _neighbour_gates(count: int, rows: int, cols: int, rel: float) -> np.ndarray:
    """Read-only float32 gates (2, P) of the pixel pairs ``(q, q + 1)`` (row 0) and ``(q, q + cols)``
    (row 1) of K = ``count`` flat row-major ``rows`` × ``cols`` boxes with ``cols`` pixels of padding
    before them (P = K · rows · cols + 2 · cols − 1): ``rel`` where the pair is neighbours in one
    box row / box, NaN elsewhere (so that ``|dz| <= z · gate`` fails there)."""
    box = rows * cols
    size = count * box
    gates = np.full((2, size + 2 * cols - 1), np.nan, dtype=np.float32)
    for gate, blocks, length, stride in ((gates[0], count * rows, cols, 1), (gates[1], count, box, cols)):
        inside = np.full((blocks, length), np.float32(rel), dtype=np.float32)
        inside[:, length - stride :] = np.nan
        gate[cols : cols + size - stride] = inside.reshape(-1)[:-stride]
    gates.flags.writeable = False
    return gates


@functools.lru_cache(maxsize=32)
def _box_offsets(rows: int, cols: int, width: int) -> np.ndarray:
    """(rows · cols,) read-only flat offsets, row-major, of a ``cols`` × ``rows`` box in an image
    ``width`` pixels wide from its first pixel."""
    offsets = (np.arange(rows)[:, None] * width + np.arange(cols)).reshape(-1)
    offsets.flags.writeable = False
    return offsets


def _box_index(start: np.ndarray, cols: int, rows: int, width: int) -> np.ndarray:
    """(K · rows · cols,) flat indices into an image ``width`` pixels wide of the K boxes (each
    row-major) with first pixels ``start`` (2, K) ``(col, row)``."""
    first = start[1] * width + start[0]
    return (first[:, None] + _box_offsets(rows, cols, width)).reshape(-1)


def _boxes(image: np.ndarray, start: np.ndarray, cols: int, rows: int) -> np.ndarray:
    """(K, rows, cols) boxes of an (H, W) image with first pixels ``start`` (2, K) ``(col, row)``
    (each inside the image): a view of one box; copies of several, gathered through a read-only
    strided view of all its boxes of that size (no index array)."""
    if start.shape[1] == 1:
        (c0, r0) = start[:, 0].tolist()
        return image[None, r0 : r0 + rows, c0 : c0 + cols]
    h, w = image.shape
    step_r, step_c = image.strides
    windows = as_strided(image, (h - rows + 1, w - cols + 1, rows, cols), (step_r, step_c, step_r, step_c),
                         writeable=False)
    return windows[start[1], start[0]]


@functools.lru_cache(maxsize=32)
def _footprint_offsets(cols: int, rows: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column offsets (rows · cols,) of the pixels of a ``cols`` × ``rows`` footprint."""
    dy, dx = np.divmod(np.arange(rows * cols), cols)
    dy.flags.writeable = dx.flags.writeable = False
    return dy, dx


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


def _surface_steps(
    step: np.ndarray, same: np.ndarray, cols: int, pixel: np.ndarray | None = None
) -> np.ndarray:
    """(2, M) dz (m) per step in u and v at M box pixels ``pixel`` (all N if None): the mean of the
    depth steps to the same-surface neighbours, a central difference, one-sided where only one
    neighbour is, 0 where none is. ``step``, ``same`` (2, P): the depth step and same-surface flag
    from padded pixel ``q = p + cols`` to ``q + 1`` (row 0) and to ``q + cols`` (row 1)."""
    # The pairs (p − 1, p), (p, p + 1), (p − cols, p), (p, p + cols) in the flat (2, P) arrays.
    pairs = step.shape[1]
    if pixel is None:  # every pixel: the pairs are slices
        size = pairs + 1 - 2 * cols
        first = (cols - 1, cols, pairs, pairs + cols)
        is_same = np.stack([same.reshape(-1)[i : i + size] for i in first])
        steps = np.stack([step.reshape(-1)[i : i + size] for i in first])
    else:
        index = pixel + _pair_offsets(pairs, cols)
        is_same = same.reshape(-1).take(index)
        steps = step.reshape(-1).take(index)
    steps = np.where(is_same, steps, np.float32(0.0))
    count = np.add(is_same[0::2], is_same[1::2], dtype=np.float32)
    return (steps[0::2] + steps[1::2]) / np.maximum(count, np.float32(1.0))


@functools.lru_cache(maxsize=32)
def _pair_offsets(pairs: int, cols: int) -> np.ndarray:
    """(4, 1) read-only offsets from box pixel ``p`` to its pairs in :func:`_surface_steps`."""
    offsets = np.array([[cols - 1], [cols], [pairs], [pairs + cols]])
    offsets.flags.writeable = False
    return offsets


@functools.lru_cache(maxsize=32)
def _rect_size(cols: int, rows: int) -> np.ndarray:
    """(2, 1, 1) read-only float32 ``(cols, rows)`` of a target rectangle."""
    size = np.array([[[cols]], [[rows]]], dtype=np.float32)
    size.flags.writeable = False
    return size


@functools.lru_cache(maxsize=8)
def _rect_bases(count: int, box_pixels: int, rect_pixels: int) -> np.ndarray:
    """(K · box_pixels,) read-only: where the target rectangle of each pixel of K stacked boxes
    starts in the flat output of K rectangles of ``rect_pixels`` each."""
    bases = np.repeat(np.arange(count, dtype=np.int64) * rect_pixels, box_pixels)
    bases.flags.writeable = False
    return bases
