"""OET: execute online, sensing as the robot goes, and adapt when the world changes under it.

After Fernandez-Fernandez et al., "Robot imitation through vision, kinesthetic and force features with online
adaptation to changing environments" (IROS 2018; xgnitive's ``cgdaExecutionOET``). FTE and IET plan the whole
motion in the model and replay it open loop; OET plans one waypoint at a time from what the robot senses:

for waypoint i = 1 .. W
    1. sense: the arm's joints (:meth:`~cgda.execution.environment.OnlineEnvironment.joint_positions`) and the
       model started from the world as perceived now (:meth:`~cgda.execution.environment.OnlineEnvironment.model`);
    2. plan: CMA-ES evolves waypoint i in that model. A candidate's segment runs from the sensed joints to it,
       at rest at both ends (the next waypoint is not known yet); its fitness is the DTW between the goal's
       first :func:`~cgda.execution.problem.prefix_points` points (IET's prefix rule) and the features
       perceived so far followed by the segment's predicted features;
    3. act: the best segment is driven in the world, sensed at every sample. A feature the robot did not see at
       a sample (the environment's optional ``seen``) is not a measurement: the features kept for it are the
       model's prediction of that sample (the driven segment's), not the tracker's stale value, and the
       waypoint's record counts them (``unseen``).

One addition to the issue's fitness, for the last waypoint only: there the motion ends, the robot lets go, and
the world stays as the segment leaves it, as the demonstrations' ends are rests. So its candidates' last
predicted sample is held for ``final_rest`` more samples (one segment's worth by default) against the goal's last
point held as long. Without it, the DTW weighs the place where the segment ends as one cell of some fifty: a
landing 2 cm beside the red block cost the fitness less than 1 % (seed 3 of the perturbed block experiment
landed 19 mm off; with it, 4 mm). ``final_rest=0`` is the plain fitness.

The budget is shared across waypoints as in IET (``stage_evaluations``, cumulative); the last waypoint has
whatever remains, and ``final_evaluations`` keeps that many for it, the others sharing the rest. Only the last
waypoint's search can make up for what the ones before left undone, and that may take many candidates: where no
candidate changes the perceived features (no candidate paints another square) they all tie, and after a
perturbation the DTW to the goal seldom comes back under the fitness target, so every waypoint spends its whole
share. With 3 squares wiped, the last waypoint's 70 evaluations often missed the last square left (issue 9).

A checkpoint is written after every waypoint, with the world's state
(:meth:`~cgda.execution.environment.OnlineEnvironment.save_state`); resuming puts the world back and goes on with
the next waypoint, to the uninterrupted run's result.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from cgda.dtw import dtw_costs_to
from cgda.errors import SettingsError
from cgda.execution.environment import OnlineEnvironment
from cgda.execution.motion import genes_to_waypoints, waypoints_to_genes, waypoints_to_trajectory
from cgda.execution.problem import (
    checked_budget,
    checked_goal,
    checked_limits,
    checked_motion,
    checked_population,
    feature_columns,
    goal_digest,
    prefix_points,
)
from cgda.execution.result import ExecutionResult, WaypointRecord
from cgda.execution.search import Resumable, StageSearch
from cgda.execution.settings import Checkpointer, Progress, SearchSettings, no_progress

_CHECKPOINT_FORMAT = "cgda-online-execution-checkpoint-3"
_RESUMABLE_CHANGES = ("max_evaluations",)


@dataclass
class _State:
    """The run between two waypoints: what the checkpoint holds, the world's state with it."""

    waypoint: int = 0  # the next one to plan
    evaluations: int = 0
    trajectory: list[np.ndarray] = field(default_factory=list)  # joints commanded, (J,) each [rad]
    perceived: list[np.ndarray] = field(default_factory=list)  # goal features sensed, (F,) each
    history: list[tuple[int, float, int]] = field(default_factory=list)  # (evaluations, best, waypoint)
    log: list[WaypointRecord] = field(default_factory=list)
    world: object = None  # env.save_state() after the last waypoint driven

    def to_data(self) -> dict:
        """The state as a data tree (what the checkpoint holds), for :meth:`from_data`."""
        return {
            "waypoint": self.waypoint,
            "evaluations": self.evaluations,
            "trajectory": list(self.trajectory),
            "perceived": list(self.perceived),
            "history": [list(entry) for entry in self.history],
            "log": [dataclasses.asdict(record) for record in self.log],
            "world": self.world,
        }

    @classmethod
    def from_data(cls, data: dict) -> _State:
        return cls(
            waypoint=int(data["waypoint"]),
            evaluations=int(data["evaluations"]),
            trajectory=[np.asarray(joints, dtype=float) for joints in data["trajectory"]],
            perceived=[np.asarray(features, dtype=float) for features in data["perceived"]],
            history=[(int(done), float(best), int(waypoint)) for done, best, waypoint in data["history"]],
            log=[_record(entry) for entry in data["log"]],
            world=data["world"],
        )


