"""execute: CMA-ES towards the goal.

Key: the goal's key, the task, the seed, ``[execute]``; for an online strategy (OET), which executes in the
sensed world itself, also that world (``[verify]``'s camera and ``[perturb]``). Files: ``execution.json``
(the result and the goal values searched against), ``motion.csv`` (time [s], joint angles [rad]) and, for
OET, its run's verification under ``online/`` (as the verify step writes one).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cgda._io import atomic_write
from cgda.demonstrations import Demonstration, demonstration_text
from cgda.execution import STRATEGIES, ExecutionResult, SearchSettings, execute, execute_online, is_online
from cgda.generalization import GoalTrajectory
from cgda.report import json_text, plot_fitness
from cgda.runner.cache import Files, folder_files, step_key
from cgda.runner.config import ExecuteSection
from cgda.runner.steps.base import SAMPLE_PERIOD, STEPS, Cell, Hooks, Inputs, Job, Parts, Published, Say
from cgda.runner.steps.camera import World, camera_files, environments, world_key, world_of
from cgda.runner.world import cell_world
from cgda.tasks import Task, get_task

# 3: OET senses online. 4: its verification says what the camera saw (seen, perceived_unknown).
# 5: paint: the hand stops 2 cm off the wall, and once it has met it the brush paints nothing more.
# 6: OET takes a feature the camera did not see from the model's prediction, not the tracker's last sighting;
#    IET keeps final_evaluations for its last stage, as OET for its last waypoint.
# 7: iron: the prediction irons the cells in the footprint of the corners in the cover (as the simulator's contacts);
#    OET re-bases the board from each wrist sample with its own frames, the cover's damping counted, and lowers it
#    where the iron does not press; feature_scales weigh OET's features too.
VERSION = 7


@dataclass(frozen=True)
class Executed:
    """An execution: its result, the goal values (K, F) searched against, the motion's CSV text and, for OET,
    its run's camera verification files (``online/``-less names)."""

    execution: ExecutionResult
    goal_values: np.ndarray
    motion: str
    online: Files = field(default_factory=dict)


def search_settings(settings: ExecuteSection, seed: int) -> SearchSettings:
    """``[execute]`` as the search takes it: OET's own keys only for an online strategy, IET's only for a search in
    the model of several stages (one experiment file serves every strategy)."""
    online = is_online(settings.strategy)
    staged = STRATEGIES.choose(settings.strategy).n_stages(settings.n_waypoints) > 1
    incremental = staged and not online
    return SearchSettings(
        strategy=settings.strategy,
        n_waypoints=settings.n_waypoints,
        steps_per_segment=settings.steps_per_segment,
        population=settings.population,
        sigma0=settings.sigma0,
        max_evaluations=settings.max_evaluations,
        target_fitness=settings.target_fitness,
        seed=seed,
        restart_after=settings.restart_after if online else None,
        # Kept for the last stage of IET's (offline) search as for OET's last waypoint; FTE has one stage.
        final_evaluations=settings.final_evaluations if staged else None,
        lookahead=settings.lookahead if incremental else 1,
        refine_sigma0=settings.refine_sigma0 if incremental else None,
    )


