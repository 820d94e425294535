"""What the benchmarks share: timing that resists the noise of a shared machine."""

from __future__ import annotations

import time
from collections.abc import Callable


def best_time(function: Callable[[], object], repeat: int, clock: Callable[[], float] = time.perf_counter) -> float:
    """The fastest of ``repeat`` runs [s] (the least disturbed by the other processes of a shared machine).

    ``clock=time.process_time`` counts this process's CPU seconds instead of wall time: for single-threaded
    work, what it would take on an idle machine, whatever the other processes do.
    """
    times = []
    for _ in range(repeat):
        start = clock()
        function()
        times.append(clock() - start)
    return min(times)
