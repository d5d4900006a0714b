"""renderer/visibility.py: the depth test resolved primitive by primitive, colour only for the
surviving fragments, gives exactly Framebuffer.write called once per primitive (colour, depth,
ids, counts), for every depth function, both depth formats and with the depth test off, on
seeded random batches with heavy overdraw and many equal depths (ties)."""

from __future__ import annotations

import numpy as np
import pytest

import renderer.framebuffer as framebuffer
from renderer.framebuffer import Framebuffer
from renderer.scene import DEPTH_FUNCS, FramebufferSpec, ViewportRect
from tests.frames import written_one_by_one


def _stream(rng, n_prims: int, w: int, h: int):
    """Primitives with many fragments at few pixels (overdraw), depths often equal."""
    out = []
    for _ in range(n_prims):
        n = int(rng.integers(0, 3 * w * h // 2))
        x = rng.integers(-1, w + 1, n)
        y = rng.integers(-1, h + 1, n)
        levels = rng.choice([0.0, 0.25, 0.5, 0.5 + 2.0 ** -30, 1.0], size=n)
        z = np.where(rng.random(n) < 0.7, levels, rng.uniform(-0.1, 1.1, n))
        out.append((x, y, z, rng.uniform(0, 1, (n, 4))))
    return out


@pytest.mark.parametrize("depth_test", [True, False])
@pytest.mark.parametrize("fmt", ["d24", "d32f"])
@pytest.mark.parametrize("func", DEPTH_FUNCS)
@pytest.mark.parametrize("seed", range(8))
def test_resolved_batch_equals_write_per_primitive(monkeypatch, func: str, fmt: str, depth_test: bool, seed: int):
    monkeypatch.setattr(framebuffer, "RESOLVE_BY_PRIMITIVE", True)
    monkeypatch.setattr(framebuffer.visibility, "MIN_REPEATS_PER_PRIMITIVE", 1)
    rng = np.random.default_rng(seed)
    w, h = 6, 5
    spec = FramebufferSpec(w, h, clear_depth=float(rng.choice([0.0, 0.5, 1.0])), depth_format=fmt)
    vp = ViewportRect(0, 0, w, h)
    stream = _stream(rng, 25, w, h)
    a, xs, ys, zs, cs, prim = written_one_by_one(spec, vp, depth_test, func, stream)
    b = Framebuffer(spec, vp, "gl", depth_test, func)
    asked: list[np.ndarray] = []

    def color_of(sel):
        asked.append(sel)
        return cs[sel]

    # in chunks, as the pipeline calls it (the buffer carries over between calls)
    cut = np.searchsorted(prim, [0, 7, 15, 25])
    for a0, a1 in zip(cut[:-1], cut[1:]):
        z_c, c_p = zs[a0:a1], prim[a0:a1]
        b.write_batch(xs[a0:a1], ys[a0:a1], c_p, lambda sel, z=z_c: z if sel is None else z[sel],
                      lambda sel, o=a0: color_of(sel + o), dedupe=True)
    for img_a, img_b in zip(a.images(), b.images()):
        np.testing.assert_array_equal(img_a, img_b)
    assert a.counts == b.counts
    # colour was asked only for survivors: at most one fragment per pixel and call
    assert all(len(s) <= w * h for s in asked)


def test_resolve_keeps_the_later_of_equal_depths_only_where_the_function_passes_ties():
    from renderer import visibility
    p = np.array([0, 1, 0, 1])
    starts = visibility.primitive_starts(np.array([0, 0, 1, 1]))
    for func, winners in (("lequal", [2, 3]), ("less", [0, 1]), ("always", [2, 3]), ("never", [])):
        depth = np.array([5, 5])
        scratch = np.full(2, -1, np.int64)
        compare = framebuffer.DEPTH_COMPARE[func]
        n_pass, w = visibility.resolve(p, starts, depth, np.array([3, 4, 3, 4]), compare, scratch)
        assert w.tolist() == winners, func
        assert (scratch == -1).all()
