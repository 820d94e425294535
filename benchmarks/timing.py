"""What the benchmarks share: timing that resists the noise of a shared machine."""

from __future__ import annotations

import time
from collections.abc import Callable


def best_time(function: Callable[[], object], repeat: int) -> float:
    """The fastest of ``repeat`` runs [s] (the least disturbed by the other processes of a shared machine)."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)
