"""What every strategy checks and derives first: the goal, the environment's limits, the goal's prefixes."""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence

import numpy as np

from cgda.errors import SettingsError, UnknownChoiceError
from cgda.execution.search import new_optimizer


def checked_goal(goal_values: np.ndarray, goal_feature_names: Sequence[str]) -> tuple[np.ndarray, tuple[str, ...]]:
    """The goal (K >= 2, F) as floats and its F distinct feature names, or a SettingsError saying what is wrong."""
    goal_values = np.asarray(goal_values, dtype=float)
    names = tuple(goal_feature_names)
    if goal_values.ndim != 2 or goal_values.shape[0] < 2 or goal_values.shape[1] != len(names):
        raise SettingsError(f"goal_values must be (K >= 2, {len(names)} features), not {goal_values.shape}")
    if not np.all(np.isfinite(goal_values)):
        raise SettingsError("goal_values must be finite")
    if len(set(names)) != len(names):
        raise SettingsError(f"goal feature names repeat: {', '.join(names)}")
    return goal_values, names


def checked_motion(n_waypoints: int, steps_per_segment: int, sigma0: float) -> None:
    """A SettingsError for search settings that cannot work."""
    if n_waypoints < 1 or steps_per_segment < 1:
        raise SettingsError("n_waypoints and steps_per_segment must be >= 1")
    if sigma0 <= 0:
        raise SettingsError(f"sigma0 must be > 0, not {sigma0}")


def checked_limits(lower: np.ndarray, upper: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, ...]:
    """Joint limits and a pose (each (J,) [rad]) as floats, or a SettingsError if they cannot work."""
    lower, upper, start = (np.asarray(a, dtype=float) for a in (lower, upper, start))
    if lower.ndim != 1 or lower.shape != upper.shape or start.shape != lower.shape:
        raise SettingsError(
            f"joint_lower {lower.shape}, joint_upper {upper.shape} and start {start.shape} must be the same (J,)"
        )
    if not np.all(upper > lower):
        raise SettingsError("every joint needs joint_upper > joint_lower")
    if np.any(start < lower - 1e-9) or np.any(start > upper + 1e-9):
        raise SettingsError("the start pose is outside the joint limits")
    return lower, upper, start


def feature_columns(available: Sequence[str], names: Sequence[str]) -> np.ndarray:
    """Indices of ``names`` among the environment's ``available`` features; an unknown name lists the valid ones."""
    available = list(available)
    for name in names:
        if name not in available:
            raise UnknownChoiceError("feature", name, available)
    return np.array([available.index(name) for name in names], dtype=int)


def prefix_points(waypoint: int, n_waypoints: int, n_goal: int) -> int:
    """How many goal points the motion through ``waypoint`` (counted from 0) is compared with.

    The motion through waypoint i covers the fraction (i + 1) / W of the whole, so it is compared with the
    same fraction of the goal, start included: ``floor((i + 1) * (K - 1) / W + 1/2) + 1`` points. With
    K = W + 1 this is the lab's rule, "waypoint i (counted from 1) against the goal's first i + 1 points".
    """
    return math.floor((waypoint + 1) * (n_goal - 1) / n_waypoints + 0.5) + 1


def goal_digest(goal_values: np.ndarray, names: Sequence[str]) -> str:
    """A fingerprint of the goal, so that a checkpoint is never resumed against another one."""
    digest = hashlib.sha256(np.ascontiguousarray(goal_values, dtype=float).tobytes())
    digest.update(repr((goal_values.shape, tuple(names))).encode())
    return digest.hexdigest()


def checked_population(population: int | None, n_genes: int) -> int:
    """The CMA-ES population for ``n_genes`` genes: ``population``, or cma's default 4 + floor(3 ln N) for None."""
    if population is not None and population < 2:
        raise SettingsError(f"population must be >= 2, not {population}")
    return population if population is not None else new_optimizer(np.full(n_genes, 0.5), 0.3, None, 0, 0).popsize


def checked_budget(
    max_evaluations: int,
    population: int,
    n_stages: int,
    *,
    stage_evaluations: int | None = None,
    final_evaluations: int | None = None,
    reserve: int = 0,
) -> int | None:
    """Each stage's share of the budget (None for a single stage), after checking that it fits.

    The whole budget must hold a generation and ``reserve`` more evaluations, and every stage's share a
    generation. The share is ``stage_evaluations``; or, with ``final_evaluations`` kept for the last stage, an
    equal share of the rest; or by default an equal share of the whole. The one rule of the budgets: the
    configuration's schema asks it too, so that a config file fails at load as the API would fail later.
    """
    minimum = population + reserve
    if max_evaluations < minimum:
        raise SettingsError(
            f"max_evaluations: {max_evaluations} is less than {minimum}, one generation of "
            f"{population}"
            + (" and the completed motion's rollout" if reserve else "")
            + f" (valid: >= {minimum}, or a smaller population)"
        )
    if n_stages == 1:
        return None
    if final_evaluations is not None:
        if stage_evaluations is not None:
            raise SettingsError("give stage_evaluations or final_evaluations, not both")
        most = max_evaluations - (n_stages - 1) * population  # a generation for every other stage
        if not population <= final_evaluations <= most:
            raise SettingsError(
                f"final_evaluations: {final_evaluations} must leave a generation of {population} "
                f"to every waypoint (valid: from {population} to {most})"
            )
        return (max_evaluations - final_evaluations) // (n_stages - 1)
    if stage_evaluations is None:
        if max_evaluations < n_stages * population:
            raise SettingsError(
                f"max_evaluations: {max_evaluations} is less than {n_stages * population}, "
                f"{n_stages} stages of one generation of {population} (valid: >= "
                f"{n_stages * population}, or a smaller population or fewer waypoints)"
            )
        return max_evaluations // n_stages
    if stage_evaluations < population:
        raise SettingsError(
            f"stage_evaluations: {stage_evaluations} is less than one generation of {population} "
            f"(valid: >= {population})"
        )
    return stage_evaluations
