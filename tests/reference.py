"""A slow, obvious DTW written straight from DMF.md's definition: the yardstick for the compiled one."""

from __future__ import annotations

import numpy as np


def reference_dtw(a, b, band=None, metric="l1", normalize=True) -> float:
    """Full-matrix DTW in plain Python: a (P,) or (P, d), b (Q,) or (Q, d)."""
    a = np.asarray(a, float).reshape(len(a), -1).tolist()
    b = np.asarray(b, float).reshape(len(b), -1).tolist()
    P, Q = len(a), len(b)
    width = max(P, Q) if band is None else max(band, abs(P - Q))
    inf = float("inf")
    previous = [0.0] + [inf] * Q
    for i in range(P):
        current = [inf] * (Q + 1)
        for j in range(Q):
            if abs(i - j) > width:
                continue
            differences = [abs(x - y) for x, y in zip(a[i], b[j])]
            cost = sum(differences) if metric == "l1" else sum(d * d for d in differences) ** 0.5
            current[j + 1] = cost + min(previous[j], previous[j + 1], current[j])
        previous = current
    return previous[Q] / (P + Q) if normalize else previous[Q]
