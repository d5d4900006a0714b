"""The ``adaptive`` precision's path for diamond-exit lines, strips and loops (the argument:
``renderer.paths.adaptive``)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..scene import Draw
from ..stages.clip import outcodes
from ..stages.rasterize_lines import DIAMOND_HALF_PLANES, endpoint_nudge
from ..stages.rasterize_lines_exact import exits_diamond_dyadic
from . import per_primitive
from .adaptive_triangles import AdaptiveTriangles
from .balls import (EXACT, TINY, U, b_add, b_div, b_mul, b_sub, certain_depth, certain_round, certain_sign,
                    certified_outcodes, inflate, quantize_exact)
from .context import DrawContext

LINE_CHUNK = 2048  # segments rasterized together (bounded memory)


def _ball_cmp_lt(a: np.ndarray, ra: np.ndarray, b: np.ndarray, rb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(is a < b certainly, is a >= b certainly) for balls (infinite values: exact)."""
    with np.errstate(invalid="ignore"):
        d = b - a
        r = np.where(np.isfinite(d), inflate(ra + rb + U * np.abs(d)), 0.0)
        return np.asarray(d > r, bool), np.asarray(-d > r, bool) | np.asarray((d == 0) & (r == 0), bool)


class LineFragments:
    """Certified fragments of consecutive segments k0, k0 + 1, ...: segment q's (q = k - k0)
    are x, y, zq (stored depth), rgba [starts[q]:starts[q + 1]] (widened, in the exact code's
    order); ``ok[q]`` whether the segment is certified; ``win`` (S, 2, 3) window positions."""

    def __init__(self, k0: int, ok: np.ndarray, starts: np.ndarray, x: np.ndarray, y: np.ndarray,
                 zq: np.ndarray, rgba: np.ndarray, win: np.ndarray) -> None:
        self.k0, self.ok, self.starts, self.win = k0, ok, starts, win
        self.x, self.y, self.zq, self.rgba = x, y, zq, rgba


def nudge_bits(opts) -> int:
    """k with every nudge component a multiple of 2^-(k - 1) (the diamond rule's endpoint nudge)."""
    return max(int(v.denominator).bit_length() for v in endpoint_nudge(opts))


