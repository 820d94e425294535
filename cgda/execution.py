"""Execution: find a joint motion whose features reproduce a goal feature trajectory, with CMA-ES.

The robot is reached only through the small :class:`Environment` protocol (``robots`` implements it with
Pinocchio kinematics for the search and with PyBullet and a camera for verification), so this module knows
nothing about any robot or simulator.

- **Motion**: a genome is ``W`` waypoints of ``J`` joints. The trajectory starts at the environment's
  ``start`` pose (at rest), passes through the waypoints at equal time intervals and ends at rest on the
  last one (:func:`waypoints_to_trajectory`). The interpolant is a monotone piecewise cubic (PCHIP), so it
  never overshoots its knots: waypoints inside the joint limits give a trajectory inside them.
- **Search space**: CMA-ES works on genes in [0, 1], each mapped linearly to its joint's [lower, upper];
  the initial mean is the start pose at every waypoint (the arm has not moved yet), ``sigma0`` is in
  those normalized units.
- **Fitness**: DTW (:func:`cgda.dtw.dtw_cost`: L1 local cost, divided by P + Q) between the features the
  rollout produces (the goal's features, chosen by name) and the goal; lower is better.
- **Strategies** (:data:`STRATEGIES`): ``"fte"`` evolves the full trajectory at once; ``"iet"`` evolves
  one waypoint at a time with the earlier best ones fixed. Stage ``i`` of ``W`` rolls out the motion through
  waypoint ``i`` (``(i + 1) * steps_per_segment + 1`` samples) and compares it with the goal's first
  ``floor((i + 1) * (K - 1) / W + 1/2) + 1`` points: the prefix covers the fraction ``(i + 1) / W`` of the
  motion, so it is compared with the same fraction of the goal, start included; the last stage compares
  the whole motion with the whole goal. With ``K = W + 1`` this is the lab's rule, "waypoint i (counted
  from 1) against the goal's first i + 1 points".
- **Stopping**: a fitness target, an evaluation budget that is never exceeded (every rolled-out candidate
  counts), or CMA-ES's own convergence tests on its step size and covariance (its tests on equal fitness
  values are off: a painted percentage is piecewise constant, and its plateaus are not convergence). In IET a stage also ends on its share of the budget
  (``stage_evaluations``, cumulative: what a stage leaves unused goes to the next one); the last stage has
  whatever remains.
- **Reproducibility**: each stage's CMA-ES draws from its own generator seeded from ``(seed, stage)``, never
  from numpy's global one, so the same seed gives the same result whatever else the process does, and a
  checkpoint (which pickles the optimizer with its generator) resumes exactly where it stopped.
"""

from __future__ import annotations

import hashlib
import math
import os
import pickle
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import cma
import numpy as np

from cgda._io import atomic_write, read_only
from cgda.dtw import dtw_cost
from cgda.errors import InputError, SettingsError, UnknownChoiceError
from cgda.progress import ProgressLine

_CHECKPOINT_FORMAT = "cgda-execution-checkpoint-1"
# Settings that may change when a run is resumed: raising the budget continues a finished run.
_RESUMABLE_CHANGES = ("max_evaluations", "progress")


@runtime_checkable
class Environment(Protocol):
    """What the executor needs from a robot and its world.

    Attributes
    ----------
    feature_names : tuple of str, length n_features
        The features :meth:`rollout` produces, in its column order.
    joint_lower, joint_upper : array, shape (J,)
        Joint limits [rad].
    start : array, shape (J,)
        The arm's current pose [rad], where every motion begins.
    """

    feature_names: tuple[str, ...]
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    start: np.ndarray

    def rollout(self, trajectories: np.ndarray) -> np.ndarray:
        """Sense what whole motions do.

        Features may depend on the path (a painted percentage accumulates), so every trajectory starts at
        ``start`` and is rolled out from a fresh world.

        Parameters
        ----------
        trajectories : array, shape (n, n_steps, J)
            Joint positions [rad].

        Returns
        -------
        array, shape (n, n_steps, n_features)
        """
        ...


# ------------------------------------------------------------------------------------------- motion


