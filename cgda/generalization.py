"""Generalization: average the demonstrations of one action into one goal feature trajectory.

Two methods, chosen by name in :func:`generalize`:

- ``"lab"`` (:func:`generalize_lab`): the lab's interval means (Morante et al., ICRA 2014; xgnitive's
  ``cgda-generalization.py``). Each demonstration's time is rescaled to [0, 1], the unit interval is cut
  into K equal intervals, and centre k is the mean of every sample of every demonstration that falls in
  interval k.
- ``"dba"`` (:func:`generalize_dba`): DTW barycenter averaging (Petitjean, Ketterlin and Gancarski, Pattern
  Recognition 44(3), 2011), which aligns the demonstrations before averaging, so that one that is slow at the
  start does not smear the mean.

Either gives a :class:`GoalTrajectory`: K points at normalized times in [0, 1], from which
:meth:`GoalTrajectory.resample` interpolates a dense trajectory with a multiquadric RBF, as the lab did.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import RBFInterpolator

from cgda._io import read_only
from cgda.demonstrations import Demonstration, DemonstrationSet
from cgda.dtw import METRICS, distance_matrix, dtw_path
from cgda.errors import InputError, SettingsError, UnknownChoiceError
from cgda.registry import Registry


class NotFiniteError(SettingsError):
    """A goal whose times or values are not finite: the sums it was made of overflowed (a ValueError too)."""


@dataclass(frozen=True)
class GoalTrajectory:
    """The generalized feature trajectory of one action.

    Attributes
    ----------
    feature_names : tuple of str, length n_features
    times : array, shape (K,)
        Normalized time, strictly increasing from 0 (the action's start) to 1 (its end).
    values : array, shape (K, n_features)
        The goal's points.
    method : str
        How it was made: ``"lab"``, ``"dba"``, or ``"csv"`` for a goal read from a CSV file.
    source_demonstrations : tuple of str
        Names of the demonstrations it was generalized from.
    details : dict
        The method's settings as used (K resolved, DBA's start named) and its diagnostics (DBA: the total
        DTW cost at each accepted iteration), for reports.
    """

    feature_names: tuple[str, ...]
    times: np.ndarray
    values: np.ndarray
    method: str
    source_demonstrations: tuple[str, ...] = ()
    details: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        times, values = read_only(self.times), read_only(self.values)
        if values.ndim != 2 or times.shape != (values.shape[0],):
            raise ValueError(f"times {times.shape} and values {values.shape} do not match")
        if len(self.feature_names) != values.shape[1]:
            raise ValueError(f"{len(self.feature_names)} feature names for {values.shape[1]} features")
        if values.shape[0] < 2:
            raise ValueError(f"a goal needs at least 2 points, not {values.shape[0]}")
        if not (np.isfinite(times).all() and np.isfinite(values).all()):
            raise NotFiniteError("times and values must be finite numbers")
        if times[0] != 0.0 or times[-1] != 1.0 or np.any(np.diff(times) <= 0):
            raise ValueError("times must increase strictly from 0 to 1 (normalized time)")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "feature_names", tuple(self.feature_names))
        object.__setattr__(self, "source_demonstrations", tuple(self.source_demonstrations))

    @property
    def n_points(self) -> int:
        return self.values.shape[0]

    def resample(self, n_points: int) -> np.ndarray:
        """The goal interpolated at ``n_points`` equally spaced normalized times, ``linspace(0, 1, n_points)``.

        The interpolant is scipy's :class:`~scipy.interpolate.RBFInterpolator` with the multiquadric kernel
        through the goal's points. Its shape parameter is the one the lab got from the legacy
        ``scipy.interpolate.Rbf`` by default (the mean node spacing, 1/K on [0, 1]: ``epsilon = K`` here,
        because RBFInterpolator multiplies distances by epsilon where Rbf divided by it). Unlike Rbf, it
        adds the constant term that the multiquadric kernel needs to be well posed, so a constant feature
        stays exactly constant instead of bulging by a few percent between the points.

        Returns
        -------
        array, shape (n_points, n_features)
            Exactly the goal's values where a resampled time is one of its times.
        """
        if n_points < 2:
            raise SettingsError(f"resampling needs at least 2 points, not {n_points}")
        interpolant = RBFInterpolator(
            self.times[:, None], self.values, kernel="multiquadric", epsilon=float(self.n_points), degree=0
        )
        return interpolant(np.linspace(0.0, 1.0, n_points)[:, None])

    def resampled(self, n_points: int) -> GoalTrajectory:
        """The same goal with :meth:`resample`'s ``n_points`` points at ``linspace(0, 1, n_points)``."""
        return GoalTrajectory(
            self.feature_names,
            np.linspace(0.0, 1.0, n_points),
            self.resample(n_points),
            self.method,
            self.source_demonstrations,
            {**self.details, "resampled_to": n_points},
        )

    def select_features(self, names: Sequence[str]) -> GoalTrajectory:
        """The same goal with only the named features, in that order."""
        columns = [_feature_index(self.feature_names, name) for name in names]
        return GoalTrajectory(
            tuple(names), self.times, self.values[:, columns], self.method, self.source_demonstrations, self.details
        )


