"""An example strategy of one's own, in one file: ``halves`` evolves the first half of the waypoints against the
goal's matching prefix, then the second half against the whole goal (between FTE's one stage and IET's one
per waypoint). Import it (``--plugin halves_strategy``) and ``[execute] strategy = "halves"`` chooses it."""

from __future__ import annotations

from cgda.execution.problem import prefix_points
from cgda.execution.strategies import STRATEGIES, Stage, Strategy


def halves(n_waypoints: int, n_goal: int) -> tuple[Stage, ...]:
    """Two stages (one where there is one waypoint): waypoints [0, W // 2), then the rest."""
    first = n_waypoints // 2
    if first == 0:
        return (Stage(0, n_waypoints, n_goal),)
    return (Stage(0, first, prefix_points(first - 1, n_waypoints, n_goal)), Stage(first, n_waypoints - first, n_goal))


STRATEGIES.register("halves")(Strategy(halves))
