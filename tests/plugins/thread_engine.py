"""An example engine of one's own, in one file: ``threads`` runs the jobs on a pool of threads of this process
(no process to start: for jobs that release the GIL, or for tests). Import it (``--plugin thread_engine``) and
``--engine threads`` chooses it."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor

from cgda.runner.engines import ENGINES, Engine, run_job


@ENGINES.register("threads")
class ThreadEngine(Engine):
    """``workers`` threads; each job is run as a worker process runs it (:func:`cgda.runner.engines.run_job`)."""

    name = "threads"

    def __init__(
        self, workers: int, plugins: Sequence[str] = (), search: Sequence[str] = (), address: str | None = None
    ):
        super().__init__(workers, plugins, search, address)
        self._pool = ThreadPoolExecutor(workers)

    def submit(self, function: Callable, *args: object) -> Future:
        return self._pool.submit(run_job, self.plugins, self.search, function, args)

    def close(self, abandon: bool = False) -> None:
        self._pool.shutdown(wait=not abandon, cancel_futures=True)
