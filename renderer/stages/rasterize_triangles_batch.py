"""Step 7, batched: many triangles -> fragments at once, identical to :func:`rasterize_triangle`.

The per-triangle rasterizer (:mod:`renderer.stages.rasterize_triangles`) samples every pixel
centre of a triangle's bounding box with NumPy and runs a Python loop over triangles; this
module vectorizes *across* triangles and gives bit-for-bit the same fragments, depths and
colours in ``float32``, ``float64`` and ``exact``:

1. **Set-up, per triangle** (arrays of T triangles): snapping, the signed area, the
   counter-clockwise reordering, the pixel range of the bounding box and the three edges
   (lexicographically ordered endpoints, ownership by the tie rule) -- every value computed
   with the same operations, in the same order and precision, as the per-triangle code.

2. **Coverage by spans.** For a fixed row the edge function evaluated in floating point,

       E(p_x) = fl( fl(dX fl(p_y - A_y)) - fl(dY fl(p_x - A_x)) ),

   is a monotone function of p_x: every step (subtracting a constant, multiplying by a
   constant, subtracting from a constant) is a monotone map, because IEEE 754 rounding is
   monotone (IEEE 754-2008 §4.3; Higham, *Accuracy and Stability of Numerical Algorithms*,
   2nd ed., §2.2). So the pixels of a row that pass one edge (E > 0, or E = 0 on an owned
   edge) are a half-line in x, and those inside the triangle are an interval. The interval's
   ends are estimated in float64 (the root x* = A_x + dX (p_y - A_y) / dY). Where no pixel
   centre lies within the evaluation's forward error bound of x* -- |fl(E) - E| <= 4u (|T1| +
   |dY| |p_x - A_x|) for its three roundings, u of the evaluating type (Higham §2.2), plus the
   estimate's own error -- the float decisions are those of the real function on the same
   inputs, which passes strictly on one side of x*, and the end is read off the estimate (a
   filter in the sense of Shewchuk 1997, §4). Elsewhere the end is *verified* with the
   per-triangle code's own expression at the end pixel and its neighbour (moving by one until
   both agree). Either way the result is the per-triangle code's decision, found at 0 or 2
   pixels per edge and row instead of at every pixel of the box. In fixed point
   (``subpixel_bits`` > 0) the edge function is exact int64 and linear in x, so each end is
   solved by one floor division instead (:func:`fixed_point_ends`); in the ``exact`` mode it
   is exact.

3. **Attributes** (barycentrics, depth, perspective-correct colour) for the fragments, per
   fragment with the per-triangle code's formula and operation order; the colour is computed
   only for the fragments that end up in the framebuffer (:meth:`Framebuffer.write_batch`).

Triangles the monotonicity argument does not cover (non-finite or huge coordinates where
products overflow, fixed-point values beyond 2^31) and the rare row whose end cannot be
verified within a few steps are reported back (``exotic``) and rasterized by the per-triangle
code, so the output never depends on which path ran.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Callable, Iterator

import numpy as np

from ..numbers import Precision
from ..options import RenderOptions
from .rasterize_triangles import EDGE_OWNERS, snap

# beyond these magnitudes (window coordinates) products in the edge function could overflow:
# those triangles go to the per-triangle rasterizer
_LIMIT = {"float32": 2.0 ** 50, "float64": 2.0 ** 400, "exact": 2.0 ** 1000, "adaptive": 2.0 ** 400}
_FIXED_LIMIT = 2 ** 31  # snapped int64 coordinates: |E| < 2^31 * 2^31 * 2 stays exact
_MAX_STEPS = 4
U64 = 2.0 ** -53
# |E_float - E_real| <= 4 u (|T1| + |dY| |p_x - A_x|) for the edge function's three roundings
# (Higham §2.2 standard model), u of the evaluating type; exact types have none
_FILTER_U = {"float32": 4 * 2.0 ** -24, "float64": 4 * U64, "exact": 0.0, "adaptive": 4 * U64}


@dataclass
class Setup:
    """Per-triangle quantities after the counter-clockwise reordering (T = len(tri))."""

    tri: np.ndarray       # (T,) index of the triangle in the batch
    x0: np.ndarray        # (T,) pixel range (clamped to the bounds), int64
    y0: np.ndarray
    x1: np.ndarray
    y1: np.ndarray
    A0: np.ndarray        # (T, 3) edge start (lexicographically smaller endpoint), coverage coordinates
    A1: np.ndarray
    dX: np.ndarray        # (T, 3) B - A
    dY: np.ndarray
    neg: np.ndarray       # (T, 3) bool: E = -E_AB (the edge runs from the larger endpoint)
    owned: np.ndarray     # (T, 3) bool: the tie rule owns the edge
    xyz: np.ndarray       # (T, 3, 3) window coordinates, reordered
    inv_w: np.ndarray     # (T, 3)
    colors: np.ndarray    # (T, 3, 4)
    a2: np.ndarray        # (T,) twice the unsnapped signed area
    degenerate: np.ndarray  # (T,) bool: a2 == 0 (barycentrics (1, 0, 0))
    BX: np.ndarray        # (T, 3) barycentric edge functions: lambda_i = (BX_i (cy - AY_i) - BY_i (cx - AX_i)) / a2
    BY: np.ndarray
    AX: np.ndarray
    AY: np.ndarray
    perm: np.ndarray = None  # type: ignore[assignment]  # (T, 3) the vertex order applied (counter-clockwise)
    _ones: list[bool] | None = field(default=None, init=False, repr=False, compare=False)  # ones_channels()
    _rows: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)  # row_terms()
    _colors: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)  # color_terms()

    def row_terms(self) -> np.ndarray:
        """(13, T) contiguous: BX_i, BY_i, AX_i (i = 0..2), a2 (1 where degenerate), AY_i -- the
        Shader's per-row operands, stacked once per Setup so a group takes its rows in one call."""
        if self._rows is None:
            a2 = self.a2
            if self.degenerate.any():  # no division by zero (exact Fractions raise): those rows are replaced
                a2 = np.where(self.degenerate, a2.dtype.type(1) if a2.dtype != object else 1, a2)
            self._rows = np.concatenate([self.BX.T, self.BY.T, self.AX.T, a2[None, :], self.AY.T])
        return self._rows

    def color_terms(self) -> np.ndarray:
        """(15, T) contiguous: 1/w_i (i = 0..2), then the colour of vertex v, channel ch at row
        3 + 4 v + ch -- the Shader's colour operands, stacked once per Setup (one gather per group)."""
        if self._colors is None:
            self._colors = np.concatenate([self.inv_w.T, self.colors.reshape(len(self.colors), 12).T])
        return self._colors

    def ones_channels(self) -> list[bool]:
        """Per colour channel: is every vertex value 1 (alpha, mostly)? Asked once per Setup."""
        if self._ones is None:
            c = self.colors
            self._ones = [bool(np.all(c[:, :, ch] == 1)) for ch in range(4)] if len(c) else [False] * 4
        return self._ones


