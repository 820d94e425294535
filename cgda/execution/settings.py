"""What a search is asked to do (:class:`SearchSettings`), and the callbacks its caller hands it.

The execution reads and writes no file and prints nothing: progress is a callback (:data:`Progress`), and the
state a run resumes from is kept by the caller's :class:`Checkpointer` (the runner's writes it to a file).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Protocol

# Told a line of progress and whether it is the run's last (the evaluations so far, the best fitness).
Progress = Callable[[str, bool], None]


def no_progress(text: str, final: bool) -> None:
    """A :data:`Progress` that shows nothing."""


class Checkpointer(Protocol):
    """Where a search keeps the state it resumes from: the caller's (the execution never touches a file).

    ``where`` names it in errors; ``save(content, force)`` is called after every generation (``force``: at a
    stage's or waypoint's end, the caller may skip the others); ``load()`` gives the content last saved, or
    None to start afresh.
    """

    where: str

    def save(self, content: dict, force: bool) -> None: ...

    def load(self) -> dict | None: ...


@dataclass(frozen=True)
class SearchSettings:
    """The settings of one search (:func:`cgda.execution.execute`, :func:`cgda.execution.execute_online`).

    Attributes
    ----------
    strategy : str
        A name of :data:`cgda.execution.strategies.STRATEGIES` (``execute_online`` runs OET whatever it says).
    n_waypoints : int
        W, waypoints after the start pose.
    steps_per_segment : int
        Samples between consecutive waypoints.
    population : int, optional
        CMA-ES population; None for cma's default, 4 + floor(3 ln N) with N evolved genes.
    sigma0 : float
        Initial step size, in units of each joint's range.
    max_evaluations : int
        Budget: rolled-out candidates, never exceeded (a generation that would not fit is not started).
    stage_evaluations : int, optional
        Stage i ends once the run has spent (i + 1) * stage_evaluations; None for max_evaluations // W (or,
        online, the share ``final_evaluations`` leaves). Must be given to resume with a different budget.
    target_fitness : float, optional
        Stop (in a stage of several: end the stage) once the best fitness is at most this.
    seed : int
        Same seed, same settings, same environment: same result.
    restart_after : int, optional
        Online only: a waypoint's search that has not improved for this many generations restarts from a
        point drawn evenly over the box; None: never.
    final_evaluations : int, optional
        Evaluations kept for the last stage (IET) or waypoint (OET), the others sharing the rest: only the last
        one sees the whole goal and can make up for what the ones before left undone. Not for a search of one
        stage (FTE).
    final_rest : int, optional
        Online only: samples the last waypoint's end is held for against the goal's end; None:
        ``steps_per_segment``, 0: none.
    lookahead : int
        A search of several stages in the model (IET): each stage evolves its waypoints with those of the next
        ``lookahead`` - 1 stages, against the goal through the last of them, and keeps its own; 1: the lab's IET.
    refine_sigma0 : float, optional
        A search of several stages in the model (IET): the last stage evolves every waypoint together from the
        incremental motion, with this step (in units of each joint's range); None: the lab's IET, the last
        waypoint alone.
    """

    strategy: str = "fte"
    n_waypoints: int = 5
    steps_per_segment: int = 10
    population: int | None = None
    sigma0: float = 0.3
    max_evaluations: int = 1000
    stage_evaluations: int | None = None
    target_fitness: float | None = None
    seed: int = 0
    restart_after: int | None = None
    final_evaluations: int | None = None
    final_rest: int | None = None
    lookahead: int = 1
    refine_sigma0: float | None = None

    def online_only(self) -> list[str]:
        """The online-only settings given (not None)."""
        given = asdict(self)
        return [key for key in ("restart_after", "final_rest") if given[key] is not None]

    def model_only(self) -> list[str]:
        """The settings given that only a search in the model of several stages (IET) takes (not the lab's)."""
        return [
            key for key, given in (("lookahead", self.lookahead != 1), ("refine_sigma0", self.refine_sigma0)) if given
        ]

    def several_stages_only(self) -> list[str]:
        """The settings given that only a search of several stages takes (not their defaults)."""
        return (["final_evaluations"] if self.final_evaluations is not None else []) + self.model_only()
