"""Step 4: clipping in homogeneous coordinates, before the divide.

Seed 003 §5.5.1: the clip volume in homogeneous coordinates (eq. 5.66) is
X_min h <= X_h <= X_max h, Y_min h <= Y_h <= Y_max h, 0 <= Z_h <= h; in GL's
convention (GL spec 'Primitive Clipping') it is -w <= x, y, z <= w, which is
the textbook's after z' = 2z - w (``renderer.transforms.textbook_to_gl``).
Every test below is one of the six planes d_k(P) >= 0 with

    d = w + x, w - x, w + y, w - y, w + z, w - z        (bits C[0] .. C[5], eq. 5.68)

A new vertex on an edge from P_in (inside) to P_out is P = P_in + t (P_out - P_in)
with t = d_in / (d_in - d_out) (eq. 5.70-5.71 solved for the GL planes), and
every attribute is interpolated with the same t in clip space, as the GL spec
requires. Computing from the inside vertex makes the point on an edge shared
by two triangles identical in both (no cracks).

Points with w <= 0 never pass: -w <= x <= w needs w >= 0, and the one point
with w = 0 that satisfies all six inequalities (the clip-space origin) is
removed explicitly, so nothing reaches the divide with w <= 0 (the
wrap-around problem of 003 §5.4.3).

In floating point the intersection P_in + t (P_out - P_in) cancels when the
vertices lie far outside the volume (|x| >> w): its error is about
u (|P_in| + |P_out|), which at 1e24 window coordinates in float64 is larger
than the clip volume itself, and Sutherland-Hodgman can then lose a polygon
that covers the whole window (found by the extremes suite, window-coords).
:func:`clip_polygon_exact` is the guard the pipeline applies: a polygon that
the float clip leaves with fewer than 3 vertices although no plane rejects
all its vertices (so it may be visible) is clipped again in exact rational
arithmetic, from the same float inputs, and the result rounded back.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any, Callable

import numpy as np

INSIDE = 0
_SIGNS = ((0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1))  # (axis, sign): d = w + sign * coord


def plane_distances(clip: np.ndarray) -> np.ndarray:
    """(N, 4) clip coordinates -> (N, 6) signed distances d_k (inside when >= 0)."""
    w = clip[:, 3]
    return np.stack([w + s * clip[:, a] for a, s in _SIGNS], axis=1)


# every function below takes the plane distances as ``distances`` (the replaceable stage
# ``Stages.plane_distances`` of renderer.stage_table; a seeded bug may pass another)
Distances = Callable[[np.ndarray], np.ndarray]


def outcodes(clip: np.ndarray, distances: Distances = plane_distances) -> np.ndarray:
    """Cohen-Sutherland 6-bit codes (003 eq. 5.68); bit 6 set for w <= 0.

    >>> outcodes(np.array([[0., 0., 0., 1.], [2., 0., 0., 1.], [0., 0., -2., 1.], [0., 0., 0., 0.]]))
    array([ 0,  2, 16, 64])
    """
    d = distances(clip)
    neg = np.array(d < 0, dtype=bool).reshape(d.shape)
    bits = (neg * (1 << np.arange(6))).sum(axis=1).astype(np.int64)
    nonpos_w = np.array(clip[:, 3] <= 0, dtype=bool)
    return np.where(nonpos_w, bits | 64, bits)


def _lerp(p_in: np.ndarray, p_out: np.ndarray, d_in: Any, d_out: Any) -> np.ndarray:
    t = d_in / (d_in - d_out)
    return p_in + t * (p_out - p_in)


def clip_polygon(clip: np.ndarray, attrs: np.ndarray, near_far_slack: float = 0.0,
                 distances: Distances = plane_distances) -> tuple[np.ndarray, np.ndarray]:
    """Sutherland-Hodgman against the six planes (003 §5.5.1, 'Clipping of polygons').

    ``clip`` (n, 4) and ``attrs`` (n, K) of one convex polygon, in order.
    Returns the clipped polygon (m, 4), (m, K); m = 0 when nothing is left.
    Attributes travel with the positions: one array (n, 4 + K) is clipped.
    ``near_far_slack`` s moves the near and far planes to w +- z + s >= 0 (the tolerance model's
    ``clip`` rule clips with them moved out and in by the error of w +- z; the pipeline never does).
    """
    poly = np.concatenate([clip, attrs], axis=1)
    for k in range(6):
        if len(poly) == 0:
            break
        d = distances(poly[:, :4])[:, k]
        if near_far_slack and k >= 4:
            d = d + near_far_slack
        inside = [bool(x >= 0) for x in d]
        out: list[np.ndarray] = []
        n = len(poly)
        for i in range(n):  # the listing of 003 §5.5.1, with i+1 taken modulo n
            j = (i + 1) % n
            if inside[i]:
                out.append(poly[i])
                if not inside[j]:
                    out.append(_lerp(poly[i], poly[j], d[i], d[j]))
            elif inside[j]:
                out.append(_lerp(poly[j], poly[i], d[j], d[i]))
        poly = np.array(out, dtype=poly.dtype).reshape(-1, poly.shape[1])
    if len(poly):
        poly = poly[np.array([bool(w > 0) for w in poly[:, 3]], dtype=bool)]
    if len(poly) < 3:
        poly = poly[:0]
    return poly[:, :4], poly[:, 4:]


def clip_polygon_exact(clip: np.ndarray, attrs: np.ndarray, distances: Distances = plane_distances
                       ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`clip_polygon` of float inputs in exact rational arithmetic, rounded back to their dtype
    (the guard against a polygon lost to cancellation: see the module docstring)."""
    def q(a: np.ndarray) -> np.ndarray:
        return np.array([Fraction(float(x)) for x in np.asarray(a).ravel()], dtype=object).reshape(np.shape(a))

    poly, at = clip_polygon(q(clip), q(attrs), distances=distances)
    return poly.astype(np.float64).astype(clip.dtype), at.astype(np.float64).astype(attrs.dtype)


