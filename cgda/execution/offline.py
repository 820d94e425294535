"""FTE and IET: plan the whole motion in the model with CMA-ES, then hand it over to be replayed open loop.

- **Motion**: a genome is ``W`` waypoints of ``J`` joints; the trajectory starts at the environment's
  ``start`` pose and passes through the waypoints (:func:`cgda.execution.motion.waypoints_to_trajectory`).
  The initial mean is the start pose at every waypoint (the arm has not moved yet); ``sigma0`` is in units
  of each joint's range.
- **Fitness**: DTW (L1 local cost, divided by P + Q) between the features the rollout predicts (the goal's
  features, chosen by name) and the goal; lower is better.
- **Strategies** (:data:`cgda.execution.strategies.STRATEGIES`): ``"fte"`` evolves the full trajectory at once; ``"iet"`` evolves one
  waypoint at a time with the earlier best ones fixed. Stage ``i`` of ``W`` rolls out the motion through
  waypoint ``i`` and compares it with the goal's first :func:`~cgda.execution.problem.prefix_points` points;
  the last stage compares the whole motion with the whole goal.
- **Looking ahead, refining** (settings of a search of several stages; the defaults are the lab's IET): with
  ``lookahead`` L, stage ``i`` evolves its waypoints with those of the next L - 1 stages, compares the motion
  through all of them with the goal's prefix through the last, and keeps its own: a stage then sees whether the
  motion it leaves can go on (paint: a hand that meets the wall loses the brush, and a stage that ends there looks
  as good as any to a prefix that stops there). With ``refine_sigma0``, the last stage evolves every waypoint
  together, from the incremental motion (its last waypoint held) with that step, and keeps the incremental motion
  if nothing beats it: only the last stage sees the whole goal, and alone its waypoint cannot repaint what an
  earlier one missed.
- **Stopping**: a fitness target, an evaluation budget that is never exceeded (every rolled-out candidate
  counts), or CMA-ES's own convergence tests. In IET a stage also ends on its share of the budget
  (``stage_evaluations``, cumulative: what a stage leaves unused goes to the next one); the last stage has
  whatever remains.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from cgda.errors import SettingsError
from cgda.execution.environment import Environment
from cgda.execution.motion import genes_to_waypoints, waypoints_to_genes, waypoints_to_trajectory
from cgda.execution.problem import (
    checked_budget,
    checked_goal,
    checked_limits,
    checked_motion,
    checked_population,
    feature_columns,
    goal_digest,
)
from cgda.execution.result import ExecutionResult
from cgda.execution.search import Resumable, StageSearch, population_fitness
from cgda.execution.settings import Checkpointer, Progress, SearchSettings, no_progress
from cgda.execution.strategies import STRATEGIES, Stage

_CHECKPOINT_FORMAT = "cgda-execution-checkpoint-4"
# Settings that may change when a run is resumed: raising the budget continues a finished run.
_RESUMABLE_CHANGES = ("max_evaluations",)


@dataclass
class _State:
    """Everything needed to continue a search; what the checkpoint holds."""

    stage: int = 0
    search: StageSearch | None = None
    fixed: list[np.ndarray] = field(default_factory=list)  # best waypoints of finished stages, (J,) [rad]
    evaluations: int = 0
    history: list[tuple[int, float, int]] = field(default_factory=list)  # (evaluations, best, stage)

    def to_data(self) -> dict:
        """The state as a data tree (what the checkpoint holds), for :meth:`from_data`."""
        return {
            "stage": self.stage,
            "search": None if self.search is None else self.search.to_data(),
            "fixed": list(self.fixed),
            "evaluations": self.evaluations,
            "history": [list(entry) for entry in self.history],
        }

    @classmethod
    def from_data(cls, data: dict) -> _State:
        return cls(
            stage=int(data["stage"]),
            search=None if data["search"] is None else StageSearch.from_data(data["search"]),
            fixed=[np.asarray(pose, dtype=float) for pose in data["fixed"]],
            evaluations=int(data["evaluations"]),
            history=[(int(done), float(best), int(stage)) for done, best, stage in data["history"]],
        )


class _Planner:
    """One FTE or IET search over validated settings: :meth:`run` evolves, :meth:`result` completes."""

    def __init__(
        self,
        env: Environment,
        goal_values: np.ndarray,
        columns: np.ndarray,
        stages: tuple[Stage, ...],
        names: tuple[str, ...],
        settings: dict,
        limits: tuple[np.ndarray, ...],
        checkpoint: Resumable,
        progress: Progress,
    ):
        self.env, self.goal_values, self.columns, self.stages = env, goal_values, columns, stages
        self.names = names
        self.settings, self.checkpoint = settings, checkpoint
        self.lower, self.upper, self.start = limits
        self.progress = progress
        self.state = _State()

    def rollout(self, waypoints: np.ndarray) -> np.ndarray:
        """Features (n, n_steps, F) of motions through waypoints (n, w, J), counted against the budget."""
        trajectories = waypoints_to_trajectory(self.start, waypoints, self.settings["steps_per_segment"])
        features = np.asarray(self.env.rollout(trajectories), dtype=float)
        expected = trajectories.shape[:2] + (len(self.env.feature_names),)
        if features.shape != expected:
            raise ValueError(f"env.rollout returned features {features.shape}, expected {expected}")
        self.state.evaluations += waypoints.shape[0]
        return features[:, :, self.columns]

    def _refining(self, index: int) -> bool:
        """Whether stage ``index`` is the refinement of every waypoint (``refine_sigma0``'s last stage)."""
        return self.settings["refine_sigma0"] is not None and index == len(self.stages) - 1

    def _window(self, index: int) -> tuple[Stage, ...]:
        """The stages whose waypoints stage ``index`` evolves: its own and the next ``lookahead`` - 1, never the
        refinement's."""
        incremental = len(self.stages) - (1 if self.settings["refine_sigma0"] is not None else 0)
        return self.stages[index : max(index + 1, min(index + self.settings["lookahead"], incremental))]

    def _stage_search(self, index: int) -> StageSearch:
        settings, fixed = self.settings, self.state.fixed
        start = StageSearch.start
        if self._refining(index):
            # From the incremental motion, its last waypoint held where the one before it is.
            motion = np.array(fixed + [fixed[-1] if fixed else self.start] * self.stages[index].count)
            genes = waypoints_to_genes(motion, self.lower, self.upper)
            search = start(genes, settings["refine_sigma0"], settings["population"], settings["seed"], index)
            search.consider(genes[None], self._evaluate)
            return search
        # The search starts where the arm is when the stage's motion begins: the last fixed waypoint, or the start.
        here = fixed[-1] if fixed else self.start
        count = sum(stage.count for stage in self._window(index))
        return start(
            np.tile(waypoints_to_genes(here, self.lower, self.upper), count),
            settings["sigma0"],
            settings["population"],
            settings["seed"],
            index,
        )

    def _evaluate(self, genes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fitness (n,) and features (n, n_steps, F) of the current stage's genes (n, evolved waypoints * J)."""
        state, J = self.state, self.lower.shape[0]
        kept = [] if self._refining(state.stage) else state.fixed
        fixed = np.broadcast_to(np.reshape(kept, (len(kept), J)), (genes.shape[0], len(kept), J))
        features = self.rollout(np.concatenate([fixed, genes_to_waypoints(genes, self.lower, self.upper)], axis=1))
        return population_fitness(features, self.goal_values[: self._window(state.stage)[-1].goal_points]), features

    def _stop_reason(self, search: StageSearch) -> str | None:
        state, settings = self.state, self.settings
        last = state.stage == len(self.stages) - 1
        # An unfinished IET run keeps one evaluation to sense its completed motion.
        budget_left = settings["max_evaluations"] - (0 if last else 1) - state.evaluations
        if reason := search.stop_reason(settings["target_fitness"]):
            return reason
        if search.population > budget_left:
            return "budget"
        if not last and state.evaluations + search.population > (state.stage + 1) * settings["stage_evaluations"]:
            return "stage budget"
        return None

    def _line(self, best: float) -> str:
        where = f" stage {self.state.stage + 1}/{len(self.stages)}" if len(self.stages) > 1 else ""
        return (
            f"{self.settings['strategy'].upper()}{where}: {self.state.evaluations}/"
            f"{self.settings['max_evaluations']} evaluations, best {best:.4g}"
        )

    def run(self) -> str:
        """Evolve stage after stage from the current state; the reason the search stopped."""
        state = self.state
        while True:
            if state.search is None:
                state.search = self._stage_search(state.stage)
            search = state.search
            reason = self._stop_reason(search)
            if reason is None:
                search.generation(self._evaluate)
                state.history.append((state.evaluations, search.best_fitness, state.stage))
                self.checkpoint.save(state.to_data())
                self.progress(self._line(search.best_fitness), False)
                continue
            if state.stage == len(self.stages) - 1 or reason == "budget":
                self.checkpoint.save(state.to_data(), force=True)
                return reason
            state.fixed.extend(self._evolved(search))
            state.stage += 1
            state.search = None
            self.checkpoint.save(state.to_data(), force=True)

    def _evolved(self, search: StageSearch) -> list[np.ndarray]:
        """The waypoints the current stage keeps of its best, (J,) each [rad] (its own, not those it looked ahead
        to); none before its first generation."""
        if search.best_genes is None:
            return []
        return list(
            genes_to_waypoints(search.best_genes, self.lower, self.upper)[: self.stages[self.state.stage].count]
        )

    def _motion(self, search: StageSearch) -> list[np.ndarray]:
        """The waypoints of the motion so far, (J,) each [rad]: the refinement's best, or the fixed and the current
        stage's kept ones."""
        if self._refining(self.state.stage) and search.best_genes is not None:
            return list(genes_to_waypoints(search.best_genes, self.lower, self.upper))
        return list(self.state.fixed) + self._evolved(search)

    def result(self, reason: str) -> ExecutionResult:
        """The best motion; a run stopped before its last stage holds its last evolved pose to the end."""
        state, settings = self.state, self.settings
        search = state.search
        assert search is not None, "run() leaves the last stage's search in the state"
        evolved = self._motion(search)
        n_waypoints = settings["n_waypoints"]
        if len(evolved) == n_waypoints and search.best_features is not None:
            best_waypoints, best_features, best_fitness = np.array(evolved), search.best_features, search.best_fitness
        else:
            best_waypoints = np.array(evolved + [evolved[-1]] * (n_waypoints - len(evolved)))
            best_features = self.rollout(best_waypoints[None])[0]
            best_fitness = float(population_fitness(best_features[None], self.goal_values)[0])
        self.progress(self._line(best_fitness) + f", {reason}", True)
        history = np.array([entry[:2] for entry in state.history], dtype=float).reshape(-1, 2)
        return ExecutionResult(
            strategy=settings["strategy"],
            feature_names=self.names,
            best_waypoints=best_waypoints,
            best_trajectory=waypoints_to_trajectory(self.start, best_waypoints, settings["steps_per_segment"]),
            best_features=best_features,
            best_fitness=best_fitness,
            evaluations=state.evaluations,
            history=history,
            stages=np.array([entry[2] for entry in state.history], dtype=int),
            settings=dict(settings),
            stop_reason=reason,
        )


def execute(
    env: Environment,
    goal_values: np.ndarray,
    goal_feature_names: Sequence[str],
    settings: SearchSettings,
    *,
    progress: Progress = no_progress,
    checkpoint: Checkpointer | None = None,
) -> ExecutionResult:
    """Search a joint motion whose features follow the goal, with CMA-ES.

    Each generation is one ``env.rollout`` of the whole population; the motion is planned in ``env`` alone.

    Parameters
    ----------
    env : Environment
    goal_values : array, shape (K, F)
        The goal feature trajectory, at as many points as the caller wants DTW to compare (K >= 2).
    goal_feature_names : sequence of str, length F
        Its features, looked up by name among ``env.feature_names``.
    settings : SearchSettings
        The strategy (``fte``: the full trajectory at once; ``iet``: incremental, waypoint by waypoint; see the
        module's description) and the search's settings.
    progress : callable
        Told the evaluations and best fitness after every generation.
    checkpoint : Checkpointer, optional
        Keeps the search's state (after every generation, forced at every stage's end); a state it loads is
        resumed from: the settings must match those it was made with, except ``max_evaluations``, and the
        result is the one an uninterrupted run would give.

    Returns
    -------
    ExecutionResult

    Raises
    ------
    UnknownChoiceError
        For an unknown strategy or a goal feature the environment does not produce.
    SettingsError
        For settings that cannot work (a budget smaller than one generation, ...).
    InputError
        For a checkpoint that was made for another goal or other settings.
    """
    strategy = STRATEGIES.choose(settings.strategy)
    if strategy.online:
        raise SettingsError(f"strategy {settings.strategy!r} executes online, in the world: use execute_online")
    if settings.online_only():
        raise SettingsError(f"{', '.join(settings.online_only())}: for an online strategy only")
    if strategy.n_stages(settings.n_waypoints) == 1 and (several := settings.several_stages_only()):
        raise SettingsError(f"{', '.join(several)}: for a search of several stages (IET), not {settings.strategy!r}")
    goal_values, names = checked_goal(goal_values, goal_feature_names)
    checked_motion(settings.n_waypoints, settings.steps_per_segment, settings.sigma0)
    limits = checked_limits(env.joint_lower, env.joint_upper, env.start)
    columns = feature_columns(env.feature_names, names)
    stages = strategy(settings.n_waypoints, goal_values.shape[0])
    resolved = _resolved(settings, stages, checked_population(settings.population, stages[0].count * len(limits[0])))
    saved = Resumable(
        checkpoint, _CHECKPOINT_FORMAT, resolved, goal_digest(goal_values, names), resumable=_RESUMABLE_CHANGES
    )
    planner = _Planner(env, goal_values, columns, stages, names, resolved, limits, saved, progress)
    planner.state = saved.load(_State.from_data) or planner.state
    return planner.result(planner.run())


def _resolved(settings: SearchSettings, stages: tuple[Stage, ...], population: int) -> dict:
    """The settings as the search uses them (and its result and checkpoint record them): the population and
    each stage's budget resolved, after checking they fit."""
    if settings.lookahead < 1:
        raise SettingsError(f"lookahead must be >= 1 stage (1: none), not {settings.lookahead}")
    if settings.refine_sigma0 is not None and settings.refine_sigma0 <= 0:
        raise SettingsError(f"refine_sigma0 must be > 0, not {settings.refine_sigma0}")
    # Every stage has the first's population, whether it evolves as many genes or, looking ahead, more. A run of several stages
    # keeps one evaluation to sense its completed motion if it stops early.
    stage_evaluations = checked_budget(
        settings.max_evaluations,
        population,
        len(stages),
        stage_evaluations=settings.stage_evaluations,
        final_evaluations=settings.final_evaluations,
        reserve=1 if len(stages) > 1 else 0,
    )
    return {
        "strategy": settings.strategy,
        "n_waypoints": settings.n_waypoints,
        "steps_per_segment": settings.steps_per_segment,
        "population": population,
        "sigma0": settings.sigma0,
        "max_evaluations": settings.max_evaluations,
        "stage_evaluations": stage_evaluations,
        "target_fitness": settings.target_fitness,
        "seed": settings.seed,
        "lookahead": settings.lookahead,
        "refine_sigma0": settings.refine_sigma0,
        "metric": "l1",
    }
