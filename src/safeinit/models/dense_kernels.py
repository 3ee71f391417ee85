"""The dense layer's kernel shared by training and scoring: every output summed in one fixed
order, feature-major, vectorised across columns.

``docs/method.md`` ("The same bits on every machine"). :func:`accumulate_feature_major` computes
``y[o, c] = b[o] + w[o, 0] x[0, c] + w[o, 1] x[1, c] + ...`` with the additions in exactly that
order for every output ``o`` and column ``c``: the columns (rows of a batch, pairs or scenes of a
chunk) are independent, so the loop over them vectorises (AVX2, AVX-512, or none) without
reordering a sum, and numba compiles without fast-math, so no multiply-add is fused. The
online scorer (:mod:`safeinit.models.set_scoring`) calls it on its chunks, and the training
layers (:mod:`safeinit.models.fixed_order`) on tiles of their batches. No torch here.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def accumulate_feature_major(w, b, x, y, cols, relu):
    """``y[o, :cols] = (b[o] or y[o, :cols]) + sum_f w[o, f] x[f, :cols]`` in float32, then
    ``max(., 0)`` if ``relu``: the bias (when ``b`` has entries; else what ``y`` holds) and then
    the inputs added one by one in the order ``f = 0, 1, ...`` for every output, whatever the
    blocking. Blocks of four outputs x four inputs share their loads (register blocking); the
    last one to three inputs (``n_in`` not a multiple of four) take one more pass, and the ReLU
    is applied in the last pass."""
    n_out, n_in = w.shape
    zero = np.float32(0.0)
    full = n_in - n_in % 4       # inputs in blocks of four
    rem = n_in - full
    o = 0
    while o + 4 <= n_out:
        r0, r1, r2, r3 = y[o], y[o + 1], y[o + 2], y[o + 3]
        if b.shape[0] > 0:
            e0, e1, e2, e3 = b[o], b[o + 1], b[o + 2], b[o + 3]
            for c in range(cols):
                r0[c] = e0
                r1[c] = e1
                r2[c] = e2
                r3[c] = e3
        f = 0
        while f < full:
            a0, a1, a2, a3 = w[o, f], w[o, f + 1], w[o, f + 2], w[o, f + 3]
            b0, b1, b2, b3 = w[o + 1, f], w[o + 1, f + 1], w[o + 1, f + 2], w[o + 1, f + 3]
            c0, c1, c2, c3 = w[o + 2, f], w[o + 2, f + 1], w[o + 2, f + 2], w[o + 2, f + 3]
            d0, d1, d2, d3 = w[o + 3, f], w[o + 3, f + 1], w[o + 3, f + 2], w[o + 3, f + 3]
            x0, x1, x2, x3 = x[f], x[f + 1], x[f + 2], x[f + 3]
            if relu and rem == 0 and f + 4 == n_in:
                for c in range(cols):
                    v0, v1, v2, v3 = x0[c], x1[c], x2[c], x3[c]
                    t0 = r0[c] + a0 * v0 + a1 * v1 + a2 * v2 + a3 * v3
                    t1 = r1[c] + b0 * v0 + b1 * v1 + b2 * v2 + b3 * v3
                    t2 = r2[c] + c0 * v0 + c1 * v1 + c2 * v2 + c3 * v3
                    t3 = r3[c] + d0 * v0 + d1 * v1 + d2 * v2 + d3 * v3
                    r0[c] = zero if t0 < zero else t0
                    r1[c] = zero if t1 < zero else t1
                    r2[c] = zero if t2 < zero else t2
                    r3[c] = zero if t3 < zero else t3
            else:
                for c in range(cols):
                    v0, v1, v2, v3 = x0[c], x1[c], x2[c], x3[c]
                    r0[c] = r0[c] + a0 * v0 + a1 * v1 + a2 * v2 + a3 * v3
                    r1[c] = r1[c] + b0 * v0 + b1 * v1 + b2 * v2 + b3 * v3
                    r2[c] = r2[c] + c0 * v0 + c1 * v1 + c2 * v2 + c3 * v3
                    r3[c] = r3[c] + d0 * v0 + d1 * v1 + d2 * v2 + d3 * v3
            f += 4
        if rem > 0:
            # the last one to three inputs in one pass, in order, the ReLU on the way out
            a0, b0, c0, d0 = w[o, f], w[o + 1, f], w[o + 2, f], w[o + 3, f]
            x0 = x[f]
            g = f + 1 if rem > 1 else f
            h = f + 2 if rem > 2 else f
            a1, b1, c1, d1 = w[o, g], w[o + 1, g], w[o + 2, g], w[o + 3, g]
            a2, b2, c2, d2 = w[o, h], w[o + 1, h], w[o + 2, h], w[o + 3, h]
            x1, x2 = x[g], x[h]
            if rem == 1:
                for c in range(cols):
                    v0 = x0[c]
                    t0 = r0[c] + a0 * v0
                    t1 = r1[c] + b0 * v0
                    t2 = r2[c] + c0 * v0
                    t3 = r3[c] + d0 * v0
                    if relu:
                        t0 = zero if t0 < zero else t0
                        t1 = zero if t1 < zero else t1
                        t2 = zero if t2 < zero else t2
                        t3 = zero if t3 < zero else t3
                    r0[c] = t0
                    r1[c] = t1
                    r2[c] = t2
                    r3[c] = t3
            elif rem == 2:
                for c in range(cols):
                    v0, v1 = x0[c], x1[c]
                    t0 = r0[c] + a0 * v0 + a1 * v1
                    t1 = r1[c] + b0 * v0 + b1 * v1
                    t2 = r2[c] + c0 * v0 + c1 * v1
                    t3 = r3[c] + d0 * v0 + d1 * v1
                    if relu:
                        t0 = zero if t0 < zero else t0
                        t1 = zero if t1 < zero else t1
                        t2 = zero if t2 < zero else t2
                        t3 = zero if t3 < zero else t3
                    r0[c] = t0
                    r1[c] = t1
                    r2[c] = t2
                    r3[c] = t3
            else:
                for c in range(cols):
                    v0, v1, v2 = x0[c], x1[c], x2[c]
                    t0 = r0[c] + a0 * v0 + a1 * v1 + a2 * v2
                    t1 = r1[c] + b0 * v0 + b1 * v1 + b2 * v2
                    t2 = r2[c] + c0 * v0 + c1 * v1 + c2 * v2
                    t3 = r3[c] + d0 * v0 + d1 * v1 + d2 * v2
                    if relu:
                        t0 = zero if t0 < zero else t0
                        t1 = zero if t1 < zero else t1
                        t2 = zero if t2 < zero else t2
                        t3 = zero if t3 < zero else t3
                    r0[c] = t0
                    r1[c] = t1
                    r2[c] = t2
                    r3[c] = t3
        o += 4
    while o < n_out:
        row = y[o]
        if b.shape[0] > 0:
            for c in range(cols):
                row[c] = b[o]
        for f in range(n_in):
            wf = w[o, f]
            xf = x[f]
            for c in range(cols):
                row[c] += wf * xf[c]
        if relu:
            for c in range(cols):
                row[c] = zero if row[c] < zero else row[c]
        o += 1