_PAIRS = tuple((k, l) for k in range(6) for l in range(k + 1, 6))


def separated(clip: np.ndarray) -> bool:
    """True when no point of the convex hull of the vertices ``clip`` (n, 4), float, lies in the
    clip volume: then Sutherland-Hodgman in exact arithmetic leaves nothing (its output points lie
    in the hull and satisfy every d_k >= 0), and the exact guard need not run.

    The certificate is Farkas's lemma for two planes: weights alpha, 1 - alpha in [0, 1] with
    alpha d_k(P_j) + (1 - alpha) d_l(P_j) < 0 at every vertex P_j; the combination is linear, so
    it is negative on the whole hull, where d_k and d_l cannot both be >= 0 (a single plane is the
    trivial reject of the outcodes, 003 §5.5.1). alpha is found in floating point and the
    inequalities are then checked in exact rational arithmetic on the float inputs, so a False
    never depends on rounding and a True is exact. False also when no pair separates (the
    combination of three or more planes is left to the exact clip)."""
    c = np.asarray(clip, dtype=np.float64)
    if c.ndim != 2 or len(c) == 0 or not np.isfinite(c).all():
        return False
    with np.errstate(all="ignore"):
        d = plane_distances(c)  # (n, 6), rounded: only to choose alpha
        for k, l in _PAIRS:
            a, b = d[:, k] - d[:, l], d[:, l]  # alpha a_j + b_j < 0 for every vertex j
            if np.any((a == 0) & (b >= 0)):
                continue
            r = -b / np.where(a == 0, 1.0, a)
            lo = max([0.0] + r[a < 0].tolist())
            hi = min([1.0] + r[a > 0].tolist())
            if not lo < hi:
                continue
            if _separates(c, k, l, Fraction((lo + hi) / 2)):
                return True
    return False