class AdaptiveLines:
    """``lines`` / ``line_strip`` / ``line_loop`` with the diamond-exit rule in the ``gl``
    convention (:mod:`renderer.stages.rasterize_lines`), every decision certified in float64:
    the segments inside the view volume are rasterized together in ball arithmetic; a segment
    with any uncertain decision (its clip codes, snapping, the major axis, a diamond test, the
    rounding of a depth or a colour), and every segment that needs clipping, runs the exact
    mode's code for that segment, in order."""

    def __init__(self, ctx: DrawContext, index: int, draw: Draw, prims: list, provoking: list,
                 view_e: np.ndarray, proj_e: np.ndarray) -> None:
        self.ctx, self.index, self.draw = ctx, index, draw
        self.segs = np.asarray(prims, np.int64).reshape(-1, 2)
        self.provoking = np.asarray(provoking, np.int64)
        self.tri = AdaptiveTriangles(ctx, index, draw, self.segs, self.provoking, view_e, proj_e)
        self.opts, self.scene, self.stats = ctx.opts, ctx.scene, ctx.adaptive_stats

    def run_draw(self) -> None:
        t = self.tri
        segs = self.segs
        M = len(segs)
        self.stats["adaptive_primitives"] += M
        cv, cr = t.clip_v, t.clip_r
        sure, code = certified_outcodes(cv, cr)
        vsure = sure[segs].all(axis=1) if M else np.zeros(0, bool)
        c = code[segs] if M else np.zeros((0, 2), np.int64)
        inside = vsure & ~c.any(axis=1)
        rejected = vsure & (np.bitwise_and.reduce(c, axis=1) != 0) if M else np.zeros(0, bool)
        cls = np.where(inside, 0, np.where(rejected, 1, 2))  # 0 float, 1 rejected, 2 exact
        self._runs(cls, 0, M, first=True)

    def _runs(self, cls: np.ndarray, k0: int, k1: int, first: bool) -> None:
        """Segments k0..k1-1 in order, by runs of one class; float runs LINE_CHUNK at a time."""
        k = k0
        while k < k1:
            e = k
            while e < k1 and cls[e] == cls[k]:
                e += 1
            if cls[k] == 1:
                self.ctx.count("clip", e - k, 0, rejected=e - k)
            elif cls[k] == 2:
                self.stats["adaptive_exact_primitives"] += e - k
                self._exact(k, e)
            elif first:
                for a in range(k, e, LINE_CHUNK):
                    b = min(a + LINE_CHUNK, e)
                    frags = self._rasterize(np.arange(a, b))
                    sub = cls.copy()
                    sub[a:b][~frags.ok] = 2
                    self.frags = frags
                    self._runs(sub, a, b, first=False)
            else:
                self._write(k, e, self.frags)
            k = e

    def _exact(self, k0: int, k1: int) -> None:
        ctx, t = self.ctx, self.tri
        flat = self.ctx.state.shading == "flat"
        for k in range(k0, k1):
            verts = self.segs[k]
            clip = t.clip_exact(verts)
            colors = EXACT.array(t.col[verts])
            ctx.source = ctx.n_assembled + k
            per_primitive.segment(ctx, self.index, clip, colors, outcodes(clip),
                                  EXACT.array(t.col[self.provoking[k]]) if flat else None)

    def _write(self, k0: int, k1: int, frags: "LineFragments") -> None:
        ctx = self.ctx
        n = k1 - k0
        ctx.count("clip", n, n, inside=n)
        ctx.count("clip_to_window", n, n)
        first = ctx.new_ids(n)
        q0, q1 = k0 - frags.k0, k1 - frags.k0
        ctx.add_primitives(first, self.index, "line", list(frags.win[q0:q1]),
                           range(ctx.n_assembled + k0, ctx.n_assembled + k1))
        counts = np.diff(frags.starts[q0:q1 + 1])
        total = int(counts.sum())
        ctx.count("rasterize", n, int(np.count_nonzero(counts)), fragments=total)
        if not total:
            return
        f0, f1 = int(frags.starts[q0]), int(frags.starts[q1])
        x, y, zq, rgba = frags.x[f0:f1], frags.y[f0:f1], frags.zq[f0:f1], frags.rgba[f0:f1]
        prim = np.repeat(np.arange(first, first + n), counts)
        tt = time.perf_counter()
        ctx.fb.write_batch(x, y, prim, lambda sel: zq if sel is None else zq[sel], lambda sel: rgba[sel],
                           dedupe=True, quantized=True)
        ctx.timings["framebuffer"] += time.perf_counter() - tt

    # One piece (over 80 lines): the diamond-exit rule of rasterize_lines.py step by step in ball
    # arithmetic, each step certifying the decision the exact code makes at the same point.
    def _rasterize(self, ks: np.ndarray) -> "LineFragments":
        """The certified fragments of segments ``ks`` (consecutive, inside the view volume), as
        :class:`LineFragments`; segments whose ``ok`` is False need the exact code."""

        t, opts, st = self.tri, self.opts, self.ctx.state
        verts = self.segs[ks]
        wv, wr, iv, ir = t._window_balls(t.clip_v[verts.ravel()], t.clip_r[verts.ravel()])
        S = len(ks)
        wv, wr, iv, ir = wv.reshape(S, 2, 3), wr.reshape(S, 2, 3), iv.reshape(S, 2), ir.reshape(S, 2)
        ok = np.ones(S, bool)
        with np.errstate(all="ignore"):
            ok &= np.isfinite(wv).all(axis=(1, 2)) & (wr < 0.25).all(axis=(1, 2))
            # coverage coordinates: snapped (llvmpipe's fixed point, then exact) or the window position
            if opts.subpixel_bits > 0:
                sc = float(1 << opts.subpixel_bits)
                tv, tr = b_sub(wv[:, :, :2], wr[:, :, :2], 0.5, 0.0)
                ok &= certain_round(tv * sc, tr * sc).all(axis=(1, 2))
                xy = np.rint(np.where(np.isfinite(tv), tv * sc, 0.0)) / sc + 0.5
                rxy = np.zeros_like(xy)
            else:
                xy, rxy = wv[:, :, :2], wr[:, :, :2]
            ex, ey = (float(v) for v in endpoint_nudge(opts))
            a, ra = b_add(xy[:, 0], rxy[:, 0], np.array([ex, ey]), 0.0)
            b, rb = b_add(xy[:, 1], rxy[:, 1], np.array([ex, ey]), 0.0)
            d, rd = b_sub(b, rb, a, ra)
            # zero length (the exact code draws nothing) and the major axis must be certain
            ok &= (np.abs(d) > rd).any(axis=1)
            gap, rgap = b_sub(np.abs(d[:, 0]), rd[:, 0], np.abs(d[:, 1]), rd[:, 1])
            ok &= certain_sign(gap, rgap)
            major = np.where(gap >= 0, 0, 1)
            # the line's minor coordinate at each column centre must be good to well below a pixel
            dmaj_abs = np.abs(np.take_along_axis(d, major[:, None], 1)[:, 0])
            ok &= rd.max(axis=1) * 64 < dmaj_abs
            # candidates: columns over the major extent, the rows around the line that can hold a
            # pixel the exact code produces (below)
            am, bm = np.take_along_axis(a, major[:, None], 1)[:, 0], np.take_along_axis(b, major[:, None], 1)[:, 0]
            ram = np.take_along_axis(ra, major[:, None], 1)[:, 0]
            lo = np.floor(np.minimum(am, bm) - ram - 1e-9) - 1
            hi = np.floor(np.maximum(am, bm) + ram + 1e-9) + 1
            ok &= np.isfinite(lo) & np.isfinite(hi) & (hi - lo < 1 << 16)
        lo = np.where(ok, lo, 0).astype(np.int64)
        hi = np.where(ok, hi, -1).astype(np.int64)
        ncol = np.maximum(hi - lo + 1, 0)
        seg = np.repeat(np.arange(S), ncol)
        col = np.repeat(lo, ncol) + (np.arange(int(ncol.sum())) - np.repeat(np.cumsum(ncol) - ncol, ncol))
        mj = np.repeat(major, ncol)
        ar = np.arange(S)
        minor = 1 - major

        def per_column(v: np.ndarray, axis: np.ndarray) -> np.ndarray:  # v[seg, axis[seg]], per column
            return np.repeat(v[ar, axis], ncol)

        with np.errstate(all="ignore"):
            amaj, amin, ramin = per_column(a, major), per_column(a, minor), per_column(ra, minor)
            dmaj, dmin = per_column(d, major), per_column(d, minor)
            cmin = amin + (col + 0.5 - amaj) * dmin / dmaj
            # Only the row floor(c*) can hold a produced pixel, c* the exact line's minor coordinate
            # at the column centre: a line of slope |s| <= 1 (the major axis) through the diamond of
            # a centre at minor offset v0 has |u| + |v0 + s u| >= |v0| at every major offset u, so
            # it misses the open diamond unless |v0| < 1/2. So the candidates are the rows of
            # [c - e, c + e], e bounding |c - c*|: a's radii, the slope's error over at most
            # |d_major| + 3 columns (rd 64 < |d_major| is checked above), and the float evaluation.
            ramaj = per_column(ra, major)
            rdm = np.repeat(rd.max(axis=1), ncol)
            e = ramin + ramaj + 2.1 * rdm * (1.0 + 3.0 / np.abs(dmaj)) + 1e-6
            base_row = np.floor(cmin - e)
            span = (np.floor(cmin + e) - base_row).astype(np.int64) + 1
            okc = np.isfinite(base_row) & (span <= 6)
        bad_seg = np.unique(seg[~okc])
        ok[bad_seg] = False
        span = np.where(okc, span, 0)
        off = np.arange(int(span.sum())) - np.repeat(np.cumsum(span) - span, span)
        cseg = np.repeat(seg, span)  # the candidates' segments, nondecreasing
        per_seg = np.bincount(cseg, minlength=S)  # candidates of each segment
        cmaj_pix = np.repeat(col, span)
        cmin_pix = np.repeat(base_row, span).astype(np.int64) + off
        cmj = np.repeat(mj, span)
        px = np.where(cmj == 0, cmaj_pix, cmin_pix)
        py = np.where(cmj == 0, cmin_pix, cmaj_pix)
        exact_hit = None
        if opts.subpixel_bits > 0:  # dyadic endpoints: the exact decisions in integers (rasterize_lines_exact)
            exact_hit = exits_diamond_dyadic(np.repeat(np.where(ok[:, None], a, 0.0), per_seg, axis=0),
                                             np.repeat(np.where(ok[:, None], b, 0.0), per_seg, axis=0), px, py,
                                             max(nudge_bits(opts), opts.subpixel_bits + 1))
        if exact_hit is not None:
            hit, sure_hit = exact_hit, np.ones(len(px), bool)
        else:
            hit, sure_hit = self._diamond(a[cseg], ra[cseg], b[cseg], rb[cseg], px, py)
        ok[np.unique(cseg[~sure_hit])] = False
        self.stats["adaptive_edge_tests"] += len(px)
        keep = hit & ok[cseg]
        fs, fx, fy = cseg[keep], px[keep], py[keep]
        # the exact code's order (segment, then the major and the minor coordinate): the candidates
        # were made in it (columns ascending, rows ascending within a column); checked, not assumed
        fmaj, fmin = np.where(cmj[keep] == 0, fx, fy), np.where(cmj[keep] == 0, fy, fx)
        step_s, step_M, step_m = np.diff(fs), np.diff(fmaj), np.diff(fmin)
        if not ((step_s > 0) | ((step_s == 0) & ((step_M > 0) | ((step_M == 0) & (step_m > 0))))).all():
            order = np.lexsort((fmin, fmaj, fs))
            fs, fx, fy = fs[order], fx[order], fy[order]
        zq, rgba, fok = self._attributes(fs, fx, fy, wv, wr, iv, ir, ks)
        ok[np.unique(fs[~fok])] = False
        x_major = (np.abs(xy[:, 1, 0] - xy[:, 0, 0]) >= np.abs(xy[:, 1, 1] - xy[:, 0, 1]))
        gx, rgx = b_sub(np.abs(xy[:, 1, 0] - xy[:, 0, 0]), rxy[:, 0, 0] + rxy[:, 1, 0],
                        np.abs(xy[:, 1, 1] - xy[:, 0, 1]), rxy[:, 0, 1] + rxy[:, 1, 1])
        ok &= certain_sign(gx, rgx) | ((gx == 0) & (rgx <= TINY * 4) & (opts.subpixel_bits > 0))
        # wide lines (rasterize_lines.widen, for every segment at once): each fragment repeated
        # round(width) times along the minor axis, in the same order
        w = max(1, int(np.floor(st.line_width + 0.5)))
        if w > 1:
            src = np.repeat(np.arange(len(fs)), w)
            offs = np.tile(np.arange(w) - (w - 1) // 2, len(fs))
            xm = x_major[fs][src]
            fx, fy = np.where(xm, fx[src], fx[src] + offs), np.where(xm, fy[src] + offs, fy[src])
            fs, zq, rgba = fs[src], zq[src], rgba[src]
        return LineFragments(int(ks[0]) if S else 0, ok, np.searchsorted(fs, np.arange(S + 1)), fx, fy, zq, rgba, wv)

    def _diamond(self, a: np.ndarray, ra: np.ndarray, b: np.ndarray, rb: np.ndarray, px: np.ndarray,
                 py: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cyrus-Beck of the segment a -> b with the open diamond at each pixel centre, and
        whether the exit rule's decision (intersects, and b not inside) is certain."""

        n = len(px)
        with np.errstate(all="ignore"):
            cx, cy = px + 0.5, py + 0.5
            ax, rax = b_sub(a[:, 0], ra[:, 0], cx, 0.0)
            ay, ray = b_sub(a[:, 1], ra[:, 1], cy, 0.0)
            bx, rbx = b_sub(b[:, 0], rb[:, 0], cx, 0.0)
            by, rby = b_sub(b[:, 1], rb[:, 1], cy, 0.0)
            dx, rdx = b_sub(b[:, 0], rb[:, 0], a[:, 0], ra[:, 0])
            dy, rdy = b_sub(b[:, 1], rb[:, 1], a[:, 1], ra[:, 1])
            yes = np.ones(n, bool)   # every term certainly true so far
            no = np.zeros(n, bool)   # some term certainly false
            los, his = [], []
            for s1, s2 in DIAMOND_HALF_PLANES:
                sa, rsa = b_add(s1 * ax, rax, s2 * ay, ray)
                num, rnum = b_sub(0.5, 0.0, sa, rsa)
                den, rden = b_add(s1 * dx, rdx, s2 * dy, rdy)
                pos = np.asarray(den > rden, bool)
                neg = np.asarray(-den > rden, bool)
                zero = np.asarray((den == 0) & (rden <= 4 * TINY), bool)
                unsure = ~(pos | neg | zero)
                yes &= ~unsure
                tq, rtq = b_div(num, rnum, den, rden)
                los.append((np.where(neg, tq, -np.inf), np.where(neg, rtq, 0.0)))
                his.append((np.where(pos, tq, np.inf), np.where(pos, rtq, 0.0)))
                # den == 0: the half-plane must hold for the whole line: num > 0
                z_yes, z_no = certain_sign(num, rnum) & (num > 0), certain_sign(num, rnum) & (num < 0)
                z_no |= (num == 0) & (rnum <= 4 * TINY)
                yes &= ~zero | z_yes
                no |= zero & z_no
            for lo, rlo in los:
                for hi, rhi in his:
                    lt, ge = _ball_cmp_lt(lo, rlo, hi, rhi)
                    yes &= lt
                    no |= ge
                lt1, ge1 = _ball_cmp_lt(lo, rlo, np.ones(n), np.zeros(n))
                yes &= lt1
                no |= ge1
            for hi, rhi in his:
                gt0, le0 = _ball_cmp_lt(np.zeros(n), np.zeros(n), hi, rhi)
                yes &= gt0
                no |= le0
            # b inside its diamond: |bx| + |by| < 1/2 (then no fragment: the exit rule)
            sb, rsb = b_add(np.abs(bx), rbx, np.abs(by), rby)
            b_in, b_out = _ball_cmp_lt(sb, rsb, np.full(n, 0.5), np.zeros(n))
            yes &= b_out
            no |= b_in
        hit = yes & ~no
        return hit, yes | no

    def _attributes(self, fs: np.ndarray, fx: np.ndarray, fy: np.ndarray, wv: np.ndarray, wr: np.ndarray,
                    iv: np.ndarray, ir: np.ndarray, ks: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stored depth and RGBA8 of the width-1 fragments, certified (as rasterize_segment).

        ``fs`` (nondecreasing) is each fragment's segment. What depends only on the segment (its
        direction, major axis, end colours) is computed per segment and spread to its fragments
        (``np.repeat``: the same operands, so the same values as per fragment); colours are
        computed channel by channel."""
        opts, st = self.opts, self.ctx.state
        fmt = self.scene.framebuffer.depth_format
        n, S = len(fs), len(wv)
        cnt = np.bincount(fs, minlength=S)

        def spread(v: np.ndarray) -> np.ndarray:  # per segment -> per fragment
            return np.repeat(v, cnt, axis=0)

        with np.errstate(all="ignore"):
            pa_s, rpa_s = wv[:, 0, :2], wr[:, 0, :2]
            dd_s, rdd_s = b_sub(wv[:, 1, :2], wr[:, 1, :2], pa_s, rpa_s)
            cx, cy = fx + 0.5, fy + 0.5
            ok = spread((np.abs(dd_s) > rdd_s).any(axis=1))  # len2 != 0 certainly
            if opts.line_interpolation == "major-axis":
                gap, rgap = b_sub(np.abs(dd_s[:, 0]), rdd_s[:, 0], np.abs(dd_s[:, 1]), rdd_s[:, 1])
                ok &= spread(certain_sign(gap, rgap))
                m = np.where(gap >= 0, 0, 1)
                ar = np.arange(S)
                c_m = np.where(spread(m) == 0, cx, cy)
                num, rnum = b_sub(c_m, 0.0, spread(pa_s[ar, m]), spread(rpa_s[ar, m]))
                tv, rt = b_div(num, rnum, spread(dd_s[ar, m]), spread(rdd_s[ar, m]))
            else:
                pa, rpa, dd, rdd = spread(pa_s), spread(rpa_s), spread(dd_s), spread(rdd_s)
                ux, rux = b_sub(cx, 0.0, pa[:, 0], rpa[:, 0])
                uy, ruy = b_sub(cy, 0.0, pa[:, 1], rpa[:, 1])
                p1, rp1 = b_mul(ux, rux, dd[:, 0], rdd[:, 0])
                p2, rp2 = b_mul(uy, ruy, dd[:, 1], rdd[:, 1])
                num, rnum = b_add(p1, rp1, p2, rp2)
                l1, rl1 = b_mul(dd[:, 0], rdd[:, 0], dd[:, 0], rdd[:, 0])
                l2, rl2 = b_mul(dd[:, 1], rdd[:, 1], dd[:, 1], rdd[:, 1])
                len2, rlen2 = b_add(l1, rl1, l2, rl2)
                tv, rt = b_div(num, rnum, len2, rlen2)
            if opts.line_interpolation != "major-axis":  # major-axis extrapolates, as rasterize_segment
                tv = np.clip(tv, 0.0, 1.0)  # clamping is 1-Lipschitz: the radius stands
            om, rom = b_sub(1.0, 0.0, tv, rt)
            za, rza = b_mul(om, rom, spread(wv[:, 0, 2]), spread(wr[:, 0, 2]))
            zb, rzb = b_mul(tv, rt, spread(wv[:, 1, 2]), spread(wr[:, 1, 2]))
            z, rz = b_add(za, rza, zb, rzb)
            self.stats["adaptive_depths"] += n
            zq, sure_z = certain_depth(z, rz, fmt)
            self.stats["adaptive_exact_depths"] += int((~sure_z & ok).sum())
            ok &= sure_z
            self.stats["adaptive_colors"] += n
            if st.shading == "flat":
                fc = self.tri.col[self.provoking[ks]]  # (S, 4): certified exactly per segment
                rgba, sure_c = spread(quantize_exact(fc, np.ones(fc.shape, bool))), np.ones(n, bool)
            else:
                rgba, sure_c = self._smooth_colors(om, rom, tv, rt, iv, ir, ks, spread)
            self.stats["adaptive_exact_colors"] += int((~sure_c & ok).sum())
            ok &= sure_c
        return zq, rgba, ok

    def _smooth_colors(self, om: np.ndarray, rom: np.ndarray, tv: np.ndarray, rt: np.ndarray, iv: np.ndarray,
                       ir: np.ndarray, ks: np.ndarray, spread: Any) -> tuple[np.ndarray, np.ndarray]:
        """RGBA8 of the fragments at parameter ``tv`` (radius ``rt``; ``om`` = 1 - t), perspective
        correct between the segments' end colours, channel by channel, and whether each is certain."""
        n = len(tv)
        rgba = np.empty((n, 4), np.uint8)
        sure_c = np.ones(n, bool)
        with np.errstate(all="ignore"):
            qa, rqa = b_mul(om, rom, spread(iv[:, 0]), spread(ir[:, 0]))
            qb, rqb = b_mul(tv, rt, spread(iv[:, 1]), spread(ir[:, 1]))
            den, rden = b_add(qa, rqa, qb, rqb)
            c0, c1 = self.tri.col[self.segs[ks, 0]], self.tri.col[self.segs[ks, 1]]  # (S, 4)
            # a channel equal at both ends is that value exactly (qa + qb != 0)
            same = c0 == c1
            exact_const = quantize_exact(c0, same)
            den_sure = certain_sign(den, rden)
            for ch in range(4):
                n0, rn0 = b_mul(qa, rqa, spread(c0[:, ch]), 0.0)
                n1, rn1 = b_mul(qb, rqb, spread(c1[:, ch]), 0.0)
                nn, rnn = b_add(n0, rn0, n1, rn1)
                cv, rc = b_div(nn, rnn, den, rden)
                ct = np.clip(cv, 0.0, 1.0) * 255
                sure_ch = certain_round(ct, inflate(rc * 255 + U * ct))
                out = np.rint(np.where(np.isfinite(ct), ct, 0.0)).astype(np.uint8)  # integers in [0, 255]: exact
                if same[:, ch].any():
                    const = spread(same[:, ch]) & den_sure
                    out = np.where(const, spread(exact_const[:, ch]), out)
                    sure_ch |= const
                rgba[:, ch] = out
                sure_c &= sure_ch
        return rgba, sure_c
