"""Recognition: which known action a new demonstration shows.

The lab's recognizer (Morante et al., ICRA 2014): the DTW cost between the query's feature trajectory and
each action's generalized goal, with the Euclidean local cost over feature vectors and no length
normalization; the action of the smallest cost wins. A library of actions is a plain mapping from action
names to :class:`~cgda.generalization.GoalTrajectory`.

Actions taught by several demonstrations are best compared only over the features that matter to them:
:func:`dmf_library` keeps the features DMF's feature selector keeps for every action (those that vary little
from one of its demonstrations to another), so that a feature that only records where the blocks started does
not decide.

DTW uses only the order of the samples, never their time stamps, so neither the query's times nor the goal's
normalized times enter the cost; comparing a query of any duration to a goal on normalized time needs no
rescaling.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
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
    """

    action: str
    costs: dict[str, float]
    n_points: int | None = None


def dmf_library(
    actions: Mapping[str, DemonstrationSet],
    goals: Mapping[str, GoalTrajectory] | None = None,
    *,
    normalization: str | Sequence[str] = "standardize",
    limits: Mapping[str, Sequence[float]] | None = None,
    **generalization: object,
) -> dict[str, GoalTrajectory]:
    """A library compared over the features DMF keeps for every action.

    DMF's feature selector (as ``cgda select --no-demonstration-selection --normalization standardize``) runs
    over each action's demonstrations; a feature that varies between the demonstrations of any one action (such
    as one that records where a block started, when starts vary) is dropped for all, so that every action is
    compared over the same features and their costs stay comparable. Each action's goal is the lab's
    generalization (:func:`cgda.generalization.generalize` with ``generalization``'s options) of those features.

    Each demonstration's features are standardized for the selection (only for it: the goals keep their
    units), so that a feature is judged by how consistently it changes, not by its range: without it, features
    of small range (heights) always pass and wide ones always fail. Standardized, a feature whose changes have
    the same shape but not the same size from one demonstration to another passes too; adding ``"physical"``
    (against each feature's physical range, ``limits``) drops it as well. ``cgda reproduce recognition`` gives
    the rates on the block actions (docs/results/recognition.md).

    Parameters
    ----------
    actions : mapping of action name to DemonstrationSet
        At least 2 demonstrations per action.
    goals : mapping of action name to GoalTrajectory, optional
        Actions known only by their goals: all their features count as kept, and they are narrowed to the
        common ones.
    normalization : str or sequence of str
        DMF's normalization for the selection (a name of :data:`cgda.stages.NORMALIZATIONS`); with several, a
        feature is kept where the selection keeps it under each. ``("standardize", "physical")`` judges a
        feature both by the shape of its changes and by their size against its physical range: a feature
        that records where a block started changes the same way from every start (standardized, it passes)
        but by amounts that vary with the start (physically, it fails).
    limits : mapping of feature name to (low, high), optional
        Each feature's physical range, for the ``"physical"`` normalization.

    Returns
    -------
    dict of action name to GoalTrajectory
        In the order of ``actions``, then ``goals``.
    """
    from cgda.selection import select_features

    goals = dict(goals or {})
    normalizations = (normalization,) if isinstance(normalization, str) else tuple(normalization)
    kept = {}
    for action, demonstrations in actions.items():
        if len(demonstrations) < 2:
            raise SettingsError(
                f"action {action!r}: choosing features needs at least 2 demonstrations, not {len(demonstrations)}"
            )
        kept[action] = set.intersection(
            *(set(select_features(demonstrations, normalization=n, limits=limits).kept) for n in normalizations)
        )
    kept.update({action: set(goal.feature_names) for action, goal in goals.items()})
    first = next(iter(actions.values())).feature_names if actions else next(iter(goals.values())).feature_names
    common = [name for name in first if all(name in names for names in kept.values())]
    if not common:
        raise SettingsError("the actions keep no feature in common; recognize with their goals instead")
    library = {
        action: generalize(demonstrations.select_features(common), "lab", **generalization)
        for action, demonstrations in actions.items()
    }
    library.update({action: goal.select_features(common) for action, goal in goals.items()})
    return library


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
            raise SettingsError(
                f"action {action!r} uses feature {missing[0]!r}, which {query.name} lacks; "
                f"its features: {', '.join(query.feature_names)}"
            )
        return query.select_features(goal.feature_names).values
    if query.shape[1] != len(goal.feature_names):
        raise SettingsError(
            f"the query array has {query.shape[1]} features but action {action!r} uses "
            f"{len(goal.feature_names)} ({', '.join(goal.feature_names)}); pass a Demonstration "
            f"to match features by name"
        )
    return query


def recognize(
    query: Demonstration | np.ndarray, library: Mapping[str, GoalTrajectory], *, n_points: int | None = None
) -> Recognition:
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
        costs[action] = recognition_cost(_query_values(query, action, goal), points)
    ranked = dict(sorted(costs.items(), key=lambda item: item[1]))
    return Recognition(next(iter(ranked)), ranked, n_points)
