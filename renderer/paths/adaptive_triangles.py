"""The ``adaptive`` precision's path for triangles, strips and fans: the exact mode's frame,
computed in float64 ball arithmetic (``renderer.paths.balls``) with exact fallbacks where a
bound cannot settle a decision (the argument: ``renderer.paths.adaptive``)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..batching import primitive_chunks, primitive_weights, run_chunks
from ..framebuffer import quantize_color, quantize_depth
from ..numbers import to_float64
from ..scene import Draw
from ..stages import rasterize_triangles_batch as batch
from ..stages.clip import clip_polygon, outcodes
from ..stages.clip_to_window import clip_to_window
from ..stages.cull import is_front, kept, polygon_area2
from ..stages.model_to_camera import transform_matrix
from ..stages.rasterize_triangles import edge_owned
from . import batched
from .balls import (CLIP_PLANES, EXACT, F64, U, b_add, b_div, b_mul, b_sub, certain_depth, certain_round,
                    certain_sign, certified_outcodes, inflate, quantize_exact)
from .context import DrawContext


class AdaptiveTriangles:
    """Steps 4-8 of :mod:`renderer.pipeline` for a ``triangles`` / ``triangle_strip`` /
    ``triangle_fan`` draw, with the exact mode's result (see :mod:`renderer.paths.adaptive`)."""

    def __init__(self, ctx: DrawContext, index: int, draw: Draw, tris: np.ndarray, provoking: np.ndarray,
                 view_e: np.ndarray, proj_e: np.ndarray) -> None:
        self.ctx, self.index, self.draw = ctx, index, draw
        self.tris, self.provoking = np.asarray(tris, np.int64).reshape(-1, 3 if len(np.shape(tris)) < 2
                                                                       else np.shape(tris)[1]), \
            np.asarray(provoking, np.int64)
        self.opts, self.scene = ctx.opts, ctx.scene
        self.stats = ctx.adaptive_stats
        C_e = proj_e @ (view_e @ transform_matrix(draw.model, EXACT))
        self.C_e = C_e
        C_r = to_float64(C_e)
        self.pos = np.asarray(draw.positions, np.float64)
        self.col = np.asarray(draw.colors, np.float64)
        with np.errstate(all="ignore"):
            self.clip_v = self.pos @ C_r.T
            # |fl(C_r p) - C_e p| <= (gamma_4 + u) |C_r| |p| (Higham §3.1), computed with margin
            self.clip_r = inflate(7 * U * (np.abs(self.pos) @ np.abs(C_r).T))
        self._clip_e: dict[int, np.ndarray] = {}
        self._prim_e: dict[int, Any] = {}
        self._plane: dict[int, Any] = {}  # primitive -> the normal of its plane in clip space (plane_depth)

    # exact data, computed only where needed ----------------------------------------------------

    def clip_exact(self, verts: np.ndarray) -> np.ndarray:
        """(k, 4) exact clip coordinates of vertices ``verts`` (cached): the exact mode's P V M p."""
        missing = [int(v) for v in verts if int(v) not in self._clip_e]
        if missing:
            ce = EXACT.array(self.pos[missing]) @ self.C_e.T
            for v, row in zip(missing, ce):
                self._clip_e[v] = row
        return np.array([self._clip_e[int(v)] for v in verts], dtype=object).reshape(len(verts), 4)

    def prim_exact(self, k: int) -> tuple[str, bool, Any]:
        """The exact mode's steps 4-6 for primitive k: (clip kind, culled, (window, inv_w, attrs) or None).

        The clip kind is what :func:`renderer.paths.per_primitive.polygon` records: inside, clip,
        rejected, or clipped (nothing left)."""
        if k in self._prim_e:
            return self._prim_e[k]
        ctx, vp, st = self.ctx, self.scene.viewport, self.ctx.state
        verts = self.tris[k]
        clip = self.clip_exact(verts)
        colors = EXACT.array(self.col[verts])
        kind = ctx.clip_class(outcodes(clip))
        result: Any = None
        culled = False
        if kind != "rejected":
            poly, attrs = (clip, colors) if kind == "inside" else clip_polygon(clip, colors)
            if len(poly) >= 3:
                window, inv_w = clip_to_window(poly, vp, EXACT, self.opts.convention)
                result = (window, inv_w, attrs)
            else:
                kind = "clipped"
        if result is not None and st.cull != "none":  # 6. cull (renderer.stages.cull)
            culled = not kept(is_front(polygon_area2(result[0]), st.front_face), st.cull)
        self._prim_e[k] = (kind, culled, result)
        return self._prim_e[k]

    def plane_depth(self, k: int, x: int, y: int) -> Any:
        """The exact mode's window depth at pixel (x, y) of any non-degenerate sub-triangle of
        primitive k (``gl`` convention), without clipping it exactly; None where this does not apply.

        The exact clip and the viewport map keep the points of primitive k on one plane: with
        n = the generalized cross product of its three exact clip vertices (n . v_i = 0), every
        clipped vertex (w > 0) has n_x x_d + n_y y_d + n_z z_d + n_w = 0 in normalized device
        coordinates, and x_d, y_d, z_d are affine in the window coordinates (GL spec, 'Controlling
        the Viewport'; ``renderer.stages.clip_to_window``). The exact barycentric interpolation of a
        sub-triangle with a non-zero area reproduces that affine function, so its depth at the
        pixel centre is the plane's: z_d = -(n_x x_d + n_y y_d + n_w) / n_z (n_z != 0 there, or
        the sub-triangle's window positions would be collinear)."""
        if self.opts.convention != "gl":
            return None
        if k not in self._plane:
            m = self.clip_exact(self.tris[k])
            cols = [[c for c in range(4) if c != j] for j in range(4)]
            n = [(-1) ** j * _det3(m[:, cols[j]]) for j in range(4)]
            self._plane[k] = n if n[2] != 0 else None
        n = self._plane[k]
        if n is None:
            return None
        vp, e = self.scene.viewport, EXACT.scalar
        near, far = vp.clamped_depth_range()
        sx, sy = e(vp.width) / e(2), e(vp.height) / e(2)
        xd = (e(x) + e(0.5) - (e(vp.x) + sx)) / sx
        yd = (e(y) + e(0.5) - (e(vp.y) + sy)) / sy
        zd = -(n[0] * xd + n[1] * yd + n[3]) / n[2]
        return (e(far) - e(near)) / e(2) * zd + (e(near) + e(far)) / e(2)

    # the draw --------------------------------------------------------------------------------------

    def run_draw(self) -> None:
        """Steps 4-8 of the draw: clip (4-5), cull (6), then the surviving primitives' records and
        fragments (7-8)."""
        base = self.ctx.n_assembled
        self.stats["adaptive_primitives"] += len(self.tris)
        fin, win_in, polys, exact_cls, n_surv = self._clip()
        keep_in, keep_poly = self._cull(fin, win_in, polys, exact_cls, n_surv)
        self._emit(fin, win_in, polys, keep_in, keep_poly, exact_cls, base)

    def _clip(self) -> tuple[np.ndarray, tuple[np.ndarray, ...], list[tuple[int, tuple[np.ndarray, ...]]],
                             np.ndarray, int]:
        """Steps 4-5 with certified decisions; returns the float-class triangles inside (indices),
        their window balls, the float-class clipped polygons (k, balls), the exact-class mask and
        the number of primitives that survive clipping."""
        ctx = self.ctx
        tris = self.tris
        M = len(tris)
        t0 = time.perf_counter()
        # 4. clip codes, certified
        cv, cr = self.clip_v, self.clip_r
        sure, code = certified_outcodes(cv, cr)
        if M:
            vsure = sure[tris].all(axis=1)
            c = code[tris]
            inside = vsure & ~c.any(axis=1)
            rejected = vsure & (np.bitwise_and.reduce(c, axis=1) != 0)
        else:
            vsure = inside = rejected = np.zeros(0, bool)
        to_clip = np.nonzero(vsure & ~inside & ~rejected)[0]
        exact_cls = np.zeros(M, bool)
        exact_cls[~vsure] = True
        # clipping in ball arithmetic; uncertain polygons go exact
        cp = cpr = ca = None
        cn = np.zeros(0, np.int64)
        if len(to_clip):
            cp, cpr, ca, cn, ok = clip_balls(cv[tris[to_clip]], cr[tris[to_clip]], self.col[tris[to_clip]])
            exact_cls[to_clip[~ok]] = True
        # the exact-class primitives: the exact mode's steps 4-6, now (their ids depend on them)
        for k in np.nonzero(exact_cls)[0]:
            self.prim_exact(int(k))
        # 5. window coordinates (balls) of the accepted float-class primitives
        clip_ok = np.zeros(M, bool)
        if len(to_clip):
            clip_ok[to_clip[ok & (cn > 0)]] = True
        fin = np.nonzero(inside & ~exact_cls)[0]
        fcl = np.nonzero(clip_ok)[0]
        win_in = self._window_balls(cv[tris[fin]].reshape(-1, 4), cr[tris[fin]].reshape(-1, 4))
        win_in = tuple(a.reshape(len(fin), 3, *a.shape[1:]) for a in win_in)
        polys: list[tuple[int, tuple[np.ndarray, ...]]] = []
        if len(fcl):
            qs = np.searchsorted(to_clip, fcl)
            valid = np.arange(cp.shape[1])[None, :] < cn[qs][:, None]
            wb = self._window_balls(cp[qs][valid], cpr[qs][valid])
            offs = np.concatenate([[0], np.cumsum(cn[qs])])
            for j, (k, q) in enumerate(zip(fcl.tolist(), qs.tolist())):
                a, b = offs[j], offs[j + 1]
                m = cn[q]
                polys.append((k, tuple(x[a:b] for x in wb) + (ca[0][q, :m], ca[1][q, :m])))
        # the clip stage's record: every primitive's kind, certified or exact
        kind_of = np.full(M, "", dtype=object)
        kind_of[inside & ~exact_cls] = "inside"
        kind_of[rejected & ~exact_cls] = "rejected"
        if len(to_clip):
            good = ok
            kind_of[to_clip[good & (cn > 0)]] = "clip"
            kind_of[to_clip[good & (cn == 0)]] = "clipped"
        for k in np.nonzero(exact_cls)[0]:
            kind_of[k] = self._prim_e[int(k)][0]
        for kind in ("rejected", "inside", "clip", "clipped"):
            nk = int((kind_of == kind).sum())
            if nk:
                ctx.count("clip", nk, 0 if kind in ("rejected", "clipped") else nk, **{kind: nk})
        n_surv = int(((kind_of == "inside") | (kind_of == "clip")).sum())
        if n_surv:
            ctx.count("clip_to_window", n_surv, n_surv)
        ctx.timings["clip"] += time.perf_counter() - t0
        return fin, win_in, polys, exact_cls, n_surv

    def _cull(self, fin: np.ndarray, win_in: tuple[np.ndarray, ...], polys: list[tuple[int, tuple[np.ndarray, ...]]],
              exact_cls: np.ndarray, n_surv: int) -> tuple[np.ndarray, list[bool]]:
        """Step 6 (renderer.stages.cull) with certified signs; an uncertain sign sends the primitive to
        the exact class (``exact_cls`` is updated). Returns whether each float triangle / polygon stays."""
        ctx, st = self.ctx, self.ctx.state
        # 6. cull (certified signs; uncertain -> exact)
        keep_in = np.ones(len(fin), bool)
        keep_poly = [True] * len(polys)
        if st.cull != "none" and n_surv:
            av, ar = _shoelace(win_in[0][:, :, 0], win_in[1][:, :, 0], win_in[0][:, :, 1], win_in[1][:, :, 1])
            sure_a = certain_sign(av, ar)
            keep_in = sure_a & kept(is_front(av, st.front_face), st.cull)
            for k in fin[~sure_a]:  # uncertain: the exact mode decides
                exact_cls[k] = True
                self.prim_exact(int(k))
            for q, (k, wb) in enumerate(polys):
                pv, pr = _shoelace(wb[0][None, :, 0], wb[1][None, :, 0], wb[0][None, :, 1], wb[1][None, :, 1])
                if certain_sign(pv, pr)[0]:
                    keep_poly[q] = bool(kept(bool(is_front(pv[0], st.front_face)), st.cull))
                else:
                    keep_poly[q] = False
                    exact_cls[k] = True
                    self.prim_exact(k)
            n_culled = int((~keep_in & sure_a).sum()) + sum(
                1 for q, kp in enumerate(keep_poly) if not kp and not exact_cls[polys[q][0]])
            n_culled += sum(1 for k in np.nonzero(exact_cls)[0] if self._prim_e[int(k)][1])
            n_kept = n_surv - n_culled
            if n_culled:
                ctx.count("cull", n_culled, 0, culled=n_culled)
            if n_kept:
                ctx.count("cull", n_kept, n_kept)
        return keep_in, keep_poly

    def _emit(self, fin: np.ndarray, win_in: tuple[np.ndarray, ...], polys: list[tuple[int, tuple[np.ndarray, ...]]],
              keep_in: np.ndarray, keep_poly: list[bool], exact_cls: np.ndarray, base: int) -> None:
        """The surviving primitives' ids and window records, then steps 7-8 (float and exact runs)."""
        ctx, tris = self.ctx, self.tris
        # the emitted primitives, in order: primitive k, class (0 float triangle, 1 float polygon,
        # 2 exact), reference (into fin / polys)
        ks, cls, ref = [], [], []
        sel_in = np.nonzero(keep_in & ~exact_cls[fin])[0]
        ks.append(fin[sel_in])
        cls.append(np.zeros(len(sel_in), np.int8))
        ref.append(sel_in)
        pq = [q for q, (k, _) in enumerate(polys) if keep_poly[q] and not exact_cls[k]]
        ks.append(np.array([polys[q][0] for q in pq], np.int64))
        cls.append(np.ones(len(pq), np.int8))
        ref.append(np.array(pq, np.int64))
        ex = [int(k) for k in np.nonzero(exact_cls)[0]
              if self._prim_e[int(k)][0] in ("inside", "clip") and not self._prim_e[int(k)][1]]
        ks.append(np.array(ex, np.int64))
        cls.append(np.full(len(ex), 2, np.int8))
        ref.append(np.full(len(ex), -1, np.int64))
        item_k = np.concatenate(ks).astype(np.int64)
        order = np.argsort(item_k, kind="stable")
        self.item_k = item_k[order]
        self.item_cls = np.concatenate(cls)[order]
        item_ref = np.concatenate(ref).astype(np.int64)[order]
        n_emit = len(self.item_k)
        if n_emit == 0:
            return
        first_id = ctx.new_ids(n_emit)
        self.first_id = first_id
        # the window records, made when first asked for (frame.WindowPrimitives), from the classes
        # as they are now: the float sub-triangles (ball windows), in rank order
        cls = self.item_cls.copy()
        r_tri = np.nonzero(cls == 0)[0]

        def windows() -> list[Any]:
            out: list[Any] = [None] * n_emit
            for r, wv in zip(r_tri.tolist(), np.take(win_in[0], item_ref[r_tri], axis=0)):
                out[r] = wv
            for r in np.nonzero(cls == 1)[0].tolist():
                out[r] = polys[item_ref[r]][1][0]
            for r in np.nonzero(cls == 2)[0].tolist():
                out[r] = to_float64(self.prim_exact(int(self.item_k[r]))[2][0])
            return out

        ctx.add_primitives(first_id, self.index, "polygon", windows, (self.item_k + base).tolist())
        ref = item_ref[r_tri]
        parts = [(r_tri, tuple(np.take(x, ref, axis=0) for x in win_in) +
                  (np.take(self.col, tris[self.item_k[r_tri]], axis=0), np.zeros((len(r_tri), 3, 4))),
                  np.zeros(len(r_tri), np.int64))]
        for r in np.nonzero(self.item_cls == 1)[0].tolist():
            wv = polys[item_ref[r]][1]
            m = len(wv[0]) - 2
            sel = np.stack([np.zeros(m, np.int64), np.arange(1, m + 1), np.arange(2, m + 2)], axis=1)
            parts.append((np.full(m, r, np.int64), tuple(x[sel] for x in wv), np.arange(m)))
        srk = np.concatenate([p[0] for p in parts])
        so = np.argsort(srk, kind="stable")
        self.S = [np.concatenate([p[1][j] for p in parts])[so] for j in range(6)]  # XV XR IV IR CV CR
        self.S_rank = srk[so]
        self.S_fan = np.concatenate([p[2] for p in parts])[so]
        # set-up decisions that cannot be certified send the primitive to the exact class
        if len(so):
            ok_setup = certify_setup(self.S[0], self.S[1], self.opts)
            for r in np.unique(self.S_rank[~ok_setup]).tolist():
                self.item_cls[r] = 2
        counts = np.zeros(n_emit, np.int64)
        t1 = time.perf_counter()
        self._rasterize(counts)
        ctx.timings["rasterize"] += time.perf_counter() - t1
        ctx.count("rasterize", n_emit, int((counts > 0).sum()), fragments=int(counts.sum()))

    # window coordinates in ball arithmetic (GL spec 'Controlling the Viewport') -------------------

    def _window_balls(self, clip: np.ndarray, rad: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(N, 4) clip balls -> window (N, 3) and 1/w (N,), values and radii."""
        vp = self.scene.viewport
        n_, f_ = vp.clamped_depth_range()
        with np.errstate(all="ignore"):
            iw, riw = b_div(np.ones(len(clip)), np.zeros(len(clip)), clip[:, 3], rad[:, 3])
            out_v = np.empty((len(clip), 3))
            out_r = np.empty((len(clip), 3))
            for a, (scale, off, rs, ro) in enumerate((
                    (vp.width / 2, vp.x + vp.width / 2, 0.0, 0.0),
                    (vp.height / 2, vp.y + vp.height / 2, 0.0, 0.0),
                    ((f_ - n_) / 2, (n_ + f_) / 2, U * abs((f_ - n_) / 2), U * abs((n_ + f_) / 2)))):
                nd, rnd = b_mul(clip[:, a], rad[:, a], iw, riw)
                v, r = b_mul(np.float64(scale), rs, nd, rnd)
                out_v[:, a], out_r[:, a] = b_add(v, r, np.float64(off), ro)
        return out_v, out_r, iw, riw

    # rasterization ---------------------------------------------------------------------------------

    def _rasterize(self, counts: np.ndarray) -> None:
        """Runs of consecutive float / exact primitives, in order."""
        exact = self.item_cls == 2
        edges = np.nonzero(np.diff(exact.astype(np.int8)))[0] + 1
        bounds = [0] + edges.tolist() + [len(exact)]
        for r, e in zip(bounds[:-1], bounds[1:]):
            if exact[r]:
                self._raster_exact(list(range(r, e)), counts)
            else:
                self._raster_float(r, e, counts)

    def _exact_subs(self, ranks: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The fan sub-triangles of primitives ``ranks`` in exact arithmetic."""
        xyz, iw, cols, rank, flat = [], [], [], [], []
        shading_flat = self.ctx.state.shading == "flat"
        for r in ranks:
            k = int(self.item_k[r])
            window, inv_w, attrs = self.prim_exact(k)[2]
            for i in range(1, len(window) - 1):
                sel = [0, i, i + 1]
                xyz.append(window[sel])
                iw.append(inv_w[sel])
                cols.append(attrs[sel])
                rank.append(r)
            if shading_flat:
                flat.append(EXACT.array(self.col[self.provoking[k]]))
        xyz_a = np.array(xyz, dtype=object).reshape(-1, 3, 3)
        return (xyz_a, np.array(iw, dtype=object).reshape(-1, 3), np.array(cols, dtype=object).reshape(-1, 3, 4),
                np.array(rank, np.int64), np.array(flat, dtype=object).reshape(-1, 4) if shading_flat else None)

    def _raster_exact(self, ranks: list[int], counts: np.ndarray) -> None:
        self.stats["adaptive_exact_primitives"] += len(ranks)
        xyz, iw, cols, rank, flat = self._exact_subs(ranks)
        r0 = ranks[0]
        c = batched.raster_triangles(self.ctx, xyz, iw, cols, rank - r0, self.first_id + r0, len(ranks), flat)
        counts[r0:r0 + len(ranks)] += c

    def _raster_float(self, r0: int, r1: int, counts: np.ndarray) -> None:
        """Primitives r0..r1-1 of the float class."""
        i0, i1 = np.searchsorted(self.S_rank, [r0, r1])
        XV, XR, IV, IR, CV, CR = (a[i0:i1] for a in self.S)
        flat = None
        if self.ctx.state.shading == "flat":
            flat = self.col[self.provoking[self.item_k[r0:r1]]]
        raster = _FloatRaster(self, XV, XR, IV, IR, CV, CR, self.S_rank[i0:i1] - r0, self.S_fan[i0:i1], r0, flat)
        raster.counts_global = counts
        counts[r0:r1] += raster.run()


def _det3(m: np.ndarray) -> Any:
    """The determinant of a 3 x 3 (exact) matrix, by the rule of Sarrus."""
    return (m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]) - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
            + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]))


