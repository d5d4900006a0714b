"""Shared by the tests that prove two ways of drawing give the same frame (issue 15: every new path is
tested against the one-primitive path)."""

from __future__ import annotations

import numpy as np

from renderer.framebuffer import Framebuffer


def assert_same_frame(a, b) -> None:
    np.testing.assert_array_equal(a.color, b.color, err_msg="colour")
    np.testing.assert_array_equal(a.depth, b.depth, err_msg="depth")
    np.testing.assert_array_equal(a.primitive, b.primitive, err_msg="primitive ids")
    assert a.counts == b.counts
    assert [s.to_dict() for s in a.stages] == [s.to_dict() for s in b.stages]
    assert a.notes == b.notes
    assert len(a.primitives) == len(b.primitives)
    for p, q in zip(a.primitives, b.primitives):
        assert (p.id, p.draw, p.kind, p.source) == (q.id, q.draw, q.kind, q.source)
        np.testing.assert_array_equal(p.vertices, q.vertices)


def written_one_by_one(spec, vp, depth_test: bool, func: str, stream):
    """The reference for ``Framebuffer.write_batch``: ``stream`` (a list of (x, y, z, colour) per
    primitive, ids 0, 1, ...) written with ``Framebuffer.write`` one primitive at a time; also the
    same fragments concatenated, as the batched calls take them: (framebuffer, xs, ys, zs, cs, prim)."""
    fb = Framebuffer(spec, vp, "gl", depth_test, func)
    for pid, (x, y, z, c) in enumerate(stream):
        if len(x):
            fb.write(x, y, z, c, pid)
    xs, ys, zs, cs = (np.concatenate([s[i] for s in stream]) for i in range(4))
    prim = np.concatenate([np.full(len(s[0]), pid) for pid, s in enumerate(stream)])
    return fb, xs, ys, zs, cs, prim
