"""Step 4, batched: Sutherland-Hodgman for many convex polygons at once, identical to
:func:`renderer.stages.clip.clip_polygon`.

Seed 003 §5.5.1 ('Clipping of polygons'): against each of the six planes in turn, walking the
vertices i -> j = i + 1 (mod n), emit P_i when it is inside, and the intersection
P_in + t (P_out - P_in), t = d_in / (d_in - d_out), computed from the inside vertex, when the
edge crosses the plane. Here every polygon of the batch takes one step per plane together:
polygons are rows of a padded array (P, V, 4 + K) with a vertex count each, the emitted
vertices of a row are placed by a cumulative count, and every value is computed with the same
operations as the one-polygon code (so the results are the same numbers, in every precision).
The plane distances come from ``distances`` (default :func:`renderer.stages.clip.plane_distances`,
the replaceable stage ``Stages.plane_distances``), as in the one-polygon code.
"""

from __future__ import annotations

import numpy as np

from .clip import Distances, plane_distances


def clip_polygons(clip: np.ndarray, attrs: np.ndarray, counts: np.ndarray | None = None,
                  distances: Distances = plane_distances) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clip P polygons against the six planes.

    ``clip`` (P, V, 4) and ``attrs`` (P, V, K), ``counts`` (P,) vertices per polygon (default V).
    Returns (P, V', 4), (P, V', K) and the new counts; a count is 0 when nothing is left (also
    when fewer than 3 vertices are, as :func:`clip_polygon` returns an empty polygon then).
    """
    P, V, _ = clip.shape
    if P == 0:
        return clip, attrs, np.zeros(0, np.int64)
    poly = np.concatenate([clip, attrs], axis=2)
    c = np.full(P, V, np.int64) if counts is None else np.asarray(counts, np.int64).copy()
    d_all = None  # the distances of poly's vertices to the six planes, while poly is unchanged
    for k in range(6):
        if not c.any():
            break
        P, V, C = poly.shape
        if d_all is None:
            d_all = distances(poly[:, :, :4].reshape(-1, 4)).reshape(P, V, -1)
        d = d_all[:, :, k]
        i = np.arange(V)
        valid = i[None, :] < c[:, None]
        inside = np.asarray(d >= 0, dtype=bool) & valid
        if not (valid & ~inside).any():  # every vertex inside this plane: each polygon is emitted as it is
            continue
        j = np.where(i[None, :] + 1 < c[:, None], i[None, :] + 1, 0)
        inside_j = np.take_along_axis(inside, j, axis=1)
        cross = valid & (inside != inside_j)
        n_out = inside.astype(np.int64) + cross
        new_c = n_out.sum(axis=1)
        pos = np.cumsum(n_out, axis=1) - n_out  # where vertex i's output starts
        out = np.zeros((P, max(int(new_c.max()), 1), C), dtype=poly.dtype)
        pi, vi = np.nonzero(inside)
        out[pi, pos[pi, vi]] = poly[pi, vi]
        pc, vc = np.nonzero(cross)
        if len(pc):
            jc = j[pc, vc]
            ins = inside[pc, vc]
            a, b = poly[pc, vc], poly[pc, jc]
            da, db = d[pc, vc], d[pc, jc]
            p_in, p_out = np.where(ins[:, None], a, b), np.where(ins[:, None], b, a)
            d_in, d_out = np.where(ins, da, db), np.where(ins, db, da)
            t = d_in / (d_in - d_out)
            out[pc, pos[pc, vc] + ins] = p_in + t[:, None] * (p_out - p_in)
        poly, c, d_all = out, new_c, None
    # nothing reaches the divide with w <= 0; fewer than 3 vertices is nothing
    P, V, C = poly.shape
    valid = np.arange(V)[None, :] < c[:, None]
    keep = valid & np.asarray(poly[:, :, 3] > 0, dtype=bool) if V else valid
    c = keep.sum(axis=1)
    pos = np.cumsum(keep, axis=1) - keep
    out = np.zeros((P, max(int(c.max()) if P else 0, 1), C), dtype=poly.dtype)
    pk, vk = np.nonzero(keep)
    out[pk, pos[pk, vk]] = poly[pk, vk]
    c = np.where(c < 3, 0, c)
    return out[:, :, :4], out[:, :, 4:], c
