"""Engines: where the steps run. They only move work: a step's result is the same whichever engine ran it.

- ``local`` (the default): a pool of worker processes on this machine, nothing to start;
- ``ray``: Ray tasks on the cluster at ``address`` (or ``RAY_ADDRESS``; with neither, a local Ray started
  for the run and stopped after it). Ray is an optional extra: ``pip install -e ".[ray]"``.

Each engine's :meth:`~Engine.submit` gives a :class:`concurrent.futures.Future`, so the scheduler waits on
either kind alike. A job never raises across the process boundary: it returns ``(True, value, seconds)`` or
``(False, one-line error, seconds)``, because not every exception survives pickling (and a user's stage
may raise anything).
"""

from __future__ import annotations

import inspect
import multiprocessing
import os
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from threadpoolctl import threadpool_limits

from cgda.errors import BadInputLine, CGDAError, SettingsError
from cgda.plugins import load_plugins
from cgda.registry import Registry
from cgda.runner.ray_cluster import check_address, connect, import_ray, say, start_local_ray, stop_local_ray

Outcome = tuple[bool, object, float]


def run_job(plugins: Sequence[str], search: Sequence[str], function: Callable, args: tuple) -> Outcome:
    """Run ``function(*args)`` in a worker, its plugins imported first.

    Returns whether it succeeded, its value or its error as one line, and the seconds it took.
    """
    start = time.perf_counter()
    try:
        load_plugins(plugins, search)
        # A job is one CPU's worth of work: one BLAS/OpenMP thread, whichever engine and machine runs it. So
        # workers do not fight over the cores, and every engine computes with the same threads, which keeps
        # their results the same bit for bit. (Set here, not in the workers' environment: on Ray that would
        # take a runtime environment, whose new worker processes cost seconds at every sweep's start.)
        with threadpool_limits(1):
            value = function(*args)
    except CGDAError as error:
        return False, BadInputLine(error), time.perf_counter() - start
    except Exception as error:  # a crash in one job is that job's result, not the whole run's end
        return False, f"{type(error).__name__}: {error}", time.perf_counter() - start
    return True, value, time.perf_counter() - start


class Engine(ABC):
    """A pool of workers that runs jobs; every worker imports ``plugins`` (found also in ``search``).

    An engine of one's own is a subclass registered in :data:`ENGINES` under its ``name`` (``@ENGINES.register``
    in a plugin module, or an entry point of the group ``cgda.engines``); it is made as
    ``Engine(workers, plugins, search, address)`` and :meth:`check_options` is asked first.
    """

    name: str

    @classmethod
    def check_options(cls, address: str | None) -> None:
        """Raise a :class:`SettingsError` for options this engine cannot take (before any work starts): an
        engine on this machine takes no ``address``."""
        if address is not None:
            raise SettingsError("--address is for --engine ray")

    def __init__(
        self, workers: int, plugins: Sequence[str] = (), search: Sequence[str] = (), address: str | None = None
    ):
        type(self).check_options(address)
        if workers < 1:
            raise SettingsError(f"--workers must be at least 1, not {workers}")
        self.workers = workers
        self.plugins, self.search = tuple(plugins), tuple(str(s) for s in search)

    @abstractmethod
    def submit(self, function: Callable, *args: object) -> Future:
        """Start ``function(*args)`` on a worker; the future's result is an :data:`Outcome`."""

    @abstractmethod
    def close(self, abandon: bool = False) -> None:
        """Stop the workers once their jobs end, or at once with ``abandon`` (their jobs are lost)."""

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, kind: type | None, *exc_info: object) -> None:
        # Interrupted (Ctrl-C, SIGTERM) or failed: what runs is abandoned, not waited for.
        self.close(abandon=kind is not None)


class LocalEngine(Engine):
    """A process pool on this machine. Workers are spawned, not forked: a fork of a process that holds
    PyBullet, EGL or numba's threads is not safe.

    The workers die with the process that made the pool, even one killed with SIGKILL, which can clean up
    nothing (:func:`_die_with_parent`); multiprocessing's resource tracker, which the workers keep alive, then
    ends too. Nothing of a killed command stays behind.
    """

    name = "local"

    def __init__(
        self, workers: int, plugins: Sequence[str] = (), search: Sequence[str] = (), address: str | None = None
    ):
        super().__init__(workers, plugins, search, address)
        self._pool = self._new_pool()

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_die_with_parent,
            initargs=(os.getpid(),),
        )

    def submit(self, function: Callable, *args: object) -> Future:
        try:
            return self._pool.submit(run_job, self.plugins, self.search, function, args)
        except BrokenProcessPool:
            # A worker died (a crash in C code, killed): its jobs failed; the work goes on in a new pool.
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new_pool()
            return self._pool.submit(run_job, self.plugins, self.search, function, args)

    def close(self, abandon: bool = False) -> None:
        if abandon:
            # The pool has no public way to stop a running job; its worker processes are ours to end.
            for process in list(getattr(self._pool, "_processes", {}).values()):
                process.terminate()
        self._pool.shutdown(wait=not abandon, cancel_futures=True)


# How often a worker looks whether the process that made it is still there [s].
_PARENT_POLL = 0.2