def _hermite_basis(steps_per_segment: int) -> np.ndarray:
    """Cubic Hermite basis (h00, h10, h01, h11) at the samples of one unit segment, shape (4, s).

    The samples are at u = 1/s, ..., 1: a segment's first sample is the previous segment's last one.
    """
    u = np.arange(1, steps_per_segment + 1) / steps_per_segment
    return np.stack([2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2])


def waypoints_to_trajectory(start: np.ndarray, waypoints: np.ndarray, steps_per_segment: int) -> np.ndarray:
    """Smooth joint trajectory from ``start`` through the waypoints, at rest at both ends.

    A monotone piecewise cubic (Fritsch-Carlson PCHIP) through ``start`` and the waypoints, one time unit
    per segment: at an interior knot the velocity is the harmonic mean of the neighbouring slopes (zero
    where the joint turns back), at the two ends it is zero. On each segment every joint stays between the
    segment's end values, so the trajectory stays within any box that holds ``start`` and the waypoints.

    Parameters
    ----------
    start : array, shape (J,)
        Initial pose [rad].
    waypoints : array, shape (W, J) or (n, W, J)
        Poses to pass through [rad]; a population of motions along the first axis.
    steps_per_segment : int
        Samples per segment (>= 1).

    Returns
    -------
    array, shape (n_steps, J) or (n, n_steps, J), n_steps = W * steps_per_segment + 1
        Sample 0 is ``start``, sample ``(i + 1) * steps_per_segment`` is waypoint ``i`` exactly.
    """
    if steps_per_segment < 1:
        raise SettingsError(f"steps_per_segment must be >= 1, not {steps_per_segment}")
    waypoints = np.asarray(waypoints, dtype=float)
    single = waypoints.ndim == 2
    batch = waypoints[None] if single else waypoints
    if batch.ndim != 3 or batch.shape[1] == 0:
        raise ValueError(f"waypoints must have shape (W, J) or (n, W, J) with W >= 1, not {waypoints.shape}")
    n, W, J = batch.shape
    start = np.asarray(start, dtype=float)
    if start.shape != (J,):
        raise ValueError(f"start has shape {start.shape}, the waypoints have {J} joints")
    knots = np.concatenate([np.broadcast_to(start, (n, 1, J)), batch], axis=1)  # (n, W + 1, J)
    slopes = np.diff(knots, axis=1)  # (n, W, J) [rad] per segment
    velocities = np.zeros_like(knots)
    before, after = slopes[:, :-1], slopes[:, 1:]
    same_sign = before * after > 0
    velocities[:, 1:-1] = np.where(same_sign, 2 * before * after / np.where(same_sign, before + after, 1.0), 0.0)
    h00, h10, h01, h11 = _hermite_basis(steps_per_segment)[:, None, :, None]  # each (1, s, 1)
    segments = (h00 * knots[:, :-1, None] + h10 * velocities[:, :-1, None]
                + h01 * knots[:, 1:, None] + h11 * velocities[:, 1:, None])  # (n, W, s, J)
    # Each segment is monotone between its end knots; the clip only removes rounding past them.
    segments = np.clip(segments, np.minimum(knots[:, :-1], knots[:, 1:])[:, :, None],
                       np.maximum(knots[:, :-1], knots[:, 1:])[:, :, None])
    trajectory = np.concatenate([knots[:, :1], segments.reshape(n, W * steps_per_segment, J)], axis=1)
    return trajectory[0] if single else trajectory