def _as_bool(a: Any) -> np.ndarray:
    return np.asarray(a, dtype=bool)


def _f64(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=np.float64) if a.dtype != object else a.astype(np.float64)


def exotic_triangles(xyz: np.ndarray, opts: RenderOptions, prec_name: str) -> np.ndarray:
    """(T,) bool: triangles to leave to the per-triangle rasterizer (non-finite or huge positions)."""
    xy = _f64(xyz[:, :, :2]) if len(xyz) else np.zeros((0, 3, 2))
    with np.errstate(invalid="ignore", over="ignore"):
        mag = np.abs(xy).max(axis=(1, 2)) if len(xy) else np.zeros(0)
        bad = ~np.isfinite(mag) | (mag > _LIMIT.get(prec_name, 2.0 ** 400))
        if opts.subpixel_bits > 0:
            bad |= mag * (1 << opts.subpixel_bits) > _FIXED_LIMIT
    return bad


def setup(xyz: np.ndarray, inv_w: np.ndarray, colors: np.ndarray, opts: RenderOptions, prec: Precision,
          bounds: tuple[int, int, int, int]) -> Setup:
    """The set-up of ``rasterize_triangle`` for T triangles at once (same operations, same order).

    ``xyz`` (T, 3, 3), ``inv_w`` (T, 3), ``colors`` (T, 3, 4). Triangles with a zero
    coverage area or an empty pixel range are dropped (they produce no fragment).
    """
    xy = xyz[:, :, :2]
    if opts.subpixel_bits > 0:
        cov = snap(xy, opts.subpixel_bits, opts.snap_rounding)
        unit = 1 << opts.subpixel_bits
    else:
        cov, unit = xy, None
    area = (cov[:, 1, 0] - cov[:, 0, 0]) * (cov[:, 2, 1] - cov[:, 0, 1]) \
        - (cov[:, 1, 1] - cov[:, 0, 1]) * (cov[:, 2, 0] - cov[:, 0, 0])
    keep = np.nonzero(~_as_bool(area == 0))[0]
    flip = _as_bool(area[keep] < 0)
    order = np.where(flip[:, None], np.array([0, 2, 1]), np.array([0, 1, 2]))
    if len(keep) < len(area):
        cov, xyz, inv_w, colors = cov[keep], xyz[keep], inv_w[keep], colors[keep]
    if flip.any():  # vertices 1 and 2 swapped where the triangle is clockwise (data moves only)
        f = np.nonzero(flip)[0]
        cov, xyz, inv_w, colors = (_swap_12(v, f) for v in (cov, xyz, inv_w, colors))

    # pixel range of the bounding box (centres i + 1/2 inside [min, max])
    mn = np.minimum(np.minimum(cov[:, 0], cov[:, 1]), cov[:, 2])
    mx = np.maximum(np.maximum(cov[:, 0], cov[:, 1]), cov[:, 2])
    if unit is not None:
        lo, hi = -((-mn) // unit), mx // unit
    else:
        big = 2.0 ** 40  # clamping first keeps the int64 conversion exact; the bounds are far smaller
        lo = np.clip(np.ceil(_f64(mn) - 0.5) - 1, -big, big).astype(np.int64)
        hi = np.clip(np.floor(_f64(mx) - 0.5) + 1, -big, big).astype(np.int64)
    x0, y0 = np.maximum(lo[:, 0], bounds[0]), np.maximum(lo[:, 1], bounds[1])
    x1, y1 = np.minimum(hi[:, 0], bounds[2] - 1), np.minimum(hi[:, 1], bounds[3] - 1)
    ok = np.nonzero((x1 >= x0) & (y1 >= y0))[0]
    if len(ok) < len(keep):
        keep, cov, xyz, inv_w, colors = keep[ok], cov[ok], xyz[ok], inv_w[ok], colors[ok]
        x0, y0, x1, y1 = x0[ok], y0[ok], x1[ok], y1[ok]
        order = order[ok]

    owns = EDGE_OWNERS[opts.tie_rule]
    a, b = cov, cov[:, [1, 2, 0]]
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    owned = np.where(_as_bool(dy < 0), "left" in owns,
                     np.where(_as_bool(dy > 0), "right" in owns,
                              np.where(_as_bool(dx > 0), "bottom" in owns, "top" in owns)))
    swap = _as_bool(a[..., 0] > b[..., 0]) | (_as_bool(a[..., 0] == b[..., 0]) & _as_bool(a[..., 1] > b[..., 1]))
    A = np.where(swap[..., None], b, a)
    B = np.where(swap[..., None], a, b)
    A0, A1 = A[..., 0], A[..., 1]
    dX, dY = B[..., 0] - A0, B[..., 1] - A1

    w = xyz[:, :, :2]
    a2 = (w[:, 1, 0] - w[:, 0, 0]) * (w[:, 2, 1] - w[:, 0, 1]) - (w[:, 1, 1] - w[:, 0, 1]) * (w[:, 2, 0] - w[:, 0, 0])
    pa, pb = w[:, [1, 2, 0]], w[:, [2, 0, 1]]
    return Setup(tri=keep, x0=x0, y0=y0, x1=x1, y1=y1, A0=A0, A1=A1, dX=dX, dY=dY, neg=swap,
                 owned=np.asarray(owned, bool), xyz=xyz, inv_w=inv_w, colors=colors, a2=a2,
                 degenerate=_as_bool(a2 == 0), BX=pb[..., 0] - pa[..., 0], BY=pb[..., 1] - pa[..., 1],
                 AX=pa[..., 0], AY=pa[..., 1], perm=order)


def _swap_12(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """A copy of ``v`` (T, 3, ...) with vertices 1 and 2 swapped in the triangles ``f`` only
    (a mesh's triangles mostly share one winding: the others are copied as they are)."""
    out = v.copy()
    out[f] = v[f][:, [0, 2, 1]]
    return out


def pixel_centres(g: np.ndarray, opts: RenderOptions, prec: Precision) -> np.ndarray:
    """Pixel index -> the coverage coordinate of its centre (i + 1/2, or i 2^s in fixed point)."""
    if opts.subpixel_bits > 0:
        return g * (1 << opts.subpixel_bits)
    return prec.array(g) + prec.scalar(0.5)


@dataclass
class Rows:
    """Per-row spans: row r of triangle ``tri[r]`` (index into the Setup) at pixel row ``y[r]``
    covers x = ``xl[r]`` .. ``xr[r]`` (empty when xr < xl)."""

    tri: np.ndarray
    y: np.ndarray
    xl: np.ndarray
    xr: np.ndarray
    failed: np.ndarray  # indices (into the Setup) of triangles whose spans could not be verified


def _edge_pass(T1: Any, dY: Any, A0: Any, neg: np.ndarray, owned: np.ndarray, px: Any) -> np.ndarray:
    """The per-triangle code's inside test for one edge: E > 0, or E == 0 on an owned edge."""
    e = T1 - dY * (px - A0)
    e = np.where(neg, -e, e)
    return _as_bool(e > 0) | (_as_bool(e == 0) & owned)


def _take(a: np.ndarray, i: np.ndarray) -> np.ndarray:
    return np.take(a, i, axis=-1)


def _find_end(passes: Any, r: np.ndarray, start: np.ndarray, lo: np.ndarray, hi: np.ndarray, left: bool
              ) -> tuple[np.ndarray, np.ndarray]:
    """The end of the passing half-line of each row ``r``: for a left end the smallest x in
    [lo, hi] that passes (hi + 1 if none), for a right end the largest (lo - 1 if none).

    ``passes(r, x)`` is monotone in x (nondecreasing for a left end). ``start`` is the estimate;
    each step checks the end pixel and its outer neighbour and moves by one. Returns the ends
    and the rows not settled within ``_MAX_STEPS`` steps."""
    if left:
        x = np.clip(start, lo, hi + 1)
    else:
        x = np.clip(start, lo - 1, hi)
    todo = np.arange(len(r))
    for _ in range(_MAX_STEPS):
        rt, xt, lt, ht = r[todo], x[todo], lo[todo], hi[todo]
        inward = np.zeros(len(todo), bool)   # the end pixel fails: move inwards
        outward = np.zeros(len(todo), bool)  # its outer neighbour passes: move outwards
        if left:
            chk = np.nonzero(xt <= ht)[0]
            if len(chk):
                inward[chk] = ~passes(rt[chk], xt[chk])
            chk = np.nonzero((xt > lt) & ~inward)[0]
            if len(chk):
                outward[chk] = passes(rt[chk], xt[chk] - 1)
            x[todo] = xt + inward - outward
        else:
            chk = np.nonzero(xt >= lt)[0]
            if len(chk):
                inward[chk] = ~passes(rt[chk], xt[chk])
            chk = np.nonzero((xt < ht) & ~inward)[0]
            if len(chk):
                outward[chk] = passes(rt[chk], xt[chk] + 1)
            x[todo] = xt - inward + outward
        todo = todo[inward | outward]
        if not len(todo):
            break
    return x, r[todo]


# One piece (over 80 lines): the estimate-then-verify loop of the module docstring (2.) for the
# three edges of every row; its steps share the per-row arrays they narrow.
def spans(s: Setup, opts: RenderOptions, prec: Precision, certify: Any = None,
          both_ends: np.ndarray | None = None) -> Rows:
    """The covered x interval of every row of every triangle of ``s``.

    ``certify(k, tri, y, x, e)`` (the adaptive mode): given edge k's floating-point values ``e``
    at pixels (x, y) of Setup triangles ``tri``, return the exact pass decisions (it settles
    those within the error bound exactly). ``both_ends`` (T, 3) bool, with ``certify``: edges
    whose direction (the sign of the exact dY) is not known: they must give the same decision
    at both ends of a row (then, the exact edge function being monotone along the row, at every
    pixel of it), or the triangle is reported failed."""
    ny = s.y1 - s.y0 + 1
    n_rows = int(ny.sum())
    if n_rows == 0:
        e = np.zeros(0, np.int64)
        return Rows(e, e, e, e, e)
    row_tri = np.repeat(np.arange(len(ny)), ny)
    start = np.cumsum(ny) - ny
    gy = np.repeat(s.y0 - start, ny) + np.arange(n_rows)  # y0 + (i - start): integers, exact
    x0, x1 = np.repeat(s.x0, ny), np.repeat(s.x1, ny)  # per triangle -> its rows (row_tri is sorted)
    if certify is None and fixed_point_exact(s, opts):
        xl, xr = fixed_point_ends(s, opts, ny, gy, x0, x1)
        return Rows(row_tri, gy, xl, xr, np.zeros(0, np.int64))
    py = pixel_centres(gy, opts, prec)
    xl, xr = x0.copy(), x1.copy()
    failed: list[np.ndarray] = []
    for k in range(3):
        A0, A1, dX, dY = (_take(v[:, k], row_tri) for v in (s.A0, s.A1, s.dX, s.dY))
        neg, owned = _take(s.neg[:, k], row_tri), _take(s.owned[:, k], row_tri)
        T1 = dX * (py - A1)

        def passes(r: np.ndarray, x: np.ndarray, k: int = k, T1: Any = T1, dY: Any = dY, A0: Any = A0,
                   neg: Any = neg, owned: Any = owned) -> np.ndarray:
            if certify is None:
                return _edge_pass(T1[r], dY[r], A0[r], neg[r], owned[r], pixel_centres(x, opts, prec))
            e = T1[r] - dY[r] * (pixel_centres(x, opts, prec) - A0[r])
            return certify(k, row_tri[r], gy[r], x, np.where(neg[r], -e, e))

        # which way the edge bounds the row: E nondecreasing in x (a left end) when dY < 0, unless negated
        flat = _as_bool(dY == 0)
        if both_ends is not None:
            flat |= _take(both_ends[:, k], row_tri)
        inc = _as_bool(dY < 0) != neg
        r = np.nonzero(flat)[0]
        if len(r):  # a horizontal edge: the same decision for the whole row
            at0 = passes(r, x0[r])
            if certify is not None:
                at1 = passes(r, x1[r])
                if (at0 != at1).any():
                    failed.append(r[at0 != at1])
                at0 &= at1
            out = r[~at0]
            xr[out] = x0[out] - 1
        r = np.nonzero(~flat)[0]
        if not len(r):
            continue
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            a0, t1, dy = _f64(A0[r]), _f64(T1[r]), _f64(dY[r])
            q = t1 / dy
            root = a0 + q  # where E = 0 along the row
            scale = float(1 << opts.subpixel_bits) if opts.subpixel_bits > 0 else 1.0
            est = root / scale if opts.subpixel_bits > 0 else root - 0.5
            est = np.clip(est, -2.0 ** 40, 2.0 ** 40)
            est[np.isnan(est)] = 0.0  # (np.nan_to_num, which measured 5x slower)
            # the filter: where no pixel centre lies within the evaluation's error bound of the
            # root, the float decisions are those of the real edge function on the same inputs,
            # which passes strictly on one side of the root, so the end is read off the estimate
            fl = np.floor(est)
            if certify is None:
                mx = np.maximum(np.abs(_f64(pixel_centres(x0[r] - 1, opts, prec)) - a0),
                                np.abs(_f64(pixel_centres(x1[r] + 1, opts, prec)) - a0))
                thr = (_FILTER_U[prec.name] * (np.abs(q) + mx) + 8 * U64 * (np.abs(a0) + np.abs(q))) / scale + 1e-300
                frac = est - fl
                sure = np.asarray(np.minimum(frac, 1.0 - frac) > thr, bool) & np.isfinite(thr)
            else:
                sure = np.zeros(len(r), bool)
        left = inc[r]
        for is_left in (True, False):
            m = left if is_left else ~left
            ms = m & sure
            rs = r[ms]
            if len(rs):  # settled by the filter: pass strictly above (left end) or below the root
                end = np.clip(fl[ms].astype(np.int64) + 1, x0[rs], x1[rs] + 1) if is_left else \
                    np.clip(fl[ms].astype(np.int64), x0[rs] - 1, x1[rs])
                if is_left:
                    xl[rs] = np.maximum(xl[rs], end)
                else:
                    xr[rs] = np.minimum(xr[rs], end)
            mu = m & ~sure
            rr = r[mu]
            if not len(rr):
                continue
            start = (np.ceil(est[mu]) if is_left else fl[mu]).astype(np.int64)
            end, bad = _find_end(passes, rr, start, x0[rr], x1[rr], is_left)
            if is_left:
                xl[rr] = np.maximum(xl[rr], end)
            else:
                xr[rr] = np.minimum(xr[rr], end)
            if len(bad):
                failed.append(bad)
    bad_tri = np.unique(row_tri[np.concatenate(failed)]) if failed else np.zeros(0, np.int64)
    return Rows(row_tri, gy, xl, xr, bad_tri)


# |coverage coordinates| (fixed-point units) below which fixed_point_ends' integers stay below 2^62
_SOLVE_LIMIT = 2 ** 29


def fixed_point_exact(s: Setup, opts: RenderOptions) -> bool:
    """Whether :func:`fixed_point_ends` applies: fixed point (``subpixel_bits`` > 0), int64
    coverage coordinates and pixel centres within ``_SOLVE_LIMIT`` (then every product and sum
    below is an exact int64)."""
    if opts.subpixel_bits <= 0 or s.A0.dtype != np.int64 or not len(s.A0):
        return False
    unit = 1 << opts.subpixel_bits
    reach = max(int(np.abs(s.A0).max()), int(np.abs(s.A1).max()), int(np.abs(s.A0 + s.dX).max()),
                int(np.abs(s.A1 + s.dY).max()))
    centres = unit * (max(int(np.abs(s.x0).max()), int(np.abs(s.x1).max()), int(np.abs(s.y0).max()),
                          int(np.abs(s.y1).max())) + 1)
    return reach < _SOLVE_LIMIT and centres < _SOLVE_LIMIT


def fixed_point_ends(s: Setup, opts: RenderOptions, ny: np.ndarray, gy: np.ndarray, x0: np.ndarray,
                     x1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The covered x interval of every row, solved in exact integers (fixed point only); the
    rows are those of :func:`spans`: ``ny`` (T,) consecutive rows per triangle, ``gy`` their y,
    ``x0``, ``x1`` their triangle's pixel range.

    In fixed point the per-triangle code's edge function at pixel (x, y), centre (x u, y u) with
    u = 2^subpixel_bits (:func:`pixel_centres`), is the exact int64

        e(x) = +-(dX (y u - A_y) - dY (x u - A_x)) = C - D x,
        C = +-(dX (y u - A_y) + dY A_x) = P y u + Q,  D = +-dY u

    (the sign is ``neg``'s; the same value, rearranged, because integer arithmetic below 2^63 is
    exact: :func:`fixed_point_exact`). The pixel passes the edge where e > 0, or e >= 0 on an
    owned edge (:func:`_edge_pass`), i.e. where C - D x + o > 0 with o = 1 if owned else 0. So,
    with d = |D| and floor division (integers throughout):

    * D < 0 (a left end): x > -(C + o) / d, i.e. x >= floor((d - o - C) / d);
    * D > 0 (a right end): x < (C + o) / d, i.e. x <= floor((C + o - 1) / d);
    * D = 0: the whole row passes where C + o > 0, none of it elsewhere.

    Each numerator is affine in the row's y u (:func:`_fixed_terms`), so one floor division per
    edge and row gives the per-triangle code's own decision, without a search. The row's
    interval is the intersection of the left ends (their maximum), the right ends (their
    minimum) and the row's pixel range, clipped as :func:`spans` clips it (xl in [x0, x1 + 1],
    xr in [x0 - 1, x1]; a row failing a horizontal edge gets xr = x0 - 1), so the Rows are
    identical."""
    unit = 1 << opts.subpixel_bits
    g = np.repeat(_fixed_terms(s, unit), ny, axis=1)  # (10, rows): slope, offset, divisor per edge, kind
    q = (g[0:3] * (gy * unit) + g[3:6]) // g[6:9]  # (3, rows): each edge's end (or C + o, flat)
    kind = g[9]  # per edge k the base-4 digit k: 1 left end, 2 right end, 3 horizontal
    left = np.full(len(gy), np.iinfo(np.int64).min)
    right = np.full(len(gy), np.iinfo(np.int64).max)
    flat_fail = np.zeros(len(gy), bool)
    for k in range(3):
        digit = (kind >> (2 * k)) & 3
        left = np.where(digit == 1, np.maximum(left, q[k]), left)
        right = np.where(digit == 2, np.minimum(right, q[k]), right)
        flat_fail |= (digit == 3) & (q[k] <= 0)
    xl = np.minimum(np.maximum(left, x0), x1 + 1)
    xr = np.where(flat_fail, x0 - 1, np.maximum(np.minimum(right, x1), x0 - 1))
    return xl, xr


def _fixed_terms(s: Setup, unit: int) -> np.ndarray:
    """(10, T) int64 for :func:`fixed_point_ends`: per edge k the numerator's slope (row 0 + k)
    and offset (3 + k) in y u, the divisor (6 + k), and the edges' kinds (row 9, base-4 digit k:
    1 left end, 2 right end, 3 horizontal), in the per-triangle set-up's integers."""
    sgn = np.where(s.neg, -1, 1)
    P = sgn * s.dX                                 # C = P (y u) + Q
    Q = sgn * (s.dY * s.A0 - s.dX * s.A1)
    D = sgn * s.dY * unit
    o = s.owned.astype(np.int64)
    d = np.where(D == 0, 1, np.abs(D))
    left, right = D < 0, D > 0
    slope = np.where(left, -P, P)
    offset = np.where(left, d - o - Q, np.where(right, Q + o - 1, Q + o))
    digits = np.where(left, 1, np.where(right, 2, 3)) << (2 * np.arange(3))
    return np.concatenate([slope.T, offset.T, d.T, digits.sum(axis=1)[None, :]])


@dataclass
class Fragments:
    """Fragments of a set of rows: pixel (x, y), the row and the Setup triangle they belong to."""

    x: np.ndarray
    y: np.ndarray
    tri: np.ndarray
    used: np.ndarray     # the rows with fragments, in order
    per_row: np.ndarray  # fragments of each used row, consecutive

    @cached_property
    def row_of(self) -> np.ndarray:
        """Fragment -> index into ``used`` (made when asked: the paths spread with :meth:`per_fragment`)."""
        return np.repeat(np.arange(len(self.used)), self.per_row)

    def per_fragment(self, v: np.ndarray) -> np.ndarray:
        """A value per used row (len(used),) -> per fragment (the same as v[row_of], faster);
        several values at once as (k, len(used)) -> (k, len(self)) (one call for k arrays)."""
        return np.repeat(v, self.per_row, axis=-1)

    def __len__(self) -> int:
        return len(self.x)


def expand(rows: Rows, r0: int = 0, r1: int | None = None, drop: np.ndarray | None = None) -> Fragments:
    """The fragments of the rows r0..r1-1 (default all), row by row in order, x ascending;
    ``drop`` (r1 - r0,) bool: rows left out."""
    r1 = len(rows.tri) if r1 is None else r1
    n = rows.xr[r0:r1] - rows.xl[r0:r1] + 1
    if drop is not None:
        n = np.where(drop, 0, n)
    used = np.nonzero(n > 0)[0]
    n = n[used]
    used += r0
    total = int(n.sum())
    start = np.cumsum(n) - n
    x = np.repeat(_take(rows.xl, used) - start, n) + np.arange(total)
    return Fragments(x, np.repeat(_take(rows.y, used), n), np.repeat(_take(rows.tri, used), n), used, n)


class Shader:
    """Barycentrics, depth and colour of fragments, with the per-triangle code's formulas.

        lambda_i = ((b_x - a_x)(c_y - a_y) - (b_y - a_y)(c_x - a_x)) / area2,  (a, b) = vertices i+1, i+2
        z = lambda_0 z_0 + lambda_1 z_1 + lambda_2 z_2
        colour = sum_i (lambda_i / w_i) c_i / sum_i lambda_i / w_i   (or the flat colour)

    The row term (b_x - a_x)(c_y - a_y) is computed once per row (the same products). Data are
    gathered as 1-D arrays (``np.take``), one per component.
    """

    def __init__(self, s: Setup, rows: Rows, frags: Fragments, prec: Precision,
                 flat: np.ndarray | None) -> None:
        self.s, self.frags, self.prec, self.flat = s, frags, prec, flat
        half = prec.scalar(0.5)
        used = frags.used
        rt = _take(rows.tri, used)
        self._row_tri = rt
        cy = prec.array(_take(rows.y, used)) + half
        deg = s.degenerate[rt]
        # per used row, stacked (10, rows): U_i, BY_i, AX_i (i = 0..2), area2 (1 where degenerate:
        # those rows are replaced in lam)
        assert s.BX.dtype == s.BY.dtype == s.AX.dtype == s.a2.dtype, "one type for the row terms (no cast)"
        terms = np.take(s.row_terms(), rt, axis=1)
        row = terms[:10]
        row[0:3] = row[0:3] * (cy - terms[10:13])  # U_i = BX_i (cy - AY_i), each product as before
        self._row = row
        self._deg = deg
        self._lam: list[np.ndarray] | None = None
        # channels whose every vertex value is 1 (alpha, mostly)
        self._ones = s.ones_channels()

    def lam(self, sel: np.ndarray | None = None) -> list[np.ndarray]:
        """The barycentrics (3 arrays) of the fragments ``sel`` (default: all, cached)."""
        if self._lam is None:
            f, prec = self.frags, self.prec
            cx = prec.array(f.x) + prec.scalar(0.5)
            g = f.per_fragment(self._row)
            lam = [(g[i] - g[3 + i] * (cx - g[6 + i])) / g[9] for i in range(3)]
            deg = f.per_fragment(self._deg)
            if deg.any():
                lam = [np.where(deg, prec.scalar(v), l) for v, l in zip((1, 0, 0), lam)]
            self._lam = lam
        return self._lam if sel is None else [_take(l, sel) for l in self._lam]

    def z(self, sel: np.ndarray | None = None) -> np.ndarray:
        lam = self.lam(sel)
        zv = self.s.xyz[:, :, 2]
        if sel is None:  # the vertex depths per row, then per fragment
            zf = self.frags.per_fragment(zv[self._row_tri].T)
            return lam[0] * zf[0] + lam[1] * zf[1] + lam[2] * zf[2]
        t = _take(self.frags.tri, sel)
        return lam[0] * _take(zv[:, 0], t) + lam[1] * _take(zv[:, 1], t) + lam[2] * _take(zv[:, 2], t)

    def color(self, sel: np.ndarray) -> np.ndarray:
        every = len(sel) == len(self.frags)  # sel is sorted and unique: every fragment, in order
        if self.flat is not None:
            return self.flat[_take(self.s.tri, self.frags.tri if every else _take(self.frags.tri, sel))]
        f = self.frags
        if 2 * len(sel) >= len(f):
            # most fragments: the per-triangle values spread per row (np.repeat), every fragment
            # computed, then the selection (the same operations on the same operands per fragment)
            lam = self.lam()
            rt = self._row_tri
            spread = f.per_fragment
            pick = None if every else sel
        else:
            lam = self.lam(None if every else sel)
            rt, pick = (f.tri if every else _take(f.tri, sel)), None
            spread = _same
        ct = np.take(self.s.color_terms(), rt, axis=1)  # 1/w_i and the vertex colours of each row (or fragment)
        # one channel at a time: its arrays stay in the cache (a (12, m) stack of them measured slower)
        q = [lam[i] * spread(ct[i]) for i in range(3)]
        denom = q[0] + q[1] + q[2]
        out = np.empty((len(q[0]), 4), dtype=q[0].dtype)
        with np.errstate(divide="ignore", invalid="ignore"):
            for ch in range(4):
                if self._ones[ch]:  # 1 q0 + 1 q1 + 1 q2 is the denominator itself, bit for bit
                    out[:, ch] = denom / denom
                    continue
                out[:, ch] = (q[0] * spread(ct[3 + ch]) + q[1] * spread(ct[7 + ch])
                              + q[2] * spread(ct[11 + ch])) / denom
        return out if pick is None else np.take(out, pick, axis=0)  # (a row gather: np.take is 6x out[pick])


def _same(v: np.ndarray) -> np.ndarray:
    return v


def chunks(weights: np.ndarray, budget: int) -> list[tuple[int, int]]:
    """Split 0..n into consecutive ranges whose weights sum to at most ``budget`` (at least one item each)."""
    n = len(weights)
    cum = np.cumsum(weights)
    out = []
    i = 0
    while i < n:
        base = cum[i - 1] if i else 0
        j = max(int(np.searchsorted(cum, base + budget, side="right")), i + 1)
        out.append((i, j))
        i = j
    return out


def cut_groups(weights: np.ndarray, cut: np.ndarray, budget: int | Callable[[], int]) -> Iterator[tuple[int, int]]:
    """Consecutive ranges of 0..n with weights summing to about ``budget``; a range may start
    only at an index where ``cut`` is True (index 0 always starts one). ``budget`` may be a
    function, asked before each range (the caller may learn as it goes)."""
    n = len(weights)
    if n == 0:
        return
    cum = np.concatenate([[0], np.cumsum(weights)])
    starts = np.nonzero(cut)[0]
    if len(starts) == 0 or starts[0] != 0:
        starts = np.concatenate([[0], starts])
    cum_starts = cum[starts]
    i = 0
    while i < n:
        # the last allowed start whose preceding weight stays within the budget, at least one step on
        target = cum[i] + (budget() if callable(budget) else budget)
        if cum[n] <= target:
            yield i, n
            return
        k = int(np.searchsorted(cum_starts, target, side="right")) - 1
        j = int(starts[k]) if k >= 0 else n
        if j <= i:
            nxt = int(np.searchsorted(starts, i, side="right"))
            j = int(starts[nxt]) if nxt < len(starts) else n
        yield i, j
        i = j


__all__ = ["Setup", "Rows", "Fragments", "Shader", "setup", "spans", "expand", "chunks", "cut_groups",
           "exotic_triangles", "pixel_centres", "fixed_point_exact", "fixed_point_ends"]