def execute_job(
    task: str,
    seed: int,
    goal: GoalTrajectory,
    settings: ExecuteSection,
    world: World | None,
    hooks: Hooks,
    values: dict | None = None,
) -> Executed:
    """The search towards the goal: FTE and IET in the task's kinematic environment (of its world's ``values``,
    None for the defaults), OET online in the sensed world ``world`` describes (its verification with it)."""
    kinematic = environments(task, seed, settings.robot, world=world_key(values))[0]
    goal_values = goal.values if settings.goal_points is None else goal.resample(settings.goal_points)
    search = search_settings(settings, seed)
    weights = feature_weights(settings.feature_scales, goal.feature_names)  # of the goal's features
    online: Files = {}
    if world is not None:
        sensed = world.sensed(task, seed, settings.robot)
        with sensed:
            environment = sensed.online()
            execution = execute_online(
                ScaledOnline(environment, feature_weights(settings.feature_scales, environment.feature_names))
                if settings.feature_scales
                else environment,
                goal_values * weights,
                goal.feature_names,
                search,
                progress=hooks.progress,
                checkpoint=hooks.checkpoint,
            )
            if settings.feature_scales:
                execution = unscaled(execution, weights)
            verification = environment.finish(execution.best_trajectory)
            online = camera_files(verification, execution, goal_values, sensed.perturbed, get_task(task))
    else:
        execution = execute(
            Scaled(kinematic, feature_weights(settings.feature_scales, kinematic.feature_names)),
            goal_values * weights,
            goal.feature_names,
            search,
            progress=hooks.progress,
            checkpoint=hooks.checkpoint,
        )
        execution = unscaled(execution, weights)
    times = np.arange(execution.best_trajectory.shape[0]) * SAMPLE_PERIOD
    motion = Demonstration("motion", times, execution.best_trajectory, kinematic.joint_names)
    return Executed(execution, goal_values, demonstration_text(motion, "csv"), online)


def feature_weights(scales: Mapping[str, float], names: Sequence[str]) -> np.ndarray:
    """Per feature of ``names``, one over its ``[execute] feature_scales`` (1 where it has none: a scale of a
    feature the selection discarded has nothing to weigh), shape (F,)."""
    return np.array([1.0 / scales.get(name, 1.0) for name in names])


class Scaled:
    """An environment whose features are multiplied by ``weights`` (F,): the search's fitness, an L1 DTW cost
    summed over the features, then counts each feature's difference in units of its scale (a centimetre as a
    newton, say), not of its own unit. Everything else is the environment's."""

    def __init__(self, env: Any, weights: np.ndarray):
        self.env, self.weights = env, weights
        self.feature_names = env.feature_names
        self.joint_lower, self.joint_upper, self.start = env.joint_lower, env.joint_upper, env.start

    def rollout(self, trajectories: np.ndarray) -> np.ndarray:
        """The environment's features (n, n_steps, F), weighted."""
        return np.asarray(self.env.rollout(trajectories), dtype=float) * self.weights


class ScaledOnline:
    """An online environment (:class:`cgda.execution.OnlineEnvironment`) whose features, sensed and predicted, are
    multiplied by ``weights`` (F,), as :class:`Scaled` weighs a model's for FTE and IET: OET's fitness then counts
    each feature's difference in units of its scale. The world is the environment's, driven as it drives it."""

    def __init__(self, env: Any, weights: np.ndarray):
        self.env, self.weights = env, weights
        self.feature_names = env.feature_names
        self.joint_lower, self.joint_upper = env.joint_lower, env.joint_upper
        if hasattr(env, "seen"):
            self.seen = env.seen

    def joint_positions(self) -> np.ndarray:
        return self.env.joint_positions()

    def perceive(self) -> np.ndarray:
        """The environment's latest features (F,), weighted."""
        return np.asarray(self.env.perceive(), dtype=float) * self.weights

    def drive(self, segment: np.ndarray) -> np.ndarray:
        """The environment's features sensed along ``segment`` (n, F), weighted."""
        return np.asarray(self.env.drive(segment), dtype=float) * self.weights

    def model(self) -> Scaled:
        return Scaled(self.env.model(), self.weights)

    def rebased_goal(self, goal_values: np.ndarray, goal_feature_names: Sequence[str]) -> np.ndarray:
        """The environment's re-based goal (K, F) of the weighted goal's values, weighted again (the goal as it is)
        where the environment re-bases none."""
        rebased = getattr(self.env, "rebased_goal", None)
        if rebased is None:
            return goal_values
        columns = [list(self.feature_names).index(name) for name in goal_feature_names]
        weights = self.weights[columns]
        return np.asarray(rebased(goal_values / weights, goal_feature_names), dtype=float) * weights

    def save_state(self) -> Any:
        return self.env.save_state()

    def restore_state(self, state: Any) -> None:
        self.env.restore_state(state)