def _separates(c: np.ndarray, k: int, l: int, alpha: Fraction) -> bool:
    """alpha d_k + (1 - alpha) d_l < 0 at every vertex, in exact arithmetic (d as in the module docstring)."""
    (ak, sk), (al, sl) = _SIGNS[k], _SIGNS[l]
    for v in c.tolist():
        w = Fraction(v[3])
        if not alpha * (w + sk * Fraction(v[ak])) + (1 - alpha) * (w + sl * Fraction(v[al])) < 0:
            return False
    return True


def clip_segment(clip: np.ndarray, attrs: np.ndarray, planes: tuple[int, ...] = tuple(range(6)),
                 distances: Distances = plane_distances) -> tuple[np.ndarray, np.ndarray] | None:
    """Cohen-Sutherland in homogeneous coordinates (003 §5.5.1, 'LineClipping').

    ``clip`` (2, 4), ``attrs`` (2, K). Returns the clipped segment, or None
    when nothing is left. ``planes`` restricts the clip to some of the six
    planes (the seeds' own pipeline clips x and y in the view plane instead).
    """
    mask = sum(1 << k for k in planes)
    seg = np.concatenate([clip, attrs], axis=1)
    c = [int(x) for x in outcodes(seg[:, :4], distances) & mask]
    for _ in range(7):  # each pass moves one endpoint onto one plane
        if c[0] == 0 and c[1] == 0:
            if not all(bool(w > 0) for w in seg[:, 3]):
                return None  # only the clip-space origin (w = 0) gets here
            return seg[:, :4], seg[:, 4:]
        if c[0] & c[1]:
            return None  # both outside the same plane: reject
        f = next(k for k in range(6) if ((c[0] ^ c[1]) >> k) & 1)
        d = distances(seg[:, :4])[:, f]
        out = 0 if (c[0] >> f) & 1 else 1
        seg[out] = _lerp(seg[1 - out], seg[out], d[1 - out], d[out])
        # the new point lies on plane f; rounding must not put it back outside f
        c[out] = int(outcodes(seg[out:out + 1, :4], distances)[0]) & mask & ~(1 << f)
    return None


def clip_point(clip: np.ndarray, distances: Distances = plane_distances) -> bool:
    """A point survives when its code is 000000 (003 §5.5.1: 'the clipping of points is very simple')."""
    return bool(outcodes(clip.reshape(1, 4), distances)[0] == INSIDE)


def clip_segment_view_plane(p0: np.ndarray, p1: np.ndarray, c0: np.ndarray, c1: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """Seed 000 §2: clip a view-plane segment against x = +-1, y = +-1.

    Solve one component of (1 - t) v0 + t v1 = (1, y_c) (or -1, or y = +-1)
    for t_c, use it in the other component, and give the new point the colour
    c = (1 - t_c) c0 + t_c c1 (linear in the view plane, as the seed says; GL
    instead interpolates in clip space). ``p0``, ``p1`` are (2,) view-plane
    points, ``c0``, ``c1`` (K,) colours. Returns the clipped segment or None.
    """
    v0, v1, col0, col1 = p0.copy(), p1.copy(), c0.copy(), c1.copy()
    for axis in (0, 1):
        for bound in (1, -1):
            out0 = bool(v0[axis] * bound > 1)
            out1 = bool(v1[axis] * bound > 1)
            if out0 and out1:
                return None
            if out0 or out1:
                # (1 - t) v0[axis] + t v1[axis] = bound  ->  t_c = (bound - v0) / (v1 - v0)
                t = (bound - v0[axis]) / (v1[axis] - v0[axis])
                point = (1 - t) * v0 + t * v1
                point[axis] = bound
                color = (1 - t) * col0 + t * col1
                if out0:
                    v0, col0 = point, color
                else:
                    v1, col1 = point, color
    return v0, v1, col0, col1