def genes_to_waypoints(genes: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Map normalized genes to joint waypoints.

    Parameters
    ----------
    genes : array, shape (..., W * J)
        In [0, 1]; values outside are clipped, so a waypoint is always within the limits.
    lower, upper : array, shape (J,)
        Joint limits [rad].

    Returns
    -------
    array, shape (..., W, J) [rad]
    """
    genes = np.clip(np.asarray(genes, dtype=float), 0.0, 1.0)
    J = lower.shape[0]
    unit = genes.reshape(*genes.shape[:-1], genes.shape[-1] // J, J)
    return lower + unit * (upper - lower)


# ------------------------------------------------------------------------------------------- fitness


def population_fitness(features: np.ndarray, goal_values: np.ndarray) -> np.ndarray:
    """DTW cost (L1, divided by P + Q) of each candidate's features to one goal.

    Parameters
    ----------
    features : array, shape (n, n_steps, F)
    goal_values : array, shape (K, F)

    Returns
    -------
    array, shape (n,)
    """
    return np.array([dtw_cost(candidate, goal_values, metric="l1") for candidate in features])


# ------------------------------------------------------------------------------------------- strategies


@dataclass(frozen=True)
class _Stage:
    """One CMA-ES run: waypoints ``[first, first + count)`` evolve, the earlier ones are fixed."""

    first: int
    count: int
    goal_points: int  # compared with goal_values[:goal_points]


def _fte_stages(n_waypoints: int, n_goal: int) -> tuple[_Stage, ...]:
    return (_Stage(0, n_waypoints, n_goal),)


def _iet_stages(n_waypoints: int, n_goal: int) -> tuple[_Stage, ...]:
    return tuple(_Stage(i, 1, math.floor((i + 1) * (n_goal - 1) / n_waypoints + 0.5) + 1)
                 for i in range(n_waypoints))


STRATEGIES: dict[str, Callable[[int, int], tuple[_Stage, ...]]] = {"fte": _fte_stages, "iet": _iet_stages}


# ------------------------------------------------------------------------------------------- results


@dataclass(frozen=True)
class ExecutionResult:
    """The best motion found and how the search went.

    Attributes
    ----------
    strategy : str
        ``"fte"`` or ``"iet"``.
    feature_names : tuple of str, length F
        The goal's features, the columns of ``best_features``.
    best_waypoints : array, shape (W, J)
        [rad]. For an IET run stopped before its last stage, the waypoints not evolved yet hold the last
        evolved pose.
    best_trajectory : array, shape (n_steps, J)
        [rad], n_steps = W * steps_per_segment + 1.
    best_features : array, shape (n_steps, F)
        What the environment predicted for ``best_trajectory``.
    best_fitness : float
        DTW cost of ``best_features`` to the whole goal.
    evaluations : int
        Candidates rolled out, the final completion of an unfinished IET run included.
    history : array, shape (n_generations, 2)
        After each generation: evaluations so far, and the best fitness so far of the current stage
        (in IET, a prefix of the motion against a prefix of the goal).
    stages : array of int, shape (n_generations,)
        The stage each generation belonged to (all 0 for FTE).
    settings : dict
        The keyword arguments of :func:`execute`, resolved (the population and the stage budget).
    stop_reason : str
        ``"target"``, ``"budget"`` or ``"converged: <CMA-ES criteria>"``.
    """

    strategy: str
    feature_names: tuple[str, ...]
    best_waypoints: np.ndarray
    best_trajectory: np.ndarray
    best_features: np.ndarray
    best_fitness: float
    evaluations: int
    history: np.ndarray
    stages: np.ndarray
    settings: dict
    stop_reason: str

    def __post_init__(self) -> None:
        for name in ("best_waypoints", "best_trajectory", "best_features", "history"):
            object.__setattr__(self, name, read_only(getattr(self, name)))
        object.__setattr__(self, "stages", read_only(self.stages, int))
        object.__setattr__(self, "feature_names", tuple(self.feature_names))

    def to_dict(self) -> dict:
        """Everything as JSON-ready Python values (lists, not arrays)."""
        return {
            "strategy": self.strategy,
            "feature_names": list(self.feature_names),
            "best_fitness": float(self.best_fitness),
            "evaluations": int(self.evaluations),
            "stop_reason": self.stop_reason,
            "settings": dict(self.settings),
            "best_waypoints": self.best_waypoints.tolist(),
            "best_trajectory": self.best_trajectory.tolist(),
            "best_features": self.best_features.tolist(),
            "history": self.history.tolist(),
            "stages": self.stages.tolist(),
        }


# ------------------------------------------------------------------------------------------- search state


class _Normal:
    """Standard normal draws for CMA-ES from a private generator (cma's ``randn`` option).

    It pickles with its generator's state, so a checkpointed optimizer resumes the same random stream.
    """

    def __init__(self, seed: int, stage: int):
        self.generator = np.random.default_rng(np.random.SeedSequence([seed, stage]))

    def __call__(self, *shape: int) -> np.ndarray:
        return self.generator.standard_normal(shape)


@dataclass
class _State:
    """Everything needed to continue a search; pickled into the checkpoint after every generation."""

    stage: int = 0
    optimizer: cma.CMAEvolutionStrategy | None = None
    fixed: list[np.ndarray] = field(default_factory=list)  # best waypoints of finished stages, (J,) [rad]
    evaluations: int = 0
    history: list[tuple[int, float, int]] = field(default_factory=list)  # (evaluations, best, stage)
    best_fitness: float = math.inf  # of the current stage
    best_waypoints: np.ndarray | None = None  # the current stage's evolved waypoints, (count, J) [rad]
    best_features: np.ndarray | None = None  # (n_steps of the stage, F)


def _goal_digest(goal_values: np.ndarray, names: Sequence[str]) -> str:
    digest = hashlib.sha256(np.ascontiguousarray(goal_values, dtype=float).tobytes())
    digest.update(repr((goal_values.shape, tuple(names))).encode())
    return digest.hexdigest()


def _save_checkpoint(path: Path, settings: dict, digest: str, state: _State) -> None:
    atomic_write(path, pickle.dumps({"format": _CHECKPOINT_FORMAT, "settings": settings, "goal": digest,
                                     "state": state}))


def _load_checkpoint(path: Path, settings: dict, digest: str) -> _State:
    """The saved state, after checking it belongs to this run (checkpoints are trusted local files)."""
    try:
        content = pickle.loads(path.read_bytes())
    except Exception as error:  # a truncated or foreign file fails in many ways inside pickle
        raise InputError(path, f"not a readable execution checkpoint ({type(error).__name__})") from None
    if not isinstance(content, dict) or content.get("format") != _CHECKPOINT_FORMAT:
        raise InputError(path, "not an execution checkpoint of this version")
    if content["goal"] != digest:
        raise InputError(path, "the checkpoint was made for a different goal")
    saved = content["settings"]
    changed = [f"{key}={saved.get(key)!r} (now {value!r})" for key, value in settings.items()
               if key not in _RESUMABLE_CHANGES and saved.get(key) != value]
    if changed:
        raise InputError(path, f"the checkpoint was made with other settings: {', '.join(changed)}")
    return content["state"]


# ------------------------------------------------------------------------------------------- execute


def _validate_environment(env: Environment) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lower = np.asarray(env.joint_lower, dtype=float)
    upper = np.asarray(env.joint_upper, dtype=float)
    start = np.asarray(env.start, dtype=float)
    if lower.ndim != 1 or lower.shape != upper.shape or start.shape != lower.shape:
        raise SettingsError(f"joint_lower {lower.shape}, joint_upper {upper.shape} and start {start.shape} "
                            "must be the same (J,)")
    if not np.all(upper > lower):
        raise SettingsError("every joint needs joint_upper > joint_lower")
    if np.any(start < lower - 1e-9) or np.any(start > upper + 1e-9):
        raise SettingsError("the start pose is outside the joint limits")
    return lower, upper, start


def _feature_columns(env: Environment, names: Sequence[str]) -> np.ndarray:
    available = list(env.feature_names)
    for name in names:
        if name not in available:
            raise UnknownChoiceError("feature", name, available)
    return np.array([available.index(name) for name in names], dtype=int)


def execute(
    env: Environment,
    goal_values: np.ndarray,
    goal_feature_names: Sequence[str],
    *,
    strategy: str = "fte",
    n_waypoints: int = 5,
    steps_per_segment: int = 10,
    population: int | None = None,
    sigma0: float = 0.3,  # in units of each joint's range
    max_evaluations: int = 1000,
    stage_evaluations: int | None = None,
    target_fitness: float | None = None,
    seed: int = 0,
    progress: bool = True,
    checkpoint: str | os.PathLike | None = None,
    resume: bool = False,
) -> ExecutionResult:
    """Search a joint motion whose features follow the goal, with CMA-ES.

    Each generation is one ``env.rollout`` of the whole population.

    Parameters
    ----------
    env : Environment
    goal_values : array, shape (K, F)
        The goal feature trajectory, at as many points as the caller wants DTW to compare (K >= 2).
    goal_feature_names : sequence of str, length F
        Its features, looked up by name among ``env.feature_names``.
    strategy : {"fte", "iet"}
        Full trajectory at once, or incremental waypoint by waypoint (see the module's description).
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
        IET only: stage i ends once the run has spent (i + 1) * stage_evaluations; None for
        max_evaluations // W. Must be given to resume an IET run with a different budget.
    target_fitness : float, optional
        Stop (in IET: end the stage) once the best fitness is at most this.
    seed : int
        Same seed, same settings, same environment: same result.
    progress : bool
        Show evaluations and best fitness on one line of standard error.
    checkpoint : path, optional
        Written atomically after every generation (a pickle: resume only from your own files).
    resume : bool
        Continue from ``checkpoint`` if it exists (else start afresh). The settings must match those it
        was made with, except ``max_evaluations``; the result is the one an uninterrupted run would give.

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
        For a checkpoint that is unreadable or was made for another goal or other settings.
    """
    if strategy not in STRATEGIES:
        raise UnknownChoiceError("strategy", strategy, STRATEGIES)
    goal_values = np.asarray(goal_values, dtype=float)
    names = tuple(goal_feature_names)
    if goal_values.ndim != 2 or goal_values.shape[0] < 2 or goal_values.shape[1] != len(names):
        raise SettingsError(f"goal_values must be (K >= 2, {len(names)} features), not {goal_values.shape}")
    if not np.all(np.isfinite(goal_values)):
        raise SettingsError("goal_values must be finite")
    if len(set(names)) != len(names):
        raise SettingsError(f"goal feature names repeat: {', '.join(names)}")
    if n_waypoints < 1 or steps_per_segment < 1:
        raise SettingsError("n_waypoints and steps_per_segment must be >= 1")
    if sigma0 <= 0:
        raise SettingsError(f"sigma0 must be > 0, not {sigma0}")
    if population is not None and population < 2:
        raise SettingsError(f"population must be >= 2, not {population}")
    if resume and checkpoint is None:
        raise SettingsError("resume needs a checkpoint path")
    lower, upper, start = _validate_environment(env)
    columns = _feature_columns(env, names)
    J = lower.shape[0]
    stages = STRATEGIES[strategy](n_waypoints, goal_values.shape[0])
    if len(stages) > 1 and stage_evaluations is None:
        stage_evaluations = max_evaluations // len(stages)
    if len(stages) == 1:
        stage_evaluations = None

    def new_optimizer(stage_index: int) -> cma.CMAEvolutionStrategy:
        stage = stages[stage_index]
        mean = np.tile(np.clip((start - lower) / (upper - lower), 0.0, 1.0), stage.count)
        # Budget and target are this loop's to enforce. A painted percentage is piecewise constant, and cma
        # takes its plateaus for convergence, so the tests on equal fitness values are off as well.
        options = {"bounds": [0.0, 1.0], "randn": _Normal(seed, stage_index), "seed": np.nan,
                   "maxiter": np.inf, "maxfevals": np.inf, "tolfun": 0.0, "tolfunhist": 0.0,
                   "tolflatfitness": np.inf, "verbose": -9, "verb_disp": 0, "verb_log": 0}
        if population is not None:
            options["popsize"] = population
        return cma.CMAEvolutionStrategy(mean, sigma0, options)

    # Every stage evolves as many genes as the first, so they all have its population.
    population = new_optimizer(0).popsize
    # IET needs room for its first stage and for sensing the completed motion if it stops there.
    minimum = population + (1 if len(stages) > 1 else 0)
    if max_evaluations < minimum:
        raise SettingsError(f"max_evaluations={max_evaluations} is less than {minimum}: one generation of "
                            f"{population}" + (" and the completed motion's rollout" if minimum > population else ""))
    if stage_evaluations is not None and stage_evaluations < population:
        raise SettingsError(f"stage_evaluations={stage_evaluations} is less than one generation ({population})")
    settings = {"strategy": strategy, "n_waypoints": n_waypoints, "steps_per_segment": steps_per_segment,
                "population": population, "sigma0": sigma0, "max_evaluations": max_evaluations,
                "stage_evaluations": stage_evaluations, "target_fitness": target_fitness, "seed": seed,
                "metric": "l1"}
    digest = _goal_digest(goal_values, names)
    checkpoint = None if checkpoint is None else Path(checkpoint)
    if resume and checkpoint.exists():
        state = _load_checkpoint(checkpoint, settings, digest)
    else:
        state = _State()
    display = ProgressLine(progress, sys.stderr)

    def rollout(waypoints: np.ndarray) -> np.ndarray:
        """Features (n, n_steps, F) of motions through waypoints (n, w, J), counted against the budget."""
        trajectories = waypoints_to_trajectory(start, waypoints, steps_per_segment)
        features = np.asarray(env.rollout(trajectories), dtype=float)
        expected = trajectories.shape[:2] + (len(env.feature_names),)
        if features.shape != expected:
            raise ValueError(f"env.rollout returned features {features.shape}, expected {expected}")
        state.evaluations += waypoints.shape[0]
        return features[:, :, columns]

    def line(best: float) -> str:
        where = f" stage {state.stage + 1}/{len(stages)}" if len(stages) > 1 else ""
        return f"{strategy.upper()}{where}: {state.evaluations}/{max_evaluations} evaluations, best {best:.4g}"

    while True:
        stage = stages[state.stage]
        last = state.stage == len(stages) - 1
        if state.optimizer is None:
            state.optimizer = new_optimizer(state.stage)
        optimizer = state.optimizer
        # An unfinished IET run keeps one evaluation to sense its completed motion.
        budget_left = max_evaluations - (0 if last else 1) - state.evaluations
        reason = None
        if target_fitness is not None and state.best_fitness <= target_fitness:
            reason = "target"
        elif optimizer.countiter and (criteria := optimizer.stop()):
            reason = "converged: " + ", ".join(sorted(criteria))
        elif optimizer.popsize > budget_left:
            reason = "budget"
        elif not last and state.evaluations + optimizer.popsize > (state.stage + 1) * stage_evaluations:
            reason = "stage budget"
        if reason is None:
            genes = np.asarray(optimizer.ask())
            fixed = np.broadcast_to(np.reshape(state.fixed, (len(state.fixed), J)),
                                    (genes.shape[0], len(state.fixed), J))
            waypoints = np.concatenate([fixed, genes_to_waypoints(genes, lower, upper)], axis=1)
            features = rollout(waypoints)
            fitness = population_fitness(features, goal_values[:stage.goal_points])
            optimizer.tell(list(genes), fitness.tolist())
            best = int(np.argmin(fitness))
            if fitness[best] < state.best_fitness:
                state.best_fitness = float(fitness[best])
                state.best_waypoints = waypoints[best, stage.first:]
                state.best_features = features[best]
            state.history.append((state.evaluations, state.best_fitness, state.stage))
            if checkpoint is not None:
                _save_checkpoint(checkpoint, settings, digest, state)
            display.show(line(state.best_fitness))
            continue
        if last or reason == "budget":
            break
        state.fixed.extend(state.best_waypoints)
        state.stage += 1
        state.optimizer = None
        state.best_fitness, state.best_waypoints, state.best_features = math.inf, None, None

    evolved = list(state.fixed) + ([] if state.best_waypoints is None else list(state.best_waypoints))
    if len(evolved) == n_waypoints:
        best_waypoints, best_features, best_fitness = np.array(evolved), state.best_features, state.best_fitness
    else:
        # Stopped before the last stage: hold the last evolved pose to the end, and sense that motion.
        best_waypoints = np.array(evolved + [evolved[-1]] * (n_waypoints - len(evolved)))
        best_features = rollout(best_waypoints[None])[0]
        best_fitness = float(population_fitness(best_features[None], goal_values)[0])
    display.show(line(best_fitness) + f", {reason}", final=True)
    history = np.array([entry[:2] for entry in state.history], dtype=float).reshape(-1, 2)
    return ExecutionResult(
        strategy=strategy,
        feature_names=names,
        best_waypoints=best_waypoints,
        best_trajectory=waypoints_to_trajectory(start, best_waypoints, steps_per_segment),
        best_features=best_features,
        best_fitness=best_fitness,
        evaluations=state.evaluations,
        history=history,
        stages=np.array([entry[2] for entry in state.history], dtype=int),
        settings=settings,
        stop_reason=reason,
    )
