"""The plain O(n^2) reference: Numerical Recipes in C (2nd ed.) ks2d2s and quadct, verbatim."""

from __future__ import annotations

import numpy as np


def quadct(x, y, xx, yy):
    """Fractions of the points (xx, yy) in the four quadrants around (x, y), NR's convention."""
    na = nb = nc = nd = 0
    for k in range(len(xx)):
        if yy[k] > y:
            if xx[k] > x:
                na += 1
            else:
                nb += 1
        elif xx[k] > x:
            nd += 1
        else:
            nc += 1
    ff = 1.0 / len(xx)
    return ff * na, ff * nb, ff * nc, ff * nd


def reference_d1_d2(a, b, origins_a=None):
    """(d1, d2) by NR's double loop; ``origins_a`` limits the origins of sample 1 (timing)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    x1, y1, x2, y2 = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    d1 = 0.0
    for j in range(len(x1) if origins_a is None else origins_a):
        f = quadct(x1[j], y1[j], x1, y1)
        g = quadct(x1[j], y1[j], x2, y2)
        d1 = max(d1, *(abs(fi - gi) for fi, gi in zip(f, g)))
    d2 = 0.0
    for j in range(len(x2) if origins_a is None else 0):
        f = quadct(x2[j], y2[j], x1, y1)
        g = quadct(x2[j], y2[j], x2, y2)
        d2 = max(d2, *(abs(fi - gi) for fi, gi in zip(f, g)))
    return d1, d2


def reference_statistic(a, b):
    d1, d2 = reference_d1_d2(a, b)
    return 0.5 * (d1 + d2)


def reference_statistic_vectorised(a, b):
    """The same O(n^2) definition with numpy broadcasting (fast enough for many test cases)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)

    def maxima(origins):
        out = []
        for s in (a, b):
            right = s[None, :, 0] > origins[:, None, 0]
            above = s[None, :, 1] > origins[:, None, 1]
            n = len(s)
            quads = np.stack(
                [
                    (right & above).sum(1),
                    (~right & above).sum(1),
                    (~right & ~above).sum(1),
                    (right & ~above).sum(1),
                ],
                axis=1,
            ) * (1.0 / n)
            out.append(quads)
        return np.abs(out[0] - out[1]).max()

    return 0.5 * (maxima(a) + maxima(b))
