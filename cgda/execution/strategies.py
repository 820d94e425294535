"""Strategies by name: how a search splits the motion into stages, each one CMA-ES run.

A strategy is a :class:`Strategy`: ``plan(n_waypoints, n_goal)`` gives its stages, in order; stage ``i``
evolves waypoints ``[first, first + count)`` with the earlier ones fixed and compares the motion through them
with the goal's first ``goal_points`` points. ``online`` strategies plan from what the robot senses
(:func:`cgda.execution.execute_online`); the others plan in the model (:func:`cgda.execution.execute`).

A strategy of one's own joins :data:`STRATEGIES` with ``@STRATEGIES.register(name)`` on a :class:`Strategy`
(in a plugin module) or an entry point of the group ``cgda.strategies``; its stages are checked the moment
it is registered (:func:`check_strategy`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from cgda.errors import SettingsError
from cgda.execution.problem import prefix_points
from cgda.registry import Registry


@dataclass(frozen=True)
class Stage:
    """One CMA-ES run: waypoints ``[first, first + count)`` evolve, the earlier ones are fixed."""

    first: int
    count: int
    goal_points: int  # compared with goal_values[:goal_points]


@dataclass(frozen=True)
class Strategy:
    """A way of splitting the search: ``plan(n_waypoints, n_goal)`` -> its stages; ``online``: executed in the
    sensed world, a waypoint at a time."""

    plan: Callable[[int, int], tuple[Stage, ...]]
    online: bool = False

    def __call__(self, n_waypoints: int, n_goal: int) -> tuple[Stage, ...]:
        return tuple(self.plan(n_waypoints, n_goal))

    def n_stages(self, n_waypoints: int) -> int:
        """How many stages it plans for ``n_waypoints`` waypoints (asked with the shortest goal, 2 points): a
        search of one stage (FTE) takes no setting of the stages' budgets or of IET's."""
        return len(self(n_waypoints, 2))


def stages_problem(stages: tuple[Stage, ...], n_waypoints: int, n_goal: int) -> str | None:
    """What is wrong with ``stages`` for W waypoints and a goal of K points, or None: every stage evolves at
    least one waypoint, the stages cover the waypoints in order without a gap, their goal prefixes do not
    shrink, hold at least one point, and the last one is the whole goal."""
    if not stages or not all(isinstance(stage, Stage) for stage in stages):
        return "the plan must be a non-empty tuple of Stage"
    first = 0
    for stage in stages:
        if stage.first != first or stage.count < 1:
            return f"stage {stage} does not start at waypoint {first} with at least one waypoint"
        first += stage.count
    points = [stage.goal_points for stage in stages]
    if first != n_waypoints:
        return f"the stages cover {first} waypoints, not {n_waypoints}"
    if points != sorted(points) or points[0] < 1 or points[-1] != n_goal:
        return f"goal points {points} must grow from at least 1 to {n_goal}"
    return None


def check_strategy(name: str, strategy: Strategy) -> None:
    """The contract every strategy meets, on a few sizes (cheap: no search runs)."""
    if not isinstance(strategy, Strategy):
        raise SettingsError(f"strategy {name!r} is not a cgda.execution.strategies.Strategy")
    for n_waypoints in (1, 2, 5):
        for n_goal in (2, 6, 17):
            problem = stages_problem(strategy(n_waypoints, n_goal), n_waypoints, n_goal)
            if problem is not None:
                raise SettingsError(f"strategy {name!r} for {n_waypoints} waypoints, {n_goal} goal points: {problem}")


def _fte_stages(n_waypoints: int, n_goal: int) -> tuple[Stage, ...]:
    return (Stage(0, n_waypoints, n_goal),)


def _iet_stages(n_waypoints: int, n_goal: int) -> tuple[Stage, ...]:
    return tuple(Stage(i, 1, prefix_points(i, n_waypoints, n_goal)) for i in range(n_waypoints))


STRATEGIES: Registry[Strategy] = Registry("strategy", "cgda.strategies", check=check_strategy)
STRATEGIES["fte"] = Strategy(_fte_stages)
STRATEGIES["iet"] = Strategy(_iet_stages)
# OET (cgda.execution.online) evolves IET's stages, online: each from the world as sensed after the last.
STRATEGIES["oet"] = Strategy(_iet_stages, online=True)


def is_online(strategy: str) -> bool:
    """Whether the strategy of this name executes online (an unknown name: an error listing the valid ones)."""
    return STRATEGIES.choose(strategy).online
