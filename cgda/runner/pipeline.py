"""Runs cells' steps on an engine, each distinct step once, its result kept in the cache.

A cell's steps run in :func:`~cgda.runner.steps.ordered` order, each once the steps it reads are there. A
step's key comes from the cell and the keys (and results) of its declared inputs (:class:`CellInputs` gives
it those and no others); where the cache holds the key, the step is not run. The steps' results pass between
steps in memory, as typed objects (:class:`Stored` keeps them); the cache stores and loads them at its
boundary (each step's ``store`` and ``load``). So cells that teach the same (task, seed, teach settings)
share one taught set, and cells whose selections keep the same demonstrations and features share one goal,
one execution and one verification.

:func:`run_cell` is the pipeline of one cell on a :class:`~cgda.runner.engines.SerialEngine` (``cgda run``);
a sweep runs its cells on a pool (:class:`Pipeline`).
"""

from __future__ import annotations

import heapq
import itertools
import json
import sys
import time
from collections.abc import Callable, Mapping
from concurrent.futures import FIRST_COMPLETED, Future, as_completed, wait
from contextlib import ExitStack
from dataclasses import dataclass, field
from typing import Any

from cgda.errors import BadInputLine, CGDAError
from cgda.execution.settings import Progress, no_progress
from cgda.progress import ProgressLine
from cgda.report import json_text
from cgda.runner.cache import Cache
from cgda.runner.engines import Engine, SerialEngine
from cgda.runner.steps import STEPS, Cell, Hooks, Job, Parts, Step, ordered


class Stored:
    """Step results by (step, key): as the pipeline made them, else loaded from the cache (the last 256 kept)."""

    def __init__(self, cache: Cache):
        self.cache = cache
        self._results: dict[tuple[str, str], Any] = {}

    def result(self, step: str, key: str) -> Any:
        if (step, key) not in self._results:
            self._keep(step, key, STEPS[step].load(self.cache.path(step, key)))
        return self._results[(step, key)]

    def put(self, step: str, key: str, result: Any, seconds: float) -> None:
        """Store a computed result (its files, and ``step.json``: the seconds it took) and keep it."""
        files = {**STEPS[step].store(result), "step.json": json_text({"seconds": seconds}).encode()}
        self.cache.put(step, key, files)
        self._keep(step, key, result)

    def seconds(self, step: str, key: str) -> float:
        """How long the stored result took to compute [s]."""
        return json.loads(self.cache.read(step, key, "step.json"))["seconds"]

    def _keep(self, step: str, key: str, result: Any) -> None:
        if len(self._results) > 256:
            self._results.clear()
        self._results[(step, key)] = result


class CellInputs:
    """What one step of a cell may read: the keys and results of the steps it declares as its inputs."""

    def __init__(self, step: Step, keys: Mapping[str, str], stored: Stored):
        self.step, self.keys, self.stored = step, keys, stored

    def key(self, name: str) -> str:
        return self.keys[self._declared(name)]

    def result(self, name: str) -> Any:
        return self.stored.result(name, self.keys[self._declared(name)])

    def _declared(self, name: str) -> str:
        if name not in self.step.inputs:
            raise KeyError(f"step {self.step.name!r} reads {name!r}, which is not among its inputs {self.step.inputs}")
        return name


@dataclass
class Done:
    """A cell's outcome: the keys of its steps' results (those it reached), or its error.

    ``computed`` names the steps this cell ran itself: the others were stored already, or another cell
    asked for the same result first. ``timing``: the seconds each step took for this cell [s] (near 0 where
    it was stored). ``exception``: the error itself, where it was raised in this process.
    """

    cell: Cell
    keys: dict[str, str] = field(default_factory=dict)
    computed: set[str] = field(default_factory=set)
    timing: dict[str, float] = field(default_factory=dict)
    error: str | None = None
    exception: BaseException | None = None

    def failed(self, step: str, error: BaseException | str) -> None:
        message = error if isinstance(error, str) else f"{type(error).__name__}: {error}"
        self.error = f"{step}: {message}"
        if isinstance(error, BadInputLine):
            self.error = BadInputLine(self.error)
        self.exception = None if isinstance(error, str) else error