def _shoelace(x: np.ndarray, rx: np.ndarray, y: np.ndarray, ry: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Twice the signed area sum_i x_i y_{i+1} - x_{i+1} y_i of (P, V) polygons, as a ball."""
    x1, rx1, y1, ry1 = (np.roll(a, -1, axis=1) for a in (x, rx, y, ry))
    a, ra = b_mul(x, rx, y1, ry1)
    b, rb = b_mul(x1, rx1, y, ry)
    t, rt = b_sub(a, ra, b, rb)
    v = t.sum(axis=1)
    n = t.shape[1]
    # recursive summation: (n - 1) u sum |t| (Higham §4.2)
    return v, inflate(rt.sum(axis=1) + n * U * np.abs(t).sum(axis=1))


def clip_balls(clip: np.ndarray, rad: np.ndarray, colors: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray], np.ndarray, np.ndarray]:
    """:func:`renderer.stages.clip_batch.clip_polygons` in ball arithmetic.

    Returns clip values and radii (P, V', 4), colour values and radii ((P, V', 4) each), counts,
    and ``ok`` (P,): False where an inside/outside decision could not be certified."""
    P, V, _ = clip.shape
    poly = np.concatenate([clip, colors], axis=2)
    prad = np.concatenate([rad, np.zeros_like(colors)], axis=2)
    c = np.full(P, V, np.int64)
    ok = np.ones(P, bool)
    with np.errstate(all="ignore"):
        for k, (a, s) in enumerate(CLIP_PLANES):
            P, V, C = poly.shape
            i = np.arange(V)
            valid = i[None, :] < c[:, None]
            d, rd = b_add(poly[:, :, 3], prad[:, :, 3], s * poly[:, :, a], prad[:, :, a])
            ok &= ~(valid & ~certain_sign(d, rd)).any(axis=1)
            inside = (d >= 0) & valid
            j = np.where(i[None, :] + 1 < c[:, None], i[None, :] + 1, 0)
            inside_j = np.take_along_axis(inside, j, axis=1)
            cross = valid & (inside != inside_j)
            n_out = inside.astype(np.int64) + cross
            new_c = n_out.sum(axis=1)
            pos = np.cumsum(n_out, axis=1) - n_out
            width = max(int(new_c.max()), 1)
            out = np.zeros((P, width, C))
            orad = np.zeros((P, width, C))
            pi, vi = np.nonzero(inside)
            out[pi, pos[pi, vi]] = poly[pi, vi]
            orad[pi, pos[pi, vi]] = prad[pi, vi]
            pc, vc = np.nonzero(cross)
            if len(pc):
                jc = j[pc, vc]
                ins = inside[pc, vc]
                a_v, a_r, b_v, b_r = poly[pc, vc], prad[pc, vc], poly[pc, jc], prad[pc, jc]
                pin, rin = np.where(ins[:, None], a_v, b_v), np.where(ins[:, None], a_r, b_r)
                pout, rout = np.where(ins[:, None], b_v, a_v), np.where(ins[:, None], b_r, a_r)
                da, rda, db, rdb = d[pc, vc], rd[pc, vc], d[pc, jc], rd[pc, jc]
                din, rdin = np.where(ins, da, db), np.where(ins, rda, rdb)
                dout, rdout = np.where(ins, db, da), np.where(ins, rdb, rda)
                den, rden = b_sub(din, rdin, dout, rdout)
                t, rt = b_div(din, rdin, den, rden)
                dv, rdv = b_sub(pout, rout, pin, rin)
                m, rm = b_mul(t[:, None], rt[:, None], dv, rdv)
                nv, nr = b_add(pin, rin, m, rm)
                out[pc, pos[pc, vc] + ins] = nv
                orad[pc, pos[pc, vc] + ins] = nr
            poly, prad, c = out, orad, new_c
        P, V, C = poly.shape
        valid = np.arange(V)[None, :] < c[:, None]
        ok &= ~(valid & ~certain_sign(poly[:, :, 3], prad[:, :, 3])).any(axis=1)
        keep = valid & (poly[:, :, 3] > 0)
        c = keep.sum(axis=1)
        pos = np.cumsum(keep, axis=1) - keep
        out = np.zeros((P, max(int(c.max()) if P else 0, 1), C))
        orad = np.zeros_like(out)
        pk, vk = np.nonzero(keep)
        out[pk, pos[pk, vk]] = poly[pk, vk]
        orad[pk, pos[pk, vk]] = prad[pk, vk]
        c = np.where(c < 3, 0, c)
    return out[:, :, :4], orad[:, :, :4], (out[:, :, 4:], orad[:, :, 4:]), c, ok


def certify_setup(XV: np.ndarray, XR: np.ndarray, opts: Any) -> np.ndarray:
    """(S,) bool: can the set-up decisions of each sub-triangle be certified? Radii well below a
    pixel (so the pixel range computed from the midpoints holds every exactly covered pixel), a
    nonzero unsnapped area (the barycentrics' denominator, and without snapping the orientation),
    and with snapping the rounding of every coordinate. (Edge ownership matters only at a pixel
    centre exactly on an edge, which only the exact fallback can see: it takes the exact
    ownership there.)"""
    with np.errstate(all="ignore"):
        ok = np.asarray((XR[:, :, :2] < 0.25).all(axis=(1, 2)), bool) & np.isfinite(XV).all(axis=(1, 2))
        x, rx, y, ry = XV[:, :, 0], XR[:, :, 0], XV[:, :, 1], XR[:, :, 1]
        a2, ra2 = _area(x, rx, y, ry)
        ok &= np.abs(a2) > 2 * ra2
        if opts.subpixel_bits > 0:
            sc = float(1 << opts.subpixel_bits)
            for v, r in ((x, rx), (y, ry)):
                t, rt = b_sub(v, r, 0.5, 0.0)
                ok &= certain_round(t * sc, rt * sc).all(axis=1)
    return ok


def _area(x: np.ndarray, rx: np.ndarray, y: np.ndarray, ry: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x1 - x0)(y2 - y0) - (y1 - y0)(x2 - x0) as a ball (the rasterizer's signed_area2)."""
    ax, rax = b_sub(x[:, 1], rx[:, 1], x[:, 0], rx[:, 0])
    by, rby = b_sub(y[:, 2], ry[:, 2], y[:, 0], ry[:, 0])
    ay, ray = b_sub(y[:, 1], ry[:, 1], y[:, 0], ry[:, 0])
    bx, rbx = b_sub(x[:, 2], rx[:, 2], x[:, 0], rx[:, 0])
    p, rp = b_mul(ax, rax, by, rby)
    q, rq = b_mul(ay, ray, bx, rbx)
    return b_sub(p, rp, q, rq)


class _FloatRaster:
    """The float class of a run: the batched rasterizer in float64 with certified decisions."""

    def __init__(self, owner: AdaptiveTriangles, XV: np.ndarray, XR: np.ndarray, IV: np.ndarray, IR: np.ndarray,
                 CV: np.ndarray, CR: np.ndarray, rank: np.ndarray, fan: np.ndarray, r0: int,
                 flat: np.ndarray | None) -> None:
        self.o = owner
        self.XV, self.XR, self.IV, self.IR, self.CV, self.CR = XV, XR, IV, IR, CV, CR
        self.rank, self.fan, self.r0, self.flat = rank, fan, r0, flat
        self.opts = owner.opts
        self.stats = owner.stats
        self.fb = owner.ctx.fb
        self._exact: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._flat_q: np.ndarray | None = None

    def run(self) -> np.ndarray:
        """Rasterize and write the run's primitives, in chunks (renderer.batching); a primitive whose
        spans cannot be found (an edge of unknown direction) goes to the exact class alone."""
        n_prims = int(self.rank.max()) + 1
        counts = np.zeros(n_prims, np.int64)
        limits = self.o.ctx.limits
        pw, starts = primitive_weights(self.XV[:, :, :2], self.rank, n_prims, self.o.ctx.bounds)

        def chunk(a: int, z: int) -> list[int]:
            return self._chunk(int(starts[a]), int(starts[z]), counts)

        def exact(r: int) -> None:
            self.o._raster_exact([self.r0 + r], self.counts_global)

        run_chunks(primitive_chunks(pw, limits.triangle_weight), set(), chunk, exact)
        return counts

    # exact data of one sub-triangle (in the Setup's vertex order) ---------------------------------

    def exact_sub(self, i: int, perm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if i not in self._exact:
            r = self.rank[i] + self.r0
            k = int(self.o.item_k[r])
            window, inv_w, attrs = self.o.prim_exact(k)[2]
            j = self.fan[i]
            sel = np.array([0, j + 1, j + 2])[perm]
            self._exact[i] = (window[sel], inv_w[sel], attrs[sel])
        return self._exact[i]

    def _chunk(self, i0: int, i1: int, counts: np.ndarray) -> list[int]:
        """Sub-triangles i0..i1 (whole primitives); returns [r] when primitive r (the first such)
        has a row whose spans cannot be found, having written nothing."""
        opts, fb = self.opts, self.fb
        s = batch.setup(self.XV[i0:i1], self.IV[i0:i1], self.CV[i0:i1], opts, F64, self.o.ctx.bounds)
        if not len(s.tri):
            return []
        sub = s.tri + i0  # Setup triangle -> sub-triangle index
        perm = s.perm
        XR = np.take_along_axis(self.XR[sub], perm[:, :, None], 1)
        IR = np.take_along_axis(self.IR[sub], perm, 1)
        CR = np.take_along_axis(self.CR[sub], perm[:, :, None], 1)
        bounds = _static_bounds(s, XR, IR, CR, opts)
        unsnapped = opts.subpixel_bits == 0

        def certify(k: int, tri: np.ndarray, y: np.ndarray, x: np.ndarray, e: np.ndarray) -> np.ndarray:
            self.stats["adaptive_edge_tests"] += len(e)
            if not unsnapped:  # fixed point: exact int64 already
                return np.asarray(e > 0, bool) | (np.asarray(e == 0, bool) & s.owned[tri, k])
            rE = bounds["rE"][tri, k]
            sure = np.asarray(np.abs(e) > rE, bool)
            out = np.asarray(e > 0, bool)
            for q in np.nonzero(~sure)[0]:
                self.stats["adaptive_exact_edge_tests"] += 1
                t = int(tri[q])
                xyz, _, _ = self.exact_sub(int(sub[t]), perm[t])
                a, b = xyz[k, :2], xyz[(k + 1) % 3, :2]
                px, py = EXACT.scalar(int(x[q])) + EXACT.scalar(0.5), EXACT.scalar(int(y[q])) + EXACT.scalar(0.5)
                ev = (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0])
                out[q] = ev > 0 or (ev == 0 and edge_owned(b[0] - a[0], b[1] - a[1], opts.tie_rule))
            return out

        if unsnapped:
            rows = batch.spans(s, opts, F64, certify=certify, both_ends=~certain_sign(s.dY, bounds["rdY"]))
        else:  # fixed point: the edge functions are exact int64
            rows = batch.spans(s, opts, F64)
        if len(rows.failed):  # an edge with an unknown direction changes its decision along a row
            return [int(np.unique(self.rank[sub[rows.failed]])[0])]
        rank = self.rank[sub]
        for frags, prim, dedupe in batched.row_groups(self.o.ctx, s, rows, rank, F64, counts, bounds["RZ"]):
            shader = batch.Shader(s, rows, frags, F64, None)
            fb.write_batch(frags.x, frags.y, prim + self.o.first_id + self.r0,
                           lambda sel, sh=shader, f=frags: self._depth(s, sh, f, sel, bounds, sub, perm),
                           lambda sel, sh=shader, f=frags: self._color(s, sh, f, sel, bounds, sub, perm),
                           dedupe=dedupe, inside=True, quantized=True)
        return []

    # certified quantization ------------------------------------------------------------------------

    def _exact_lam(self, t: int, sub: np.ndarray, perm: np.ndarray, x: int, y: int) -> tuple[Any, Any, Any, Any]:
        xyz, iw, cols = self.exact_sub(int(sub[t]), perm[t])
        cx, cy = EXACT.scalar(x) + EXACT.scalar(0.5), EXACT.scalar(y) + EXACT.scalar(0.5)
        w = xyz[:, :2]
        a2 = (w[1, 0] - w[0, 0]) * (w[2, 1] - w[0, 1]) - (w[1, 1] - w[0, 1]) * (w[2, 0] - w[0, 0])
        lam = []
        for i in range(3):
            a, b = w[(i + 1) % 3], w[(i + 2) % 3]
            lam.append(((b[0] - a[0]) * (cy - a[1]) - (b[1] - a[1]) * (cx - a[0])) / a2)
        return lam, xyz, iw, cols

    def _depth(self, s: Any, sh: Any, f: Any, sel: Any, bounds: dict, sub: np.ndarray, perm: np.ndarray) -> np.ndarray:
        z = sh.z(sel)
        t = f.tri if sel is None else f.tri[sel]
        rz = bounds["RZ"][t]
        fmt = self.o.scene.framebuffer.depth_format
        self.stats["adaptive_depths"] += len(z)
        out, sure = certain_depth(z, rz, fmt)
        for q in np.nonzero(~sure)[0]:
            self.stats["adaptive_exact_depths"] += 1
            fi = int(q) if sel is None else int(sel[q])
            t_i, x, y = int(f.tri[fi]), int(f.x[fi]), int(f.y[fi])
            ze = None
            if np.isfinite(rz[q]):  # a finite bound certifies the exact area non-zero (_static_bounds)
                ze = self.o.plane_depth(int(self.o.item_k[self.rank[sub[t_i]] + self.r0]), x, y)
            if ze is not None:
                self.stats["adaptive_plane_depths"] += 1
            else:
                lam, xyz, _, _ = self._exact_lam(t_i, sub, perm, x, y)
                ze = lam[0] * xyz[0, 2] + lam[1] * xyz[1, 2] + lam[2] * xyz[2, 2]
            out[q] = quantize_depth(np.array([ze], dtype=object), fmt)[0]
        return out

    def _color(self, s: Any, sh: Any, f: Any, sel: np.ndarray, bounds: dict, sub: np.ndarray,
               perm: np.ndarray) -> np.ndarray:
        t = f.tri[sel]
        self.stats["adaptive_colors"] += len(sel)
        if self.flat is not None:  # the provoking vertex's colour: a float, quantized exactly
            if self._flat_q is None:
                self._flat_q = quantize_exact(self.flat, np.ones(self.flat.shape, bool))
            return self._flat_q[self.rank[sub[t]]]
        c = sh.color(sel)
        with np.errstate(all="ignore"):
            tt = np.clip(c, 0.0, 1.0) * 255
            # first bound: the triangle's static bound (valid over its whole pixel range)
            rc = np.take(bounds["RC"], t)
            sure_ch = certain_round(tt, inflate((rc * 255)[:, None] + U * tt))
            out = np.rint(np.where(np.isfinite(tt), tt, 0)).astype(np.int64).astype(np.uint8)
            # a channel equal at the three vertices is that value exactly, wherever sum q_i != 0
            # (certain when the static bound exists: it needs the denominator's lower bound > 0)
            cm, cq = np.take(bounds["const"], t, axis=0), np.take(bounds["const_q"], t, axis=0)  # (rows: take)
            use = cm & np.isfinite(rc)[:, None]
            if use.any():
                out = np.where(use, cq, out)
                sure_ch |= use
            sure = _rows_all(sure_ch)
        todo = np.nonzero(~sure)[0]
        if len(todo):  # second bound: from this fragment's own denominator
            tq = t[todo]
            lam = sh.lam(sel[todo])
            iw = s.inv_w[tq]
            RQ, RN = bounds["RQ"][tq], bounds["RN"][tq]
            q = [lam[i] * iw[:, i] for i in range(3)]
            D = q[0] + q[1] + q[2]
            RD = inflate(RQ.sum(axis=1) + 3 * U * (np.abs(q[0]) + np.abs(q[1]) + np.abs(q[2])))
            ct = c[todo]
            with np.errstate(all="ignore"):
                den = (np.abs(D) - RD) * (1 - 2.0 ** -40)
                rc2 = inflate((RN + (np.abs(ct) + 2.0) * RD[:, None]) / np.where(den > 0, den, np.nan)[:, None]
                         + U * np.abs(ct))
                sure2 = (certain_round(tt[todo], inflate(rc2 * 255 + U * tt[todo])) & (rc2 < 1)).all(axis=1) & (den > 0)
            sure[todo] = sure2
        for qi in np.nonzero(~sure)[0]:
            self.stats["adaptive_exact_colors"] += 1
            fi = int(sel[qi])
            lam_e, xyz, iwe, cols = self._exact_lam(int(f.tri[fi]), sub, perm, int(f.x[fi]), int(f.y[fi]))
            qe = [lam_e[i] * iwe[i] for i in range(3)]
            ce = (qe[0] * cols[0] + qe[1] * cols[1] + qe[2] * cols[2]) / (qe[0] + qe[1] + qe[2])
            out[qi] = quantize_color(np.asarray(ce, dtype=object)[None])[0]
        return out


# One piece (over 80 lines): the bounds are one forward-error derivation, term by term in the order
# of the batched shader's operations; split, the terms would lose the derivation they follow.
def _static_bounds(s: Any, XR: np.ndarray, IR: np.ndarray, CR: np.ndarray, opts: Any) -> dict[str, np.ndarray]:
    """Per Setup triangle, bounds valid at every pixel centre of its pixel range:

    rE (T, 3)  |E_float - E_exact| of each coverage edge function (unsnapped coordinates)
    RZ (T,)    |z_float - z_exact|
    RQ (T, 3)  |q_i float - q_i exact|, q_i = lambda_i / w_i
    RN (T, 4)  |N float - N exact|, N = sum_i q_i c_i per channel

    The barycentric lambda_i = E'_i / a2 are affine in the pixel centre, so their largest
    magnitude over the pixel range is at a corner of it (Lmax, padded by 1)."""
    xyz = s.xyz
    T = len(xyz)
    x0, x1 = s.x0.astype(np.float64) + 0.5, s.x1.astype(np.float64) + 0.5
    y0, y1 = s.y0.astype(np.float64) + 0.5, s.y1.astype(np.float64) + 0.5
    out: dict[str, np.ndarray] = {}
    c4 = 4 * U
    with np.errstate(all="ignore"):
        if opts.subpixel_bits == 0:
            # the edge A -> B (lexicographic, as evaluated): A's radius from its vertex
            rE = np.zeros((T, 3))
            rdY_all = np.zeros((T, 3))
            for k in range(3):
                a_is_k = ~s.neg[:, k]
                ia = np.where(a_is_k, k, (k + 1) % 3)
                ib = np.where(a_is_k, (k + 1) % 3, k)
                rax = XR[np.arange(T), ia, 0]
                ray = XR[np.arange(T), ia, 1]
                rbx = XR[np.arange(T), ib, 0]
                rby = XR[np.arange(T), ib, 1]
                dX, dY = np.abs(s.dX[:, k]), np.abs(s.dY[:, k])
                rdX = inflate(rax + rbx + U * dX)
                rdY = inflate(ray + rby + U * dY)
                rdY_all[:, k] = rdY
                My = np.maximum(np.abs(y0 - s.A1[:, k]), np.abs(y1 - s.A1[:, k])) * (1 + c4)
                Mx = np.maximum(np.abs(x0 - s.A0[:, k]), np.abs(x1 - s.A0[:, k])) * (1 + c4)
                rE[:, k] = inflate(dX * (ray + 2 * c4 * My) + rdX * (My * (1 + c4) + ray)
                              + dY * (rax + 2 * c4 * Mx) + rdY * (Mx * (1 + c4) + rax))
            out["rE"] = rE
            out["rdY"] = rdY_all
        # barycentrics: lambda_i = E'_i / a2 with (a, b) = vertices (i+1, i+2)
        a2 = np.abs(s.a2)
        w = xyz[:, :, :2]
        wx, wy = w[:, :, 0], w[:, :, 1]
        rx, ry = XR[:, :, 0], XR[:, :, 1]
        _, ra2 = _area(wx, rx, wy, ry)
        RL = np.zeros((T, 3))
        Lmax = np.zeros((T, 3))
        corners = [(x0, y0), (x0, y1), (x1, y0), (x1, y1)]
        lam_all = np.zeros((T, 4, 3))
        for i in range(3):
            ia, ib = (i + 1) % 3, (i + 2) % 3
            bx, by = s.BX[:, i], s.BY[:, i]
            ax, ay = s.AX[:, i], s.AY[:, i]
            lam_c = np.stack([(bx * (cy - ay) - by * (cx - ax)) / s.a2 for cx, cy in corners], axis=1)
            lam_all[:, :, i] = lam_c
            Lmax[:, i] = np.abs(lam_c).max(axis=1) + 1.0
            rbx_ = inflate(rx[:, ia] + rx[:, ib] + U * np.abs(bx))
            rby_ = inflate(ry[:, ia] + ry[:, ib] + U * np.abs(by))
            My = np.maximum(np.abs(y0 - ay), np.abs(y1 - ay)) * (1 + c4)
            Mx = np.maximum(np.abs(x0 - ax), np.abs(x1 - ax)) * (1 + c4)
            RE = inflate(np.abs(bx) * (ry[:, ia] + 2 * c4 * My) + rbx_ * (My * (1 + c4) + ry[:, ia])
                    + np.abs(by) * (rx[:, ia] + 2 * c4 * Mx) + rby_ * (Mx * (1 + c4) + rx[:, ia]))
            RL[:, i] = inflate((RE + Lmax[:, i] * ra2) / (a2 * (1 - 2.0 ** -40)) + 2 * U * Lmax[:, i])
        bad = ~(RL < 0.5).all(axis=1) | ~(a2 > 2 * ra2)
        RL[bad] = np.inf
        z = np.abs(xyz[:, :, 2])
        rz = XR[:, :, 2]
        out["RZ"] = inflate((RL * z + Lmax * rz + RL * rz).sum(axis=1) + 4 * U * (Lmax * (z + rz)).sum(axis=1))
        iw = np.abs(s.inv_w)
        RQ = inflate(RL * iw + Lmax * IR + RL * IR + U * Lmax * (iw + IR))
        out["RQ"] = RQ
        Q = Lmax * (iw + IR) + RL
        cv = np.abs(s.colors)
        RN = inflate((RQ[:, :, None] * cv + Q[:, :, None] * CR + RQ[:, :, None] * CR).sum(axis=1)
                + 4 * U * (Q[:, :, None] * (cv + CR)).sum(axis=1))
        out["RN"] = RN
        # a static colour bound: D = sum_i lambda_i / w_i and N = sum_i lambda_i c_i / w_i are
        # affine in the pixel centre, so over the pixel range D is smallest and |N| largest at
        # a corner; with D >= Dlow > 0 there, |c| <= Cmax = Nmax / Dlow and
        # |c_float - c_exact| <= (RN + Cmax RD) / (Dlow - RD) + u Cmax
        iwv = s.inv_w
        Dc = (lam_all * iwv[:, None, :]).sum(axis=2)  # (T, 4 corners)
        Nc = np.einsum("tki,tic->tkc", lam_all * iwv[:, None, :], s.colors)  # (T, 4, 4)
        RD = inflate(RQ.sum(axis=1) + 3 * U * (Q * (iw + IR)).sum(axis=1) + 3 * U * np.abs(Dc).max(axis=1))
        Dlow = (Dc.min(axis=1) - 2 * RD) * (1 - 2.0 ** -40)
        Nmax = np.abs(Nc).max(axis=1) * (1 + 8 * U) + RN  # (T, 4)
        Cmax = Nmax / np.where(Dlow > 0, Dlow, np.nan)[:, None]
        RC = inflate(((RN + Cmax * RD[:, None]) / np.where(Dlow > 0, Dlow, np.nan)[:, None] + 2 * U * Cmax).max(axis=1))
        out["RC"] = np.where(np.isfinite(RC) & (Dlow > 0), RC, np.inf)
    # channels equal (and exact: no radius) at the three vertices, and their exact RGBA8 value
    const = (s.colors[:, 0] == s.colors[:, 1]) & (s.colors[:, 1] == s.colors[:, 2]) & (CR == 0).all(axis=1)
    out["const"] = const
    out["const_q"] = quantize_exact(s.colors[:, 0], const)
    return out


def _rows_all(b: np.ndarray) -> np.ndarray:
    """``b.all(axis=1)`` for a C-contiguous (n, 4) bool array: its four bytes (each 0 or 1) read as
    one uint32 are 0x01010101 exactly when all are 1 (any byte order); a reduction over an axis
    of 4 costs several times more."""
    if b.ndim == 2 and b.shape[1] == 4 and b.dtype == bool and b.flags.c_contiguous:
        return b.view(np.uint32)[:, 0] == 0x01010101
    return b.all(axis=1)