def _record(data: dict) -> WaypointRecord:
    """A :class:`WaypointRecord` from its fields' data."""
    return WaypointRecord(
        np.asarray(data["sensed_joints"], dtype=float),
        np.asarray(data["sensed_features"], dtype=float),
        np.asarray(data["waypoint"], dtype=float),
        int(data["evaluations"]),
        float(data["fitness"]),
        float(data["perceived_fitness"]),
        int(data["goal_points"]),
        str(data["stop_reason"]),
        int(data["unseen"]),
    )


class _OnlineRun:
    """One OET execution over validated settings; :meth:`run` drives waypoint after waypoint."""

    def __init__(
        self,
        env: OnlineEnvironment,
        goal_values: np.ndarray,
        names: tuple[str, ...],
        columns: np.ndarray,
        settings: dict,
        checkpoint: Resumable,
        progress: Progress,
    ):
        self.env, self.goal_values, self.names, self.columns = env, goal_values, names, columns
        self.settings, self.checkpoint = settings, checkpoint
        self.lower, self.upper = (np.asarray(a, dtype=float) for a in (env.joint_lower, env.joint_upper))
        self.progress = progress
        self.state = _State()

    def _sense(self, expected: int) -> np.ndarray:
        features = np.asarray(self.env.perceive(), dtype=float)
        if features.shape != (expected,):
            raise ValueError(f"env.perceive returned features {features.shape}, expected ({expected},)")
        return features[self.columns]

    def _goal(self) -> np.ndarray:
        """The goal (K, F) as it reads in the world perceived now (the environment's ``rebased_goal``, if any)."""
        rebased = getattr(self.env, "rebased_goal", None)
        if rebased is None:
            return self.goal_values
        goal = np.asarray(rebased(self.goal_values, self.names), dtype=float)
        if goal.shape != self.goal_values.shape or not np.all(np.isfinite(goal)):
            raise ValueError(f"env.rebased_goal returned {goal.shape}, expected finite {self.goal_values.shape}")
        return goal

    def _line(self, best: float) -> str:
        s = self.settings
        return (
            f"OET waypoint {self.state.waypoint + 1}/{s['n_waypoints']}: {self.state.evaluations}/"
            f"{s['max_evaluations']} evaluations, best {best:.4g}"
        )

    def _plan(self, joints: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, StageSearch, str, np.ndarray]:
        """Evolve the next waypoint (J,) [rad] from ``joints`` in the model of the world as sensed now, towards
        ``goal`` (the goal's prefix for this waypoint, (P, F)); with its segment's predicted features (S, F)."""
        state, s = self.state, self.settings
        model = self.env.model()
        steps = s["steps_per_segment"]
        perceived = np.array(state.perceived)  # (P, F)
        expected = (steps + 1, len(model.feature_names))
        model_columns = feature_columns(model.feature_names, self.names)

        last = state.waypoint == s["n_waypoints"] - 1
        rest = s["final_rest"] if last else 0  # samples the end is held for (the module's description)
        target = np.concatenate([goal, np.repeat(goal[-1:], rest, axis=0)])

        def evaluate(genes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            segments = waypoints_to_trajectory(joints, genes_to_waypoints(genes, self.lower, self.upper), steps)
            predicted = np.asarray(model.rollout(segments), dtype=float)
            if predicted.shape[1:] != expected:
                raise ValueError(
                    f"the model's rollout returned features {predicted.shape[1:]} per motion, expected {expected}"
                )
            state.evaluations += genes.shape[0]
            # What was perceived so far, then what the candidate would make the robot perceive next.
            segment = predicted[:, 1:, model_columns]
            series = np.concatenate(
                [
                    np.broadcast_to(perceived, (genes.shape[0],) + perceived.shape),
                    segment,
                    np.repeat(segment[:, -1:], rest, axis=1),
                ],
                axis=1,
            )
            return dtw_costs_to(series, target, metric="l1"), segment

        mean = waypoints_to_genes(joints, self.lower, self.upper)
        search = StageSearch.start(mean, s["sigma0"], s["population"], s["seed"], state.waypoint)
        while True:
            reason = search.stop_reason(s["target_fitness"])
            if reason is None and search.population > s["max_evaluations"] - state.evaluations:
                reason = "budget"
            if (
                reason is None
                and not last
                and state.evaluations + search.population > (state.waypoint + 1) * s["stage_evaluations"]
            ):
                reason = "stage budget"
            if reason is not None:
                break
            if s["restart_after"] is not None and search.stalled >= s["restart_after"]:
                # Stuck (on a plateau, say, where no candidate paints another square): afresh from a point drawn
                # evenly over the box, as the squares left may lie in any corner of it.
                search.restart(s["sigma0"], s["seed"], state.waypoint)
            search.generation(evaluate)
            state.history.append((state.evaluations, search.best_fitness, state.waypoint))
            self.progress(self._line(search.best_fitness), False)
        # With no generation (a budget spent before this waypoint), the arm holds its pose.
        waypoint = (
            joints if search.best_genes is None else genes_to_waypoints(search.best_genes, self.lower, self.upper)[0]
        )
        # The driven segment's prediction (a rollout of the plan, not a candidate: not counted in the budget), for
        # the samples the robot will not see.
        planned = waypoints_to_trajectory(joints, waypoint[None], steps)
        predicted = np.asarray(model.rollout(planned[None]), dtype=float)[0, 1:][:, model_columns]
        return waypoint, search, reason, predicted

    def _drive(self, joints: np.ndarray, waypoint: np.ndarray, expected: int, predicted: np.ndarray) -> int:
        """Drive the segment from ``joints`` to ``waypoint`` and keep what was sensed along it: where a feature was
        not seen, ``predicted`` (S, F) instead; the number of such features."""
        segment = waypoints_to_trajectory(joints, waypoint[None], self.settings["steps_per_segment"])[1:]
        sensed = np.asarray(self.env.drive(segment), dtype=float)
        if sensed.shape != (segment.shape[0], expected):
            raise ValueError(f"env.drive returned features {sensed.shape}, expected {(segment.shape[0], expected)}")
        features = sensed[:, self.columns]
        unseen = 0
        if hasattr(self.env, "seen"):
            seen = np.asarray(self.env.seen(segment.shape[0]), dtype=bool)
            if seen.shape != sensed.shape:
                raise ValueError(f"env.seen returned {seen.shape}, expected {sensed.shape}")
            features = np.where(seen[:, self.columns], features, predicted)
            unseen = int(np.count_nonzero(~seen[:, self.columns]))
        self.state.trajectory.extend(segment)
        self.state.perceived.extend(features)
        return unseen

    def run(self) -> ExecutionResult:
        state, s = self.state, self.settings
        n_features = len(self.env.feature_names)
        if state.world is not None:
            self.env.restore_state(state.world)
        while state.waypoint < s["n_waypoints"]:
            joints = np.asarray(self.env.joint_positions(), dtype=float)
            if not state.perceived:
                state.trajectory.append(joints)
                state.perceived.append(self._sense(n_features))
            sensed = state.perceived[-1]
            goal_points = prefix_points(state.waypoint, s["n_waypoints"], self.goal_values.shape[0])
            goal = self._goal()[:goal_points]
            spent = state.evaluations
            waypoint, search, reason, predicted = self._plan(joints, goal)
            unseen = self._drive(joints, waypoint, n_features, predicted)
            perceived_fitness = float(dtw_costs_to(np.array(state.perceived)[None], goal)[0])
            state.log.append(
                WaypointRecord(
                    joints,
                    sensed,
                    waypoint,
                    state.evaluations - spent,
                    search.best_fitness,
                    perceived_fitness,
                    goal_points,
                    reason,
                    unseen,
                )
            )
            state.waypoint += 1
            state.world = self.env.save_state()
            self.checkpoint.save(state.to_data(), force=True)
        return self._result()

    def _result(self) -> ExecutionResult:
        state = self.state
        perceived = np.array(state.perceived)
        fitness = float(dtw_costs_to(perceived[None], self.goal_values)[0])
        self.progress(
            f"OET: {state.evaluations}/{self.settings['max_evaluations']} evaluations, perceived {fitness:.4g}", True
        )
        return ExecutionResult(
            strategy="oet",
            feature_names=self.names,
            best_waypoints=np.array([record.waypoint for record in state.log]),
            best_trajectory=np.array(state.trajectory),
            best_features=perceived,
            best_fitness=fitness,
            evaluations=state.evaluations,
            history=np.array([entry[:2] for entry in state.history], dtype=float).reshape(-1, 2),
            stages=np.array([entry[2] for entry in state.history], dtype=int),
            settings=dict(self.settings),
            stop_reason=state.log[-1].stop_reason,
            waypoint_log=tuple(state.log),
        )


def execute_online(
    env: OnlineEnvironment,
    goal_values: np.ndarray,
    goal_feature_names: Sequence[str],
    settings: SearchSettings,
    *,
    progress: Progress = no_progress,
    checkpoint: Checkpointer | None = None,
) -> ExecutionResult:
    """Execute online (OET): plan each waypoint from what is sensed, drive it, sense, and go on.

    The arguments are those of :func:`cgda.execution.execute` (``settings.strategy`` aside: this is OET);
    ``env`` is the world itself (an :class:`~cgda.execution.environment.OnlineEnvironment`), which the motion
    changes as it is driven. Of the settings, ``final_rest``, ``restart_after`` and ``final_evaluations`` are
    OET's own (:class:`~cgda.execution.settings.SearchSettings`; the module's description). The checkpoint
    is saved after every waypoint, with the world's state.

    Returns
    -------
    ExecutionResult
        ``strategy="oet"``; ``best_trajectory`` is what was driven, ``best_features`` what was perceived
        along it, ``best_fitness`` their DTW to the whole goal, ``waypoint_log`` one record per waypoint.

    Raises
    ------
    UnknownChoiceError, SettingsError, InputError
        As :func:`cgda.execution.execute`.
    """
    goal_values, names = checked_goal(goal_values, goal_feature_names)
    checked_motion(settings.n_waypoints, settings.steps_per_segment, settings.sigma0)
    lower, _, _ = checked_limits(env.joint_lower, env.joint_upper, env.joint_positions())
    columns = feature_columns(env.feature_names, names)
    resolved = _resolved(settings, checked_population(settings.population, lower.shape[0]))
    saved = Resumable(
        checkpoint, _CHECKPOINT_FORMAT, resolved, goal_digest(goal_values, names), resumable=_RESUMABLE_CHANGES
    )
    run = _OnlineRun(env, goal_values, names, columns, resolved, saved, progress)
    run.state = saved.load(_State.from_data) or run.state
    return run.run()


def _resolved(settings: SearchSettings, population: int) -> dict:
    """OET's settings as it uses them (and its result and checkpoint record them), after checking they fit."""
    if settings.model_only():
        raise SettingsError(f"{', '.join(settings.model_only())}: for a search in the model (IET), not online")
    if settings.restart_after is not None and settings.restart_after < 1:
        raise SettingsError(f"restart_after must be >= 1 generation, not {settings.restart_after}")
    stage_evaluations = checked_budget(
        settings.max_evaluations,
        population,
        settings.n_waypoints,
        stage_evaluations=settings.stage_evaluations,
        final_evaluations=settings.final_evaluations,
    )
    final_rest = settings.steps_per_segment if settings.final_rest is None else settings.final_rest
    if final_rest < 0:
        raise SettingsError(f"final_rest must be >= 0, not {final_rest}")
    return {
        "strategy": "oet",
        "n_waypoints": settings.n_waypoints,
        "steps_per_segment": settings.steps_per_segment,
        "population": population,
        "sigma0": settings.sigma0,
        "max_evaluations": settings.max_evaluations,
        "stage_evaluations": stage_evaluations,
        "target_fitness": settings.target_fitness,
        "restart_after": settings.restart_after,
        "final_evaluations": settings.final_evaluations,
        "seed": settings.seed,
        "metric": "l1",
        "final_rest": final_rest,
    }