def plan(step: Step, cell: Cell, keys: Mapping[str, str], stored: Stored, hooks: Hooks) -> tuple[str, Callable]:
    """(key, work) of ``step`` for ``cell``, given the keys of its inputs: ``work()`` gives its :class:`Job` or
    :class:`Parts` (reading its inputs' results only then)."""
    inputs = CellInputs(step, keys, stored)
    return step.key(cell, inputs), lambda: step.work(cell, inputs, hooks)


def inputs_of(step: Step, done: Done, stored: Stored) -> CellInputs:
    """The inputs of ``step`` in a finished cell (for its ``publish`` and its ``record``)."""
    return CellInputs(step, done.keys, stored)


# A job is (step, key, part): part is None for a step that is one job, else the index of its part.
JobId = tuple[str, str, int | None]


@dataclass
class _Parted:
    """A step's parts while they run: their values and seconds, in the parts' order, and when they started."""

    parts: Parts
    values: list
    seconds: list
    started: float = field(default_factory=time.monotonic)


class Pipeline:
    """Runs cells' steps on ``engine``, each distinct step once, its result kept in the cache.

    A step whose work comes as :class:`Parts` (teaching: one job per demonstration) runs its parts side by
    side, on any free worker (of ``parts_engine``, made when first needed, if given), and is stored once they
    are all done; ``progress`` is told how many are. ``hooks`` go to every step's work. ``step_done(done,
    step, cached, result)`` is called as each step of a cell is there.

    Counts, per step: ``requested`` (by cells), ``computed`` (run here), ``cached`` (found stored).
    """

    def __init__(
        self,
        cache: Cache,
        engine: Engine,
        *,
        hooks: Hooks | None = None,
        parts_engine: Callable[[], Engine] | None = None,
        progress: Progress = no_progress,
        step_done: Callable[[Done, str, bool, Any], None] | None = None,
    ):
        self.engine, self.hooks, self.progress = engine, hooks or Hooks(), progress
        self._parts_engine, self._step_done = parts_engine, step_done
        self.stored = Stored(cache)
        self.steps = ordered()
        names = [step.name for step in self.steps]
        self.requested, self.computed, self.cached = (dict.fromkeys(names, 0) for _ in range(3))
        self._running: dict[Future, tuple[JobId, Engine]] = {}
        self._jobs: dict[JobId, tuple] = {}  # -> (function, *args), while it runs
        self._parted: dict[tuple[str, str], _Parted] = {}
        self._retried: set[JobId] = set()
        self._waiting: dict[tuple[str, str], list[Callable[[str | BaseException | None], None]]] = {}
        # Jobs not yet sent, later steps first: cells then finish one by one (each record is written as its
        # cell finishes, so a killed sweep keeps them), not all together once every cell's first steps ran.
        self._queue: list[tuple[int, int, str, str, int | None]] = []
        self._order = itertools.count()
        self._engines: dict[bool, Engine] = {False: engine}

    def run(self, cells: list[Cell], finished: Callable[[Done], None]) -> None:
        """Run every cell to its end; ``finished`` is called once per cell, as each finishes."""
        with ExitStack() as stack:
            self._stack = stack
            for cell in cells:
                self._step(Done(cell), 0, finished)
            self._launch()
            while self._running:
                completed, _ = wait(list(self._running), return_when=FIRST_COMPLETED)
                for future in completed:
                    self._completed(future)
                self._launch()

    def _completed(self, future: Future) -> None:
        job, engine = self._running.pop(future)
        try:
            outcome = future.result()
        except Exception as error:  # the worker died (a crash in C, killed) and took its jobs along
            if job not in self._retried:  # an innocent bystander, maybe: once more
                self._retried.add(job)
                self._running[engine.submit(*self._jobs[job])] = job, engine
                return
            outcome = False, f"the worker stopped: {type(error).__name__}: {error}", 0.0
        del self._jobs[job]
        self._job_done(*job, *outcome)

    def _job_done(self, step: str, key: str, part: int | None, ok: bool, value: object, seconds: float) -> None:
        """Store a finished step (a one-job step, or the last of a step's parts); on an error, fail it."""
        if part is not None:
            if (step, key) not in self._parted:  # another part of this step failed already
                return
            ok, value, seconds = self._part_done(step, key, part, ok, value, seconds)
            if ok is None:
                return
        if ok:
            self.stored.put(step, key, value, seconds)
            self.computed[step] += 1
        for then in self._waiting.pop((step, key)):
            then(None if ok else value if isinstance(value, str) else str(value))  # a BadInputLine stays one

    def _part_done(self, step: str, key: str, part: int, ok: bool, value: object, seconds: float) -> tuple:
        """(ok, the step's result or error, seconds) once its last part is done; (None, ...) before."""
        parted = self._parted[(step, key)]
        if not ok:
            del self._parted[(step, key)]
            return False, parted.parts.error(part, value), seconds
        parted.values[part], parted.seconds[part] = value, seconds
        done, total = sum(s is not None for s in parted.seconds), len(parted.seconds)
        elapsed = time.monotonic() - parted.started
        where = (
            "" if self._parts_engine is None else f" ({self._engine(True).workers} {self._engine(True).name} workers)"
        )
        self.progress(
            f"{parted.parts.progress(done, total)}{where}, {elapsed:.0f} s, about "
            f"{elapsed / done * (total - done):.0f} s left",
            done == total,
        )
        if done < total:
            return None, None, None
        del self._parted[(step, key)]
        try:
            return True, parted.parts.combine(parted.values), sum(parted.seconds)
        except Exception as error:  # the parts' values do not go together: this step fails
            return False, f"{type(error).__name__}: {error}", 0.0

    def _step(self, done: Done, index: int, finished: Callable[[Done], None]) -> None:
        """Start step ``index`` of a cell; when it is stored, the next one (or ``finished``)."""
        step, start = self.steps[index], time.perf_counter()
        try:
            key, work = plan(step, done.cell, done.keys, self.stored, self.hooks)
        except Exception as error:  # a stored result this step cannot read: the cell fails, the others go on
            done.failed(step.name, error)
            finished(done)
            return

        def then(error: str | BaseException | None) -> None:
            if error is not None:
                done.failed(step.name, error)
                finished(done)
                return
            done.keys[step.name], done.timing[step.name] = key, time.perf_counter() - start
            if self._step_done is not None:
                cached = step.name not in done.computed
                self._step_done(done, step.name, cached, self.stored.result(step.name, key))
            if index + 1 < len(self.steps):
                self._step(done, index + 1, finished)
            else:
                finished(done)

        self._need(done, step.name, key, work, then)

    def _need(self, done: Done, step: str, key: str, work: Callable, then: Callable) -> None:
        """Call ``then(None)`` once (step, key) is stored (running ``work()``'s jobs if no one has), or
        ``then(error)`` if it failed."""
        self.requested[step] += 1
        if (step, key) in self._waiting:
            self._waiting[(step, key)].append(then)
            return
        if self.stored.cache.has(step, key):
            self.cached[step] += 1
            then(None)
            return
        done.computed.add(step)
        try:
            planned: Job | Parts = work()
        except Exception as error:  # an input that does not load: this step fails, the others go on
            then(error)
            return
        self._waiting[(step, key)] = [then]
        if isinstance(planned, Parts):
            count = len(planned.jobs)
            self._parted[(step, key)] = _Parted(planned, [None] * count, [None] * count)
            jobs: dict[JobId, tuple] = {(step, key, part): job for part, job in enumerate(planned.jobs)}
        else:
            jobs = {(step, key, None): (planned.function, *planned.args)}
        position = -[s.name for s in self.steps].index(step)
        for job_id, function_args in jobs.items():
            self._jobs[job_id] = function_args
            heapq.heappush(self._queue, (position, next(self._order), *job_id))

    def _engine(self, parted: bool) -> Engine:
        """The engine of a step's parts (``parts_engine``, made at first use) or of its one job."""
        if parted and self._parts_engine is not None and True not in self._engines:
            self._engines[True] = self._stack.enter_context(self._parts_engine())
        return self._engines[parted and self._parts_engine is not None]

    def _launch(self) -> None:
        """Send queued jobs, later steps first, while fewer than the engine's workers run (a part of a step
        that failed already is dropped)."""
        while self._queue:
            *_, step, key, part = self._queue[0]
            job = (step, key, part)
            if part is not None and (step, key) not in self._parted:
                heapq.heappop(self._queue)
                del self._jobs[job]
                continue
            engine = self._engine(part is not None)
            if sum(running is engine for _, running in self._running.values()) >= engine.workers:
                return
            heapq.heappop(self._queue)
            self._running[engine.submit(*self._jobs[job])] = job, engine


