"""Step 5: clip coordinates -> normalized device -> window coordinates.

Every convention produces GL window coordinates (y up, pixel (i, j) covers
[i, i+1) x [j, j+1) with its centre at (i + 1/2, j + 1/2)), so the
rasterizers are shared; what differs is the mapping, taken from its source:

``gl`` (GL spec, 'Controlling the Viewport'):
    x_w = (p_x / 2) x_d + o_x,  o_x = x + p_x / 2   (same for y)
    z_w = ((f - n) / 2) z_d + (n + f) / 2

``cs45500`` (seed 000 §3): x_vp = 0.5 + (w/2)(x_p + 1), y_vp = 0.5 + (h/2)(y_p + 1)
``cs45500-2.001`` (seed 001 §3): x_pp = 0.5 + (w_vp/2.001)(x_ip + 1)

The seeds' pixel plane has logical pixel k at the integer k (seed 001 §3);
logical pixel k is framebuffer pixel k - 1 of the viewport (seed 000 §4,
x = round(x_vp) - 1), whose GL centre is k - 1/2. So a pixel-plane point
x_pp sits at x_w = x_vp0 + x_pp - 1/2 in window coordinates (and the same in
y, where the seeds' row h - round(y_pp) from the top is row round(y_pp) - 1
from the bottom). Depth is GL's in every convention.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from ..numbers import Precision, round_half_up
from ..scene import ViewportRect

SEED_SCALE = {"cs45500": 2, "cs45500-2.001": Fraction(2001, 1000)}


def divide(clip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Homogeneous division (003 eq. 5.2): (N, 4) clip -> (N, 3) NDC and (N,) 1/w."""
    inv_w = 1 / clip[:, 3] if clip.dtype == object else clip.dtype.type(1) / clip[:, 3]
    return clip[:, :3] * inv_w[:, None], inv_w


def clip_to_window(clip: np.ndarray, vp: ViewportRect, prec: Precision, convention: str = "gl"
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) clip coordinates (w > 0) -> (N, 3) window coordinates and (N,) 1/w_c."""
    ndc, inv_w = divide(clip)
    return ndc_to_window(ndc, vp, prec, convention), inv_w


def ndc_to_window(ndc: np.ndarray, vp: ViewportRect, prec: Precision, convention: str = "gl") -> np.ndarray:
    """(N, 3) normalized device coordinates -> (N, 3) window coordinates."""
    s = prec.scalar
    n, f = vp.clamped_depth_range()
    z_w = (s(f) - s(n)) / s(2) * ndc[:, 2] + (s(n) + s(f)) / s(2)
    if convention == "gl":
        x_w = s(vp.width) / s(2) * ndc[:, 0] + (s(vp.x) + s(vp.width) / s(2))
        y_w = s(vp.height) / s(2) * ndc[:, 1] + (s(vp.y) + s(vp.height) / s(2))
    else:
        x_pp, y_pp = view_plane_to_pixel_plane(ndc[:, 0], ndc[:, 1], vp, prec, convention)
        half = s(0.5)
        x_w = x_pp + (s(vp.x) - half)
        y_w = y_pp + (s(vp.y) - half)
    return np.stack([x_w, y_w, z_w], axis=1)


def view_plane_to_pixel_plane(x: np.ndarray, y: np.ndarray, vp: ViewportRect, prec: Precision,
                              convention: str) -> tuple[np.ndarray, np.ndarray]:
    """Seed 000 §3 / seed 001 §3: x_pp = 0.5 + (w / k)(x + 1), k = 2 or 2.001.

    NOTE: 2.001 is the seed's own factor (001 §3): it keeps x = +1 inside the
    logical viewport, 0.5 <= x_pp < w + 0.5, so round(x_pp) - 1 <= w - 1.
    In the exact mode k = 2001/1000 exactly; in float modes the nearest float.
    """
    k = SEED_SCALE[convention]
    k = prec.scalar(k) if prec.is_exact else prec.scalar(float(k))
    half, one = prec.scalar(0.5), prec.scalar(1)
    return (half + prec.scalar(vp.width) / k * (x + one),
            half + prec.scalar(vp.height) / k * (y + one))


def pixel_plane_to_pixel(x_pp: np.ndarray, y_pp: np.ndarray, vp: ViewportRect
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Seed 000 §4 / 001 §4: x = round(x_pp) - 1, y = h - round(y_pp) (Java Math.round).

    Returns viewport pixel coordinates with (0, 0) at the upper left.

    >>> vp = ViewportRect(0, 0, 4, 4)
    >>> pixel_plane_to_pixel(np.array([0.5, 4.49]), np.array([0.5, 4.49]), vp)
    (array([0, 3]), array([3, 0]))
    """
    return round_half_up(x_pp) - 1, vp.height - round_half_up(y_pp)