def _die_with_parent(parent: int) -> None:
    """A local worker's first act: end when ``parent`` (the pid of the process that made the pool) ends.

    A daemon thread polls the worker's parent: once it is not ``parent`` (the parent died and the worker was
    handed to init or a subreaper), the worker exits at once. A thread, not Linux's ``PR_SET_PDEATHSIG``: that
    signal comes when the *thread* that spawned the worker ends, and the pool spawns its workers from whichever
    thread submits, which may end long before the pool does.
    """
    if os.getppid() != parent:  # it died while this worker started
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), name="cgda-watch-parent", daemon=True).start()


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(_PARENT_POLL)
    os._exit(1)


class RayEngine(Engine):
    """Ray tasks of one CPU each, on the cluster at ``address`` (or ``RAY_ADDRESS``) or, with neither, on a Ray
    started here for this engine alone (with ``workers`` CPUs; :func:`~cgda.runner.ray_cluster.start_local_ray`:
    token authentication, the loopback only), even when another Ray runs on the machine. A Ray already
    initialized in this process is used as it is, and left running. Which Ray is used is said on one line of
    standard error.

    A job lost with its worker or node is sent again once by the pipeline, so a cluster that loses a node
    finishes its sweep on the others. The nodes of a cluster need cgda, and the plugin modules, installed as on
    this machine.
    """

    name = "ray"

    @classmethod
    def check_options(cls, address: str | None) -> None:
        """Ray must be installed, and something must answer at the address (if there is one) within
        :data:`~cgda.runner.ray_cluster.PROBE_SECONDS`."""
        ray = import_ray()
        address = address or os.environ.get("RAY_ADDRESS")
        if address and not ray.is_initialized():
            check_address(address)

    def __init__(
        self, workers: int, plugins: Sequence[str] = (), search: Sequence[str] = (), address: str | None = None
    ):
        super().__init__(workers, plugins, search, address)
        ray = import_ray()
        address = address or os.environ.get("RAY_ADDRESS")
        self._started = not ray.is_initialized()
        self._folder: str | None = None
        if not self._started:
            say(f"Ray: the one this process runs already ({ray.get_runtime_context().gcs_address})")
        elif address:
            connect(address)
            gcs = ray.get_runtime_context().gcs_address
            say(f"Ray: the cluster at {address}" + ("" if gcs == address else f" (its GCS at {gcs})"))
        else:
            self._folder = start_local_ray(workers)
            say(
                f"Ray: a new local Ray of {workers} CPU{'' if workers == 1 else 's'} for this command alone, at "
                f"{ray.get_runtime_context().gcs_address} (loopback only, token authentication)"
            )
        self._ray = ray
        self._submitted: list = []
        # No retries by Ray: a job whose worker or node died is sent again once by the pipeline, which then
        # records the job's error (a job that crashes its worker is not run again and again).
        self._job = ray.remote(num_cpus=1, max_retries=0)(run_job)

    def submit(self, function: Callable, *args: object) -> Future:
        reference = self._job.remote(self.plugins, self.search, function, args)
        self._submitted.append(reference)
        return reference.future()

    def close(self, abandon: bool = False) -> None:
        if abandon and not self._started:  # a cluster of someone else's: stop only our tasks
            for reference in self._submitted:
                self._ray.cancel(reference, force=True)
        if self._folder is not None:
            stop_local_ray(self._folder)
        elif self._started and self._ray.is_initialized():
            self._ray.shutdown()


def _check_engine(name: str, engine: type[Engine]) -> None:
    """An engine is an :class:`Engine` subclass (not abstract) of that name."""
    if not (isinstance(engine, type) and issubclass(engine, Engine)) or inspect.isabstract(engine):
        raise SettingsError(f"engine {name!r} is not a cgda.runner.engines.Engine subclass with submit and close")
    if engine.name != name:
        raise SettingsError(f"engine {name!r} is named {engine.name!r}")


# Every engine by name: the built-in ones, those a plugin registers and the entry points of cgda.engines.
ENGINES: Registry[type[Engine]] = Registry("engine", "cgda.engines", check=_check_engine)
ENGINES["local"] = LocalEngine
ENGINES["ray"] = RayEngine


def check_engine(name: str, workers: int | None, address: str | None) -> int:
    """The number of workers (every core if None), once the options are known to work together: raised
    before any work starts (an unknown engine, Ray not installed, ``address`` without Ray, ``workers`` < 1)."""
    ENGINES.choose(name).check_options(address)
    workers = (os.cpu_count() or 1) if workers is None else workers
    if workers < 1:
        raise SettingsError(f"--workers must be at least 1, not {workers}")
    return workers


def make_engine(
    name: str, workers: int, *, plugins: Sequence[str] = (), search: Sequence[str] = (), address: str | None = None
) -> Engine:
    """The engine called ``name`` (one of :data:`ENGINES`)."""
    return ENGINES.choose(name)(workers, plugins, search, address)


class SerialEngine(Engine):
    """Runs each job here, at once, when it is submitted: no worker process, no limit on threads, and an error
    raised as it is (``cgda run``: one cell, its steps one after the other, its search's progress shown and its
    checkpoint kept by callbacks that need not cross a process)."""

    name = "serial"

    def __init__(self) -> None:
        super().__init__(1)

    def submit(self, function: Callable, *args: object) -> Future:
        start = time.perf_counter()
        value = function(*args)
        future: Future = Future()
        future.set_result((True, value, time.perf_counter() - start))
        return future

    def close(self, abandon: bool = False) -> None:
        """Nothing runs once :meth:`submit` returns."""