def run_cell(
    cell: Cell,
    cache: Cache,
    *,
    hooks: Hooks | None = None,
    progress: Progress = no_progress,
    parts_engine: Callable[[], Engine] | None = None,
    step_done: Callable[[Done, str, bool, Any], None] | None = None,
) -> tuple[Done, Stored]:
    """Run one cell's steps, in order, each only where its key is not stored yet (``cgda run``): the pipeline
    on a serial engine, an error raised as it is.

    The steps run here, but for the parts of a step with ``parts_engine`` (teaching's demonstrations, recorded
    as jobs on that engine; ``progress`` is told how many are done). ``hooks`` go to the steps' work (the
    search's progress and checkpoint).

    Returns
    -------
    done : Done
        Each step's key, the steps computed here, and the seconds each took here.
    stored : Stored
        The steps' results.
    """
    finished: list[Done] = []
    pipeline = Pipeline(
        cache, SerialEngine(), hooks=hooks, parts_engine=parts_engine, progress=progress, step_done=step_done
    )
    pipeline.run([cell], finished.append)
    (done,) = finished
    if done.exception is not None:
        raise done.exception
    if done.error is not None:
        raise _failure(done.error)
    return done, pipeline.stored


def _failure(line: str) -> Exception:
    """What a job's one-line error raises here: the bad input a worker found is this command's (exit 2); any
    other failure of a job, its failure (exit 1)."""
    return CGDAError(line) if isinstance(line, BadInputLine) else RuntimeError(line)


def run_parts(parts: Parts, engine: Engine | None, progress: bool = False) -> Any:
    """The result of a step's parts, run on ``engine`` (here, one after the other, without one), with a
    progress line of the jobs done and the time left (``cgda teach``)."""
    total = len(parts.jobs)
    values: list[object] = [None] * total
    line = ProgressLine(progress, sys.stderr)
    where = "" if engine is None else f" ({engine.workers} {engine.name} workers)"
    start = time.monotonic()
    try:
        if engine is None:
            outcomes: Any = (
                (index, (True, function(*args), 0.0)) for index, (function, *args) in enumerate(parts.jobs)
            )
        else:
            jobs = {engine.submit(*job): index for index, job in enumerate(parts.jobs)}
            outcomes = ((jobs[job], job.result()) for job in as_completed(jobs))
        for done, (index, (ok, value, _)) in enumerate(outcomes, 1):
            if not ok:
                raise _failure(parts.error(index, value))
            values[index] = value
            elapsed = time.monotonic() - start
            line.show(
                f"{parts.progress(done, total)}{where}, {elapsed:.0f} s, about "
                f"{elapsed / done * (total - done):.0f} s left",
                final=done == total,
            )
    finally:
        line.end()
    return parts.combine(values)
