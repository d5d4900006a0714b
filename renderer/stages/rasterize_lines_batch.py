"""Stage 5b, batched: many line segments -> fragments at once, identical to :func:`rasterize_segment`.

:func:`renderer.stages.rasterize_lines.rasterize_segment` rasterizes one segment with NumPy
over its candidate pixels and is called once per segment (about 0.3 ms each, mostly NumPy
call overhead on arrays of a few dozen elements). This module does the same for S segments
at once, for the float precisions (``float32``, ``float64``) and the diamond-exit rule
(GL spec, 'Basic Line Segment Rasterization'; GL 2.1 §3.4.1; ``../shared/GL-RULES.md`` line
rules), and gives bit for bit the same fragments -- positions, their order, depth and colour.

Why it is the same, step by step (the per-segment code's steps, in its order):

1. **Snapping** (``subpixel_bits`` > 0). The per-segment code forms the Fraction
   ``V / 2^s + 1/2`` of each snapped integer V and converts it to float64, which rounds the
   exact rational once, to nearest (``Fraction.__float__``). Here ``float64(V) / 2^s + 0.5``:
   float64(V) is exact for |V| <= 2^53, the division by a power of two is exact (no underflow:
   V is an integer), so the only rounding is the final addition's, the correctly rounded
   sum of the same exact rational (IEEE 754-2008 §4.3). Segments with |V| > 2^53 go to the
   per-segment code.

2. **Candidates.** For each segment the per-segment code takes the columns
   ``floor(min(a_m, b_m)) - 1 .. floor(max(a_m, b_m)) + 1`` along the major axis m, the minor
   coordinate ``a_n + ((c - a_m) d_n) / d_m`` at each column centre c, and the rows
   ``floor(.) - 1 .. floor(.) + 1`` around it, in that order. Every one of these is an
   elementwise IEEE operation on the segment's own scalars; evaluated on arrays gathered per
   candidate (``np.repeat`` of the segment's values), each element sees the same operands
   and the same operation, so the same correctly rounded result.

3. **Diamond exit.** Cyrus-Beck on the four half-planes ``s1 X + s2 Y < 1/2`` of the open
   diamond around each candidate's centre: per half-plane the per-segment code branches on
   the sign of the segment's ``den = s1 dx + s2 dy`` (min into t_hi when positive, max into
   t_lo when negative, ``num > 0`` required when zero). Here the opposite half-planes are
   taken in pairs, whose values are exact negations of each other, the branch is a selection
   by the sign of the pair's den, and the terms along the major axis are computed once per
   column (:func:`_exits_diamond` has the argument); the minimum and maximum are exact, so
   their order does not matter. The exit test ``|b_x| + |b_y| < 1/2`` is the same sum.

4. **Attributes** (``rasterize_segment``): t along the major axis (llvmpipe) or the clamped
   projection, depth ``(1 - t) z_a + t z_b`` and the perspective-correct colour, all in the
   pipeline's precision with the per-segment code's expressions, per fragment with the
   segment's scalars gathered; wide lines (GL 2.1 §3.4.2) repeat each fragment along the
   minor axis in the same order.

Segments whose window coordinates are not finite, or so large that a candidate count or a
snapped value leaves the ranges above, are reported (``bad``) for the per-segment code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..numbers import Precision
from ..options import RenderOptions
from .rasterize_lines import endpoint_nudge
from .rasterize_triangles import snap

MAX_COLUMNS = 1 << 16  # candidate columns per segment beyond which the per-segment code runs
_SNAP_EXACT = 2.0 ** 53


@dataclass
class SegmentFragments:
    """Fragments of a batch of segments, segment by segment in order (as rasterize_segment's).

    ``seg`` (n,) the segment (index into the batch) of each fragment, nondecreasing; ``x``,
    ``y`` int64 pixels; ``z`` (n,) window depth and ``color`` (n, 4), in the precision."""

    seg: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    color: np.ndarray

    def __len__(self) -> int:
        return len(self.x)


def batchable(opts: RenderOptions, prec: Precision) -> bool:
    """Whether :func:`rasterize_segments` covers these options (otherwise rasterize_segment)."""
    return opts.line_algorithm == "diamond" and not prec.is_exact and prec.dtype != object


def coverage_coordinates(xyz: np.ndarray, opts: RenderOptions) -> tuple[np.ndarray, np.ndarray]:
    """(S, 2, 2) float64 coverage positions (snapped or not) and (S,) bool: usable here."""
    xy = xyz[:, :, :2]
    with np.errstate(invalid="ignore", over="ignore"):
        finite = np.isfinite(xy.astype(np.float64)).all(axis=(1, 2))
        if opts.subpixel_bits > 0:
            xs = np.where(finite[:, None, None], xy, xy.dtype.type(0))
            v = snap(xs, opts.subpixel_bits, opts.snap_rounding)
            good = finite & (np.abs(v) <= _SNAP_EXACT).all(axis=(1, 2)) \
                & (np.abs(xs.astype(np.float64)) < 2.0 ** 52).all(axis=(1, 2))
            cov = v.astype(np.float64) / float(1 << opts.subpixel_bits) + 0.5
        else:
            cov = xy.astype(np.float64)
            good = finite
    return cov, good


def _gather(v: np.ndarray, counts: np.ndarray) -> np.ndarray:
    return np.repeat(v, counts, axis=0)


def diamond_candidates(cov: np.ndarray, opts: RenderOptions) -> tuple[np.ndarray, ...]:
    """The per-segment code's candidates and its diamond-exit decision, for S segments.

    ``cov`` (S, 2, 2) float64 coverage endpoints. Returns (seg, px, py, ok): the candidate pixels
    the diamond-exit rule produces, with their segment, in the per-segment order, and (S,)
    whether the segment stayed within the ranges this module handles (the pixels of segments
    that did not are left out)."""
    ex, ey = (float(v) for v in endpoint_nudge(opts))
    nudge = np.array([ex, ey])
    a = cov[:, 0] + nudge  # (S, 2)
    b = cov[:, 1] + nudge
    d = b - a
    S = len(cov)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        nonzero = ~((d[:, 0] == 0) & (d[:, 1] == 0))
        major = np.where(np.abs(d[:, 0]) >= np.abs(d[:, 1]), 0, 1)
        ar = np.arange(S)
        a_maj, b_maj = a[ar, major], b[ar, major]
        lo_f = np.floor(np.minimum(a_maj, b_maj)) - 1
        hi_f = np.floor(np.maximum(a_maj, b_maj)) + 1
        ok = np.isfinite(lo_f) & np.isfinite(hi_f) & (hi_f - lo_f < MAX_COLUMNS) & np.isfinite(a).all(axis=1) \
            & np.isfinite(b).all(axis=1)
        ok &= np.abs(lo_f) < 2.0 ** 40
        run = ok & nonzero
        lo = np.where(run, lo_f, 0).astype(np.int64)
        hi = np.where(run, hi_f, -1).astype(np.int64)
        ncol = np.maximum(hi - lo + 1, 0)
        cseg = np.repeat(ar, ncol)
        start = np.cumsum(ncol) - ncol
        cols = _gather(lo, ncol) + (np.arange(int(ncol.sum()), dtype=np.int64) - _gather(start, ncol))
        a_maj_c, a_min_c = np.repeat(a_maj, ncol), np.repeat(a[ar, 1 - major], ncol)
        d_maj_c, d_min_c = np.repeat(d[ar, major], ncol), np.repeat(d[ar, 1 - major], ncol)
        cmaj = cols.astype(np.float64) + 0.5
        cmin = a_min_c + (cmaj - a_maj_c) * d_min_c / d_maj_c
        rows_f = np.floor(cmin)
        bad_rows = ~np.isfinite(rows_f) | (np.abs(rows_f) > 2.0 ** 40)
        if bad_rows.any():
            ok[np.unique(cseg[bad_rows])] = False
            rows_f = np.where(bad_rows, 0.0, rows_f)
    # three candidates per column: minor rows - 1, rows, rows + 1 (np.repeat(cols, 3) order)
    keep = _exits_diamond(a, b, d, major, ncol, a_maj_c, cmaj, rows_f)
    keep &= np.repeat(ok, 3 * ncol)
    k = np.nonzero(keep)[0]
    col = k // 3
    cand_major = cols[col]
    cand_minor = rows_f[col].astype(np.int64) + (k - 3 * col - 1)
    x_major = major[cseg[col]] == 0
    px = np.where(x_major, cand_major, cand_minor)
    py = np.where(x_major, cand_minor, cand_major)
    return cseg[col], px, py, ok


def _exits_diamond(a: np.ndarray, b: np.ndarray, d: np.ndarray, major: np.ndarray, ncol: np.ndarray,
                   a_maj_c: np.ndarray, cmaj: np.ndarray, rows_f: np.ndarray) -> np.ndarray:
    """``rasterize_lines._segment_exits_diamond`` for every candidate, with the same float
    values and decisions, computed once per segment or column where they do not depend on the
    candidate.

    ``a``, ``b``, ``d`` = b - a (S, 2) the segments' nudged endpoints; ``major`` (S,) their major
    axis; ``ncol`` (S,) their columns; ``a_maj_c`` (C,) each column's a along the major axis,
    ``cmaj`` (C,) the column's centre along the major axis;
    ``rows_f`` (C,) the floor of the minor coordinate there. The candidates are the column's
    minor rows - 1, rows, rows + 1, so their centres are ``rows_f + (-1/2, 1/2, 3/2)`` (exact:
    half-integers below 2^40) and the centre along the major axis is the column's.

    Why the values are the reference's. The reference forms, per half-plane (s1, s2) of
    ``DIAMOND_HALF_PLANES``, w = s1 a_x' + s2 a_y' (a' = a - centre), num = 1/2 - w and
    den = s1 d_x + s2 d_y. With u, v the major and minor components of a', the planes pair up:
    (1, 1) and (-1, -1) have w = +-(u + v) and den = +-(d_x + d_y); (1, -1) and (-1, 1) have
    w = +-(u - v) and den = +-sigma (d_x - d_y), sigma = 1 for an x-major segment and -1 for a
    y-major one (there a_x' - a_y' = v - u). Negation is exact and IEEE addition commutes, so
    each plane's (num, den) is (1/2 - w, den) or (1/2 + w, -den) of its pair, the same floats.
    A plane with den > 0 lowers t_hi to num / den, one with den < 0 raises t_lo, and one with
    den = 0 requires num > 0: within a pair one plane goes each way. The minimum and maximum are
    exact, so the order of the planes does not change t_lo or t_hi (no NaN: the segments are
    finite). The end test |b_x'| + |b_y'| < 1/2 is the same sum in major / minor order."""
    half = 0.5
    S = len(a)
    ar = np.arange(S)
    minor = 1 - major
    n3 = 3 * ncol  # candidates per segment
    u = np.repeat(a_maj_c - cmaj, 3)  # a' along the major axis, per column
    ub = np.repeat(np.repeat(b[ar, major], ncol) - cmaj, 3)
    c_min = np.empty((len(rows_f), 3), dtype=np.result_type(rows_f, np.float64))  # the candidates' minor centres
    for j, off in enumerate((-0.5, 0.5, 1.5)):  # one column at a time (a broadcast over 3 is slow)
        c_min[:, j] = rows_f + np.float64(off)
    c_min = c_min.ravel()
    v = np.repeat(a[ar, minor], n3) - c_min
    vb = np.repeat(b[ar, minor], n3) - c_min
    sigma = np.where(major == 0, 1.0, -1.0)
    n = len(u)
    t_lo = np.full(n, -np.inf)
    t_hi = np.full(n, np.inf)
    ok = np.ones(n, dtype=bool)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for w, den_s in ((u + v, d[:, 0] + d[:, 1]), (u - v, sigma * (d[:, 0] - d[:, 1]))):
            den = np.repeat(den_s, n3)
            up = np.repeat(den_s > 0, n3)
            q1 = (half - w) / den  # the plane (num, den)
            q2 = (half + w) / -den  # its opposite (num', -den)
            hi, lo = np.where(up, q1, q2), np.where(up, q2, q1)
            zero_s = ~(den_s > 0) & ~(den_s < 0)
            if zero_s.any():  # den == 0: both planes must hold along the whole line, neither bounds t
                zero = np.repeat(zero_s, n3)
                ok &= ~zero | (((half - w) > 0) & ((half + w) > 0))
                hi[zero], lo[zero] = np.inf, -np.inf
            np.minimum(t_hi, hi, out=t_hi)
            np.maximum(t_lo, lo, out=t_lo)
        hits = ok & (t_lo < t_hi) & (t_lo < 1) & (t_hi > 0)
        b_inside = np.abs(ub) + np.abs(vb) < half
    return hits & ~b_inside


def rasterize_segments(xyz: np.ndarray, inv_w: np.ndarray, colors: np.ndarray, opts: RenderOptions,
                       prec: Precision, width: float, flat: np.ndarray | None = None
                       ) -> tuple[SegmentFragments, np.ndarray]:
    """``rasterize_segment`` for S segments: ``xyz`` (S, 2, 3) window coordinates, ``inv_w``
    (S, 2), ``colors`` (S, 2, 4), ``flat`` (S, 4) flat colours or None, in precision ``prec``.

    Returns the fragments of the good segments and ``bad`` (S,) bool: the segments to
    rasterize with ``rasterize_segment`` (their fragments are not in the result)."""
    cov, good = coverage_coordinates(xyz, opts)
    seg, xs, ys, ok = diamond_candidates(np.where(good[:, None, None], cov, 0.0), opts)
    bad = ~(good & ok)
    if bad.any():
        live = ~bad[seg]
        seg, xs, ys = seg[live], xs[live], ys[live]
    # attributes, as rasterize_segment (its expressions, in the precision)
    dt = prec.dtype.type
    half, one = dt(0.5), dt(1)
    p = xyz[:, :, :2].astype(np.float64).astype(prec.dtype)  # prec.array(xyz[i, :2].astype(np.float64))
    pa, pb = p[:, 0], p[:, 1]
    dd = pb - pa
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        len2 = dd[:, 0] * dd[:, 0] + dd[:, 1] * dd[:, 1]
        cx, cy = xs.astype(prec.dtype) + half, ys.astype(prec.dtype) + half
        # per-segment operands gathered per fragment as 1-D arrays (the same elements as the
        # (n, 2) and (n, 4) rows of before, whose short inner axis NumPy broadcasts slowly)
        if opts.line_interpolation == "major-axis":
            major_x = np.abs(dd[:, 0]) >= np.abs(dd[:, 1])
            on = np.take(major_x, seg)
            pam, ddm = np.where(major_x, pa[:, 0], pa[:, 1]), np.where(major_x, dd[:, 0], dd[:, 1])
            t = (np.where(on, cx, cy) - np.take(pam, seg)) / np.take(ddm, seg)
        else:
            g = np.take(np.stack([pa[:, 0], dd[:, 0], pa[:, 1], dd[:, 1], len2]), seg, axis=1)
            t = ((cx - g[0]) * g[1] + (cy - g[2]) * g[3]) / g[4]
            t = np.clip(t, dt(0), dt(1))
        t = np.where(np.take(len2, seg) == 0, dt(0), t).astype(prec.dtype)
        z = (one - t) * np.take(xyz[:, 0, 2], seg) + t * np.take(xyz[:, 1, 2], seg)
        if flat is not None:
            color = flat[seg]
        else:
            qa, qb = (one - t) * np.take(inv_w[:, 0], seg), t * np.take(inv_w[:, 1], seg)
            den = qa + qb
            c = np.take(colors.transpose(1, 2, 0).reshape(8, -1), seg, axis=1)  # row 4 v + ch: vertex v, channel ch
            color = np.empty((len(seg), 4), dtype=np.result_type(qa, c))
            for ch in range(4):
                color[:, ch] = (qa * c[ch] + qb * c[4 + ch]) / den
    # wide lines: a run of round(width) along the minor axis (rasterize_lines.widen)
    w = max(1, int(np.floor(width + 0.5)))
    if w > 1:
        dcov = cov[:, 1] - cov[:, 0]
        x_major = (np.abs(dcov[:, 0]) >= np.abs(dcov[:, 1]))[seg]
        offs = np.tile(np.arange(w) - (w - 1) // 2, len(seg))
        src = np.repeat(np.arange(len(seg)), w)
        xm = x_major[src]
        xs, ys = np.where(xm, xs[src], xs[src] + offs), np.where(xm, ys[src] + offs, ys[src])
        seg, z, color = seg[src], z[src], color[src]
    return SegmentFragments(seg, xs, ys, z, color), bad


__all__ = ["SegmentFragments", "batchable", "coverage_coordinates", "diamond_candidates", "rasterize_segments"]