def _feature_index(feature_names: Sequence[str], name: str) -> int:
    try:
        return list(feature_names).index(name)
    except ValueError:
        raise SettingsError(f"unknown feature {name!r}; features: {', '.join(feature_names)}") from None


# ---------------------------------------------------------------------------------------------- the lab's


def lab_interval_count(durations: Sequence[float], interval_seconds: float) -> int:
    """The lab's number of intervals K for demonstrations of these durations [s].

    As xgnitive's script: each duration rounded up to whole seconds, their mean truncated, then integer
    division by ``interval_seconds`` (10 s for paint, 3 s for iron). Floored at 2, because a goal needs its
    start and its end: below that the rule would give no goal at all for demonstrations shorter than
    ``interval_seconds``.
    """
    if not interval_seconds > 0:
        raise SettingsError(f"interval_seconds must be > 0, not {interval_seconds}")
    whole_seconds = int(np.mean(np.ceil(np.asarray(durations, dtype=float))))
    return max(2, int(whole_seconds // interval_seconds))


def interval_means(
    times: np.ndarray, values: np.ndarray, n_intervals: int, *, lab_compatible: bool = False
) -> np.ndarray:
    """Mean of the samples in each of K equal intervals of normalized time.

    Interval k is ``[k/K, (k+1)/K)``, except the last, ``[(K-1)/K, 1]``, which also holds t = 1: every sample
    counts. With ``lab_compatible``, the intervals are exactly those of xgnitive's ``cgda-generalization.py``:
    ``[d*k, d*(k+1))`` with ``d = 1.0/K`` computed first (so an edge may differ from k/K in its last bit), the
    last interval half-open too, so that the final sample of every demonstration (t = 1) is left out of the
    goal whenever ``d*K`` does not exceed 1.

    Parameters
    ----------
    times : array, shape (n_samples,)
        Normalized times in [0, 1], of the samples of all demonstrations pooled.
    values : array, shape (n_samples, n_features)
    n_intervals : int
        K.
    lab_compatible : bool
        The lab's edges and its half-open last interval.

    Returns
    -------
    array, shape (K, n_features)

    Raises
    ------
    SettingsError
        If an interval holds no sample: its mean does not exist, and making one up (interpolating from its
        neighbours) would put a point in the goal that no demonstration showed. Fewer intervals fix it.
    """
    if n_intervals > times.size:
        # Some interval is empty then; refused before the edges (K + 1 floats) are made for a K of any size.
        raise SettingsError(
            f"{n_intervals} intervals for {times.size} samples: some interval holds no sample of any "
            f"demonstration; use at most {times.size} (fewer intervals)"
        )
    if lab_compatible:
        edges = (1.0 / n_intervals) * np.arange(n_intervals + 1)
        index = np.searchsorted(edges, times, side="right") - 1
        inside = index < n_intervals
        times, values, index = times[inside], values[inside], index[inside]
    else:
        # Edges as k / K exactly, so that a sample on an edge goes where the comparison k/K <= t says.
        edges = np.arange(n_intervals + 1) / n_intervals
        index = np.minimum(np.searchsorted(edges, times, side="right") - 1, n_intervals - 1)
    counts = np.bincount(index, minlength=n_intervals)
    empty = np.flatnonzero(counts == 0)
    if empty.size:
        k = int(empty[0])
        raise SettingsError(
            f"interval {k} of {n_intervals} (normalized time {edges[k]:.4g} to {edges[k + 1]:.4g}) "
            f"holds no sample of any demonstration; use fewer intervals"
        )
    sums = np.zeros((n_intervals, values.shape[1]))
    # Summed in sample order, demonstration after demonstration, as the lab's loops summed.
    np.add.at(sums, index, values)
    return sums / counts[:, None]


def normalized_times(demonstration: Demonstration) -> np.ndarray:
    """The demonstration's times rescaled to [0, 1], shape (n_steps,)."""
    if not demonstration.duration > 0:
        raise InputError(demonstration.name, "lasts 0 s, so its time cannot be rescaled to [0, 1]")
    return (demonstration.times - demonstration.times[0]) / demonstration.duration


def generalize_lab(
    demonstrations: DemonstrationSet | Sequence[Demonstration],
    *,
    n_intervals: int | None = None,
    interval_seconds: float = 10.0,
    lab_compatible: bool = False,
    demonstrated_ends: bool = False,
) -> GoalTrajectory:
    """The lab's generalization: interval means of the pooled, time-normalized samples.

    Every sample counts once, so a longer (more densely sampled) demonstration weighs more in a centre,
    as in the lab's script. As the lab did, centre k is placed at time k / (K - 1): the first and the last
    centres stand for the start and the end of the action, although each is the mean of a whole interval. Where
    the demonstrations change over their first or last interval (paint: every recording ends at 100 %, but its
    last 10 s rise from about 90 %), the goal then starts above and ends below what every demonstration did.
    ``demonstrated_ends`` keeps those ends instead: the goal is the mean first sample at time 0, centre k at the
    middle of its interval, (k + 1/2) / K, and the mean last sample at time 1 (K + 2 points). The lab's own
    goals for execution end so (paint: 0, 10, 40, 80, 100 %).

    Parameters
    ----------
    demonstrations : DemonstrationSet or sequence of Demonstration
        With the same features.
    n_intervals : int, optional
        K, the number of goal points (>= 2). Default: :func:`lab_interval_count` of the durations.
    interval_seconds : float
        T [s] of that default rule.
    lab_compatible : bool
        :func:`interval_means`' lab-compatible intervals, which leave out each demonstration's last sample:
        the centres then equal the lab's saved outputs to the last printed decimal.
    demonstrated_ends : bool
        Start and end at the demonstrations' mean first and last samples, the centres at their intervals'
        middles. Not with ``lab_compatible`` (the lab's script has no such points).

    Returns
    -------
    GoalTrajectory
        K centres at times ``linspace(0, 1, K)``; with ``demonstrated_ends``, K + 2 points.
    """
    demonstrations = _as_demonstrations(demonstrations)
    if lab_compatible and demonstrated_ends:
        raise SettingsError(
            "demonstrated_ends adds points that xgnitive's script does not make; lab_compatible "
            "reproduces that script: choose one"
        )
    details: dict = {}
    if n_intervals is None:
        n_intervals = lab_interval_count([d.duration for d in demonstrations], interval_seconds)
        details["interval_seconds"] = interval_seconds
    elif n_intervals < 2:
        raise SettingsError(f"n_intervals must be >= 2 (a goal needs its start and its end), not {n_intervals}")
    times = np.concatenate([normalized_times(d) for d in demonstrations])
    values = np.concatenate([d.values for d in demonstrations])
    centres = interval_means(times, values, n_intervals, lab_compatible=lab_compatible)
    goal_times = np.linspace(0.0, 1.0, n_intervals)
    if lab_compatible:
        details["lab_compatible"] = True
    if demonstrated_ends:
        details["demonstrated_ends"] = True
        goal_times = np.concatenate([[0.0], (np.arange(n_intervals) + 0.5) / n_intervals, [1.0]])
        centres = np.vstack(
            [
                np.mean([d.values[0] for d in demonstrations], axis=0),
                centres,
                np.mean([d.values[-1] for d in demonstrations], axis=0),
            ]
        )
    return GoalTrajectory(
        demonstrations[0].feature_names,
        goal_times,
        centres,
        "lab",
        tuple(d.name for d in demonstrations),
        {"n_intervals": n_intervals, **details},
    )


# ---------------------------------------------------------------------------------------------- DBA


def medoid_index(series: Sequence[np.ndarray], *, metric: str = "l1") -> int:
    """Index of the series with the smallest sum of (not normalized) DTW costs to all the others.

    Parameters
    ----------
    series : sequence of R arrays, shapes (n_steps_r, n_dims)
    """
    return int(np.argmin(distance_matrix(series, metric=metric, normalize=False).sum(axis=1)))


def _align(series: Sequence[np.ndarray], average: np.ndarray, metric: str) -> tuple[list[np.ndarray], float]:
    paths, total = [], 0.0
    for s in series:
        path, cost = dtw_path(average, s, metric=metric)
        paths.append(path)
        total += cost
    return paths, total


def _aligned_means(series: Sequence[np.ndarray], paths: Sequence[np.ndarray], n_points: int) -> np.ndarray:
    sums = np.zeros((n_points, series[0].shape[1]))
    counts = np.zeros(n_points)
    for s, path in zip(series, paths):
        np.add.at(sums, path[:, 0], s[path[:, 1]])
        counts += np.bincount(path[:, 0], minlength=n_points)
    # Every warping path visits every point of the average, so no count is zero.
    return sums / counts[:, None]


def dba(
    series: Sequence[np.ndarray], initial: np.ndarray, *, n_iterations: int = 10, metric: str = "l1"
) -> tuple[np.ndarray, np.ndarray]:
    """DTW barycenter averaging of series of different lengths.

    Each iteration aligns every series to the current average (:func:`cgda.dtw.dtw_path`) and moves each
    point of the average to the mean of the samples aligned to it. It stops at a fixed point (the
    alignment, and so the average, no longer changes), after ``n_iterations``, or when an update does not
    lower the total DTW cost. That last rule is needed because Petitjean's guarantee (each step lowers the
    total) holds for a squared Euclidean local cost, for which the mean is the best point; with the L1 or
    Euclidean cost the mean is close to the best but not it, and a step may raise the total: that step is
    discarded.

    Parameters
    ----------
    series : sequence of R arrays, shapes (n_steps_r, n_dims)
    initial : array, shape (L, n_dims)
        The starting average; the result has its length.
    n_iterations : int
        At most this many updates.
    metric : {"l1", "euclidean"}
        The DTW local cost.

    Returns
    -------
    average : array, shape (L, n_dims)
    costs : array, shape (n_accepted + 1,)
        The total (not normalized) DTW cost of the series to the start and to each accepted update;
        strictly decreasing.
    """
    if n_iterations < 0:
        raise SettingsError(f"n_iterations must be >= 0, not {n_iterations}")
    series = [np.asarray(s, dtype=float) for s in series]
    average = np.array(initial, dtype=float)
    paths, cost = _align(series, average, metric)
    costs = [cost]
    for _ in range(n_iterations):
        updated = _aligned_means(series, paths, average.shape[0])
        if np.array_equal(updated, average):
            break
        updated_paths, updated_cost = _align(series, updated, metric)
        if updated_cost >= cost:
            break
        average, paths, cost = updated, updated_paths, updated_cost
        costs.append(cost)
    return average, np.array(costs)


def generalize_dba(
    demonstrations: DemonstrationSet | Sequence[Demonstration],
    *,
    n_points: int | None = None,
    n_iterations: int = 10,
    metric: str = "l1",
    init: str = "medoid",
) -> GoalTrajectory:
    """Generalize by DTW barycenter averaging (:func:`dba`).

    Parameters
    ----------
    demonstrations : DemonstrationSet or sequence of Demonstration
        With the same features.
    n_points : int, optional
        Resample the average to this many points (:meth:`GoalTrajectory.resample`); by default it keeps
        the length of its start.
    n_iterations : int
    metric : {"l1", "euclidean"}
    init : str
        ``"medoid"`` (:func:`medoid_index`, by the same metric) or the name of the demonstration to start
        from.

    Returns
    -------
    GoalTrajectory
        The average at times ``linspace(0, 1, L)``; its ``details`` name the start and give the costs.
    """
    demonstrations = _as_demonstrations(demonstrations)
    if metric not in METRICS:
        raise UnknownChoiceError("metric", metric, METRICS)
    samples = sum(d.n_steps for d in demonstrations)
    if n_points is not None and n_points > samples:
        # More points than all the samples add only memory (n_points x n_features floats), never detail.
        raise SettingsError(f"n_points {n_points}: more than the {samples} samples of the demonstrations")
    names = [d.name for d in demonstrations]
    series = [d.values for d in demonstrations]
    if init == "medoid":
        start = medoid_index(series, metric=metric)
    elif init in names:
        start = names.index(init)
    else:
        raise UnknownChoiceError("DBA start", init, ["medoid", *names])
    average, costs = dba(series, series[start], n_iterations=n_iterations, metric=metric)
    details = {
        "n_iterations": n_iterations,
        "metric": metric,
        "init": init,
        "start": names[start],
        "costs": costs.tolist(),
    }
    goal = GoalTrajectory(
        demonstrations[0].feature_names, np.linspace(0.0, 1.0, average.shape[0]), average, "dba", tuple(names), details
    )
    return goal if n_points is None else goal.resampled(n_points)


# ---------------------------------------------------------------------------------------------- by name


def _keyword_options(generalizer: Callable) -> list[str]:
    return [p.name for p in inspect.signature(generalizer).parameters.values() if p.kind is p.KEYWORD_ONLY]


def _check_generalizer(name: str, generalizer: Callable) -> None:
    """A generalizer is called ``generalizer(demonstrations, **options)``, its options keyword-only."""
    if not callable(generalizer):
        raise SettingsError(f"generalization method {name!r} is not a function")
    parameters = [p for p in inspect.signature(generalizer).parameters.values() if p.kind is not p.KEYWORD_ONLY]
    if len(parameters) != 1:
        raise SettingsError(
            f"generalization method {name!r} must take the demonstrations alone, then keyword-only options"
        )


# Every generalization method: a function (demonstrations, *, options) -> GoalTrajectory.
GENERALIZERS: Registry[Callable[..., GoalTrajectory]] = Registry(
    "generalization method", "cgda.generalizers", check=_check_generalizer
)
GENERALIZERS["lab"] = generalize_lab
GENERALIZERS["dba"] = generalize_dba


def generalize(
    demonstrations: DemonstrationSet | Sequence[Demonstration], method: str = "lab", **options: object
) -> GoalTrajectory:
    """Generalize with the method of this name (a key of :data:`GENERALIZERS`) and its keyword options."""
    generalizer = GENERALIZERS.choose(method)
    valid = _keyword_options(generalizer)
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise SettingsError(
            f"unknown option {unknown[0]!r} for generalization method {method!r}; valid: {', '.join(valid)}"
        )
    return generalizer(demonstrations, **options)


def _as_demonstrations(demonstrations: DemonstrationSet | Sequence[Demonstration]) -> tuple[Demonstration, ...]:
    demonstrations = tuple(demonstrations)
    if not demonstrations:
        raise SettingsError("generalization needs at least one demonstration")
    first = demonstrations[0]
    for demonstration in demonstrations[1:]:
        if demonstration.feature_names != first.feature_names:
            raise InputError(
                demonstration.name,
                f"features ({', '.join(demonstration.feature_names)}) differ "
                f"from those of {first.name} ({', '.join(first.feature_names)})",
            )
    return demonstrations