def unscaled(execution: ExecutionResult, weights: np.ndarray) -> ExecutionResult:
    """A search's result on weighted features (``weights`` (F,) of the goal's features) with its features back in
    their own units (those perceived along the motion, and at each of OET's waypoints)."""
    log = tuple(
        dataclasses.replace(record, sensed_features=record.sensed_features / weights)
        for record in execution.waypoint_log
    )
    return dataclasses.replace(execution, best_features=execution.best_features / weights, waypoint_log=log)


def _key_settings(settings: ExecuteSection) -> dict:
    """``[execute]`` as the step's key holds it: without the settings that were added later and that this search
    leaves at their defaults (feature scales; IET's lookahead and refinement, which FTE and OET never use), so an
    execution's key is the one it would have without them (an FTE cell of a file that sets IET's keeps FTE's)."""
    used = search_settings(settings, seed=0)
    unused = {
        "feature_scales": not settings.feature_scales,
        "lookahead": used.lookahead == 1,
        "refine_sigma0": used.refine_sigma0 is None,
    }
    return settings.model_dump(exclude={key for key, default in unused.items() if default})


class ExecuteStep:
    name = "execute"
    version = VERSION
    inputs = ("generalize",)

    def key(self, cell: Cell, inputs: Inputs) -> str:
        world = world_of(cell) if is_online(cell.config.execute.strategy) else None
        return step_key(
            "execute",
            VERSION,
            goal=inputs.key("generalize"),
            task=cell.task,
            seed=cell.seed,
            settings=_key_settings(cell.config.execute),
            **({"world": world.describe()} if world is not None else {}),
            **({"world_values": values} if (values := cell_world(cell.config)) is not None else {}),
        )

    def work(self, cell: Cell, inputs: Inputs, hooks: Hooks) -> Job | Parts:
        world = world_of(cell) if is_online(cell.config.execute.strategy) else None
        args = (cell.task, cell.seed, inputs.result("generalize"), cell.config.execute, world, hooks)
        return Job(execute_job, (*args, cell_world(cell.config)))

    def store(self, result: Executed) -> Files:
        document = {**result.execution.to_dict(), "goal_values": result.goal_values.tolist()}
        return {
            **{f"online/{name}": content for name, content in result.online.items()},
            "execution.json": json_text(document).encode(),
            "motion.csv": result.motion.encode(),
        }

    def load(self, folder: Path) -> Executed:
        stored = json.loads((folder / "execution.json").read_text())
        goal_values = np.array(stored.pop("goal_values"))
        online = folder_files(folder / "online") if (folder / "online").is_dir() else {}
        return Executed(ExecutionResult.from_dict(stored), goal_values, (folder / "motion.csv").read_text(), online)

    def publish(self, result: Executed, where: Published) -> None:
        """``motion.csv`` and the search's fitness, ``fitness.png``."""
        execution = result.execution
        atomic_write(where.out / "motion.csv", result.motion.encode())
        atomic_write(
            where.out / "fitness.png", plot_fitness(execution.history, f"{execution.strategy.upper()} fitness")
        )

    def summary(self, cell: Cell, result: Executed, say: Say) -> None:
        """What comes next, for a motion planned in the model: its replay in the world."""
        if cell.verify == "camera" and not is_online(result.execution.strategy):
            say.line("verify: replaying the best motion in PyBullet, sensed by the head camera")

    def record(self, result: Executed, inputs: Inputs, task: Task) -> dict:
        """``execution``: the strategy, the best fitness, the evaluations spent and why the search stopped."""
        execution = result.execution
        return {
            "execution": {
                "strategy": execution.strategy,
                "best_fitness": execution.best_fitness,
                "evaluations": execution.evaluations,
                "stop_reason": execution.stop_reason,
            }
        }


STEPS.register("execute")(ExecuteStep())
