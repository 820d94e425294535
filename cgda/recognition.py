"""Recognition: which known action a new demonstration shows.

The lab's recognizer (Morante et al., ICRA 2014): the DTW cost between the query's feature trajectory and
each action's generalized goal, with the Euclidean local cost over feature vectors and no length
normalization; the action of the smallest cost wins. A library of actions is a plain mapping from action
names to :class:`~cgda.generalization.GoalTrajectory`.

An action taught by several demonstrations is best compared only over the features that matter to it:
:func:`action_goal` keeps the features DMF's feature selector keeps for the action (those that vary little
from one of its demonstrations to another), so that a feature that only records where the blocks started does
not decide; ``recognize(..., per_feature=True)`` then divides each action's cost by its number of features, so
that an action compared over fewer features does not win for having fewer terms.

DTW uses only the order of the samples, never their time stamps, so neither the query's times nor the goal's
normalized times enter the cost; comparing a query of any duration to a goal on normalized time needs no
rescaling.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from cgda.demonstrations import Demonstration, DemonstrationSet
from cgda.dtw import dtw_cost
from cgda.errors import SettingsError
from cgda.generalization import GoalTrajectory, generalize


@dataclass(frozen=True)
class Recognition:
    """The outcome of :func:`recognize`.

    Attributes
    ----------
    action : str
        The name of the action with the smallest cost.
    costs : dict of str to float
        Every action's DTW cost, from the smallest up (ties keep the library's order).
    n_points : int or None
        The number of points each goal was resampled to, or None when compared as generalized.
    per_feature : bool
        Whether each cost was divided by its action's number of features.
    """

    action: str
    costs: dict[str, float]
    n_points: int | None = None
    per_feature: bool = False


def action_goal(demonstrations: DemonstrationSet, **generalization: object) -> GoalTrajectory:
    """An action's goal over the features DMF keeps for it.

    DMF's feature selector (its defaults, as ``cgda select --no-demonstration-selection``) runs over the
    action's demonstrations; the lab's generalization (:func:`cgda.generalization.generalize` with
    ``generalization``'s options) of the kept features is the goal.

    Parameters
    ----------
    demonstrations : DemonstrationSet
        At least 2 demonstrations of the action.
    """
    from cgda.selection import select_features

    if len(demonstrations) < 2:
        raise SettingsError(f"choosing an action's features needs at least 2 demonstrations, not {len(demonstrations)}")
    kept = select_features(demonstrations).kept
    return generalize(demonstrations.select_features(kept), "lab", **generalization)


def recognition_cost(query: np.ndarray, goal: np.ndarray) -> float:
    """The lab's recognition cost: accumulated DTW cost, Euclidean local cost, not length-normalized.

    Parameters
    ----------
    query : array, shape (n_steps, n_features)
    goal : array, shape (K, n_features)
    """
    return dtw_cost(query, goal, metric="euclidean", normalize=False)


def _query_values(query: Demonstration | np.ndarray, action: str, goal: GoalTrajectory) -> np.ndarray:
    """The query's columns for the goal's features, in the goal's order, shape (n_steps, n_features)."""
    if isinstance(query, Demonstration):
        missing = [name for name in goal.feature_names if name not in query.feature_names]
        if missing:
            raise SettingsError(f"action {action!r} uses feature {missing[0]!r}, which {query.name} lacks; "
                                f"its features: {', '.join(query.feature_names)}")
        return query.select_features(goal.feature_names).values
    if query.shape[1] != len(goal.feature_names):
        raise SettingsError(f"the query array has {query.shape[1]} features but action {action!r} uses "
                            f"{len(goal.feature_names)} ({', '.join(goal.feature_names)}); pass a Demonstration "
                            f"to match features by name")
    return query


def recognize(query: Demonstration | np.ndarray, library: Mapping[str, GoalTrajectory], *,
              n_points: int | None = None, per_feature: bool = False) -> Recognition:
    """The action of ``library`` whose goal is nearest to ``query`` by :func:`recognition_cost`.

    Parameters
    ----------
    query : Demonstration, or array of shape (n_steps, n_features)
        A Demonstration is matched to each goal by feature name (it must have every feature the goal uses;
        extra ones are ignored). An array's columns are taken to be each goal's features, in its order.
    library : mapping of action name to GoalTrajectory
    n_points : int, optional
        By default each goal is compared as generalized, its K points against the query's samples, as the
        lab did: with the query the longer series and no length normalization, each query sample is charged
        about once whatever K is, so goals of different K compete fairly, and no interpolation overshoot
        enters the cost. Give ``n_points`` to compare every goal resampled densely
        (:meth:`GoalTrajectory.resample`) to that many points instead, for example the query's length.
    per_feature : bool
        Divide each action's cost by the number of features its goal uses (for goals of different features,
        such as :func:`action_goal`'s).

    Returns
    -------
    Recognition
    """
    if not library:
        raise SettingsError("recognition needs a library with at least one action")
    if not isinstance(query, Demonstration):
        query = np.asarray(query, dtype=float)
        if query.ndim != 2 or query.shape[0] == 0:
            raise SettingsError(f"a query array must have shape (n_steps, n_features), not {query.shape}")
    costs = {}
    for action, goal in library.items():
        points = goal.values if n_points is None else goal.resample(n_points)
        cost = recognition_cost(_query_values(query, action, goal), points)
        costs[action] = cost / len(goal.feature_names) if per_feature else cost
    ranked = dict(sorted(costs.items(), key=lambda item: item[1]))
    return Recognition(next(iter(ranked)), ranked, n_points, per_feature)
