"""Batch limits and the chunk scheduler shared by the batched and adaptive draw paths.

The batched paths (``renderer.paths.batched``, ``renderer.paths.adaptive``) process a draw's
primitives together, in *chunks* of whole primitives so that memory stays bounded whatever
the draw's size. Every step after the transforms is per vertex or per primitive, so where a
chunk ends changes no value; the frames are those of the one-primitive-at-a-time path
(``tests/test_batch_raster.py``, ``tests/test_adaptive.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np

from .stages.rasterize_triangles_batch import chunks


@dataclass(frozen=True)
class BatchLimits:
    """How much one chunk may hold, and when a draw is worth batching.

    fragments        fragments shaded at once by the batched rasterizer
    primitives       primitives of a draw taken through clipping, culling and set-up at once
    triangle_weight  bounding-box pixels (+ 8 per triangle) of the triangles set up at once
    min_primitives   ``batch="auto"``: float draws of fewer primitives take the per-primitive
                     path (the batched path pays about 2 ms per draw in NumPy calls)
    segments         line segments of a draw clipped and rasterized at once (``paths.batched_lines``)
    min_segments     ``batch="auto"``: line draws of fewer segments take the per-primitive path
    early_depth      rows certain to fail the depth test left unshaded (``stages.early_depth``):
                     "auto" where it pays (``early_depth.Tally``), "always", or "never"; the
                     frames are the same either way
    """

    fragments: int = 1 << 14
    primitives: int = 1 << 16
    triangle_weight: int = 1 << 18
    min_primitives: int = 8
    segments: int = 4096
    min_segments: int = 2
    early_depth: str = "auto"


DEFAULT_LIMITS = BatchLimits()


def primitive_weights(xy: np.ndarray, sub_rank: np.ndarray, n_prims: int, bounds: tuple[int, int, int, int]
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The memory weight of each primitive and where its sub-triangles start.

    ``xy`` (S, 3, 2) float64 window positions of S sub-triangles, ``sub_rank`` (S,) their
    primitive (nondecreasing). A sub-triangle weighs its bounding box clamped to ``bounds``
    (x0, y0, x1, y1) plus a border, (w + 2) (h + 2) + 8; a primitive the sum of its
    sub-triangles'. Returns (n_prims,) weights and (n_prims + 1,) starts: the sub-triangles of
    primitive r are ``starts[r]:starts[r + 1]``."""
    b = bounds
    with np.errstate(invalid="ignore", over="ignore"):
        ext = (np.clip(xy.max(axis=1), [b[0], b[1]], [b[2], b[3]])
               - np.clip(xy.min(axis=1), [b[0], b[1]], [b[2], b[3]]))
        weight = np.nan_to_num((ext[:, 0] + 2) * (ext[:, 1] + 2), nan=1.0) + 8
    starts = np.searchsorted(sub_rank, np.arange(n_prims + 1))
    pw = np.add.reduceat(weight, starts[:-1]) if n_prims else weight[:0]
    pw[starts[:-1] == starts[1:]] = 0  # (reduceat gives a primitive with no sub-triangle its neighbour's)
    return pw, starts


def primitive_chunks(weights: np.ndarray, budget: int) -> list[tuple[int, int]]:
    """Consecutive ranges a..z of primitives whose weights sum to at most ``budget`` (at least one each)."""
    return chunks(weights, budget)


def run_chunks(ranges: Iterable[tuple[int, int]], singles: set[int], run_chunk: Callable[[int, int], list[int]],
               run_single: Callable[[int], None]) -> None:
    """Run primitive ranges in order; a primitive in ``singles`` runs alone through ``run_single``.

    ``run_chunk(a, z)`` processes primitives a..z-1 together and returns the primitives it could
    not do (then nothing of the range was written): they join ``singles`` and the range runs
    again, split around the first of them, so the primitives reach the framebuffer in order.
    """
    queue = list(ranges)
    while queue:
        a, z = queue.pop(0)
        r = next((r for r in range(a, z) if r in singles), None) if singles else None
        if r is not None:
            if a < r:
                queue[0:0] = [(a, r), (r, r + 1)] + ([(r + 1, z)] if r + 1 < z else [])
                continue
            run_single(r)
            if r + 1 < z:
                queue.insert(0, (r + 1, z))
            continue
        failed = run_chunk(a, z)
        if failed:
            singles.update(failed)
            queue.insert(0, (a, z))
