"""Stage 5b, exact: the diamond-exit rule on rational endpoints in integer arithmetic.

:func:`renderer.stages.rasterize_lines.diamond_pixels` in the ``exact`` mode evaluates
Cyrus-Beck with ``fractions.Fraction`` at every candidate pixel (each operation normalizes by
a gcd: about 20 ms per segment). The decisions it makes are predicates on rationals, so they
can be evaluated exactly on integers instead: scale every coordinate by one common
denominator L (even, so that pixel centres i + 1/2 are integers too) and compare products
instead of quotients. Python integers (or int64 where the products provably fit) are exact,
so the result is the same set of pixels, in the same order (GL spec, 'Basic Line Segment
Rasterization'; GL 2.1 §3.4.1; ``../shared/GL-RULES.md`` line rules).

With capitals for values times L (A = L a, B = L b, D = B - A, C = L c for a centre c):

* major axis: |d_x| >= |d_y|  <=>  |D_x| >= |D_y| (L > 0);
* columns: floor(min(a_m, b_m)) - 1 .. floor(max(a_m, b_m)) + 1, floor(v) = V // L;
* the candidate rows around the line at the column centre c:
  floor(a_n + (c - a_m) d_n / d_m) = (A_n D_m + (C - A_m) D_n) // (D_m L)
  (floor division: Python's and NumPy's ``//`` round toward minus infinity for either sign);
* each half-plane s1 X + s2 Y < 1/2 of the open diamond gives num / den with
  NUM = L/2 - (s1 (A_x - C_x) + s2 (A_y - C_y)) = L num and DEN = s1 D_x + s2 D_y = L den:
  the same ratios t = NUM / DEN. With t_hi the least t of the half-planes with den > 0 and t_lo
  the greatest of those with den < 0 (infinite when there is none), as the Fraction code:
  t_hi > 0 <=> NUM > 0 for each den > 0; t_lo < 1 <=> NUM > DEN for each den < 0;
  t_lo < t_hi <=> NUM_i DEN_j > NUM_j DEN_i for each pair (den_i < 0 < den_j) (multiplying
  NUM_i / DEN_i < NUM_j / DEN_j by DEN_i DEN_j < 0); den = 0 requires NUM > 0;
* the exit rule, b not inside the diamond: |B_x - C_x| + |B_y - C_y| >= L/2.

``tests/test_rasterize.py`` compares it with the Fraction evaluation on random segments,
snapped and unsnapped, with endpoints on pixel centres, edges and diamond corners (ties).
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from ..numbers import over_common_denominator

_HALF_PLANES = ((1, 1), (1, -1), (-1, 1), (-1, -1))
_INT64_SAFE = 1 << 28  # |scaled values| below this: every product below stays under 2^62


def diamond_pixels_rational(pa: np.ndarray, pb: np.ndarray, nudge: tuple[Fraction, Fraction]
                            ) -> tuple[np.ndarray, np.ndarray]:
    """The pixels of ``diamond_pixels`` for rational endpoints ``pa``, ``pb`` (2,) (any exact
    numbers), nudged by ``nudge``; int64 arrays (x, y) in the Fraction code's order."""
    a = [Fraction(pa[0]) + nudge[0], Fraction(pa[1]) + nudge[1]]
    b = [Fraction(pb[0]) + nudge[0], Fraction(pb[1]) + nudge[1]]
    AB, L = over_common_denominator(a + b, multiple_of=2)  # L even: centre k + 1/2 is k L + L / 2
    A, B = AB[:2], AB[2:]
    D = [B[0] - A[0], B[1] - A[1]]
    if D[0] == 0 and D[1] == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    m = 0 if abs(D[0]) >= abs(D[1]) else 1
    n = 1 - m
    lo = min(A[m], B[m]) // L - 1
    hi = max(A[m], B[m]) // L + 1
    big = max(abs(A[0]), abs(A[1]), abs(B[0]), abs(B[1]), abs(lo) * L, abs(hi) * L, L) * 4
    dtype = np.int64 if big < _INT64_SAFE else object
    half = L // 2
    cols = np.arange(lo, hi + 1, dtype=np.int64)
    C = cols.astype(dtype) * L + half
    numer = A[n] * D[m] + (C - A[m]) * D[n]
    rows = (numer // (D[m] * L)).astype(np.int64)
    cand_major = np.repeat(cols, 3)
    cand_minor = (rows[:, None] + np.arange(-1, 2)[None, :]).ravel()
    px = cand_major if m == 0 else cand_minor
    py = cand_minor if m == 0 else cand_major
    CX = px.astype(dtype) * L + half
    CY = py.astype(dtype) * L + half
    AX, AY = A[0] - CX, A[1] - CY
    ok = np.ones(len(px), bool)
    pos, neg = [], []
    for s1, s2 in _HALF_PLANES:
        NUM = half - (s1 * AX + s2 * AY)
        DEN = s1 * D[0] + s2 * D[1]
        if DEN > 0:
            pos.append((NUM, DEN))
            ok &= np.asarray(NUM > 0, bool)  # t_hi > 0
        elif DEN < 0:
            neg.append((NUM, DEN))
            ok &= np.asarray(NUM > DEN, bool)  # t_lo < 1
        else:
            ok &= np.asarray(NUM > 0, bool)
    for Ni, Di in neg:
        for Nj, Dj in pos:
            ok &= np.asarray(Ni * Dj > Nj * Di, bool)  # t_lo < t_hi
    b_out = np.asarray(np.abs(B[0] - CX) + np.abs(B[1] - CY) >= half, bool)
    keep = ok & b_out
    return px[keep], py[keep]



def exits_diamond_dyadic(a: np.ndarray, b: np.ndarray, px: np.ndarray, py: np.ndarray, scale_bits: int
                         ) -> np.ndarray | None:
    """The diamond-exit decision of the exact code, per candidate, for float64 endpoints whose
    values are exact multiples of 2^-(scale_bits - 1) (snapped positions plus a power-of-two
    nudge): ``a``, ``b`` (n, 2) each candidate's segment, ``px``, ``py`` (n,) its pixel.

    The same integer predicates as :func:`diamond_pixels_rational` with L = 2^scale_bits,
    vectorized in int64; None when a value is not such a multiple or too large for the
    products to stay exact (then the caller decides otherwise)."""
    L = float(1 << scale_bits)
    with np.errstate(invalid="ignore", over="ignore"):
        sa, sb = a * L, b * L  # exact: multiplication by a power of two
        if not (np.isfinite(sa).all() and np.isfinite(sb).all()):
            return None
        # |A|, |B|, |C| < M = 2^29: |NUM| <= 5M, |DEN| <= 4M, so |NUM DEN| < 20 M^2 < 2^63
        lim = float(1 << 29)
        if len(px) and (max(np.abs(sa).max(), np.abs(sb).max(), (np.abs(px).max() + 1) * L,
                            (np.abs(py).max() + 1) * L) >= lim):
            return None
        if not ((sa == np.floor(sa)).all() and (sb == np.floor(sb)).all()):
            return None
    A, B = sa.astype(np.int64), sb.astype(np.int64)
    half = 1 << (scale_bits - 1)
    Lint = 1 << scale_bits
    CX = px.astype(np.int64) * Lint + half
    CY = py.astype(np.int64) * Lint + half
    AX, AY = A[:, 0] - CX, A[:, 1] - CY
    DX, DY = B[:, 0] - A[:, 0], B[:, 1] - A[:, 1]
    ok = np.ones(len(px), bool)
    terms = []
    for s1, s2 in _HALF_PLANES:
        NUM = half - (s1 * AX + s2 * AY)
        DEN = s1 * DX + s2 * DY
        # den > 0: t_hi > 0 needs NUM > 0; den < 0: t_lo < 1 needs NUM > DEN; den = 0: NUM > 0
        ok &= np.where(DEN < 0, NUM > DEN, NUM > 0)
        terms.append((NUM, DEN))
    # t_lo < t_hi for each pair den_i < 0 < den_j. The half-planes come in opposite pairs,
    # (1, 1) / (-1, -1) and (1, -1) / (-1, 1), whose dens are negatives of each other: each
    # pair has one den > 0 and one den < 0, or both 0. So at most four pairs (i, j) are active.
    sides = []
    for p, q in ((0, 3), (1, 2)):
        (Np, Dp), (Nq, Dq) = terms[p], terms[q]
        pos_p = Dp > 0
        sides.append((np.where(pos_p, Nq, Np), np.where(pos_p, Dq, Dp),  # the negative one
                      np.where(pos_p, Np, Nq), np.where(pos_p, Dp, Dq),  # the positive one
                      Dp != 0))
    for Nn, Dn, _, _, nz_n in sides:
        for _, _, Npos, Dpos, nz_p in sides:
            ok &= ~(nz_n & nz_p) | (Nn * Dpos > Npos * Dn)
    b_out = np.abs(B[:, 0] - CX) + np.abs(B[:, 1] - CY) >= half
    return ok & b_out


__all__ = ["diamond_pixels_rational", "exits_diamond_dyadic"]
