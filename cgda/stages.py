"""The pluggable stages of DMF, each a plain function chosen by name (DMF.md gives their exact semantics).

Every registry below is where an unknown name's error message gets its list of valid choices.

- normalization: ``list of (n_steps_r, n_features) -> list of (n_steps_r, n_features)``
- reduction: ``(n_steps, n_features) -> (n_points, n_dims)``, the series the dissimilarity compares
- dissimilarity: ``list of (n_points_r, n_dims) -> (R, R)``
- mapping: ``(R, R) -> (scores (R,), embedding (R, k) or None)``
- filter: ``(scores (R,), embedding, alpha) -> (zscores (R,), discard (R,) bool)``

A stage of one's own joins a registry with :func:`register`; once its module is imported (``--plugin MODULE``
on the command line, ``plugins = [...]`` in a TOML file: :func:`cgda.plugins.load_plugins`) it is chosen by
name like the built-in ones::

    import cgda.stages

    @cgda.stages.register("filter", "top-two")
    def top_two(scores, embedding, alpha):
        z = cgda.stages.zscores(scores)
        return z, z >= np.sort(z)[-2]
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar

import numpy as np

from cgda.errors import CGDAError, SettingsError, StageError, UnknownChoiceError
from cgda.registry import Registry

Values = Sequence[np.ndarray]
Stage = TypeVar("Stage", bound=Callable)


def choose(registry: Mapping[str, Callable], kind: str, name: str) -> Callable:
    """The stage registered under ``name``, or an error that lists the valid names."""
    try:
        return registry[name]
    except (KeyError, TypeError):
        raise UnknownChoiceError(kind, name, registry) from None


# How the selection calls a stage of each kind: positional and keyword arguments, checked against a stage's
# signature when it is registered (its values are checked by the contract test, tests/test_contracts.py).
CALLS: dict[str, tuple[int, tuple[str, ...]]] = {
    "normalization": (2, ()),
    "reduction": (1, ()),
    "dissimilarity": (1, ("band", "n_jobs")),
    "mapping": (1, ()),
    "filter": (3, ()),
}


def _signature_check(kind: str) -> Callable[[str, Callable], None]:
    positional, keywords = CALLS[kind]

    def check(name: str, stage: Callable) -> None:
        if not callable(stage):
            raise SettingsError(f"{kind} {name!r} is not a function")
        try:
            inspect.signature(stage).bind(*range(positional), **dict.fromkeys(keywords))
        except TypeError as error:
            raise SettingsError(
                f"{kind} {name!r} cannot be called as the selection calls a {kind} "
                f"({positional} arguments{', ' + ', '.join(keywords) + '=' if keywords else ''}): {error}"
            ) from None
        except ValueError:  # a builtin without a signature: called as it is
            pass

    return check


def _stage_registry(kind: str, plural: str, builtins: Mapping[str, Any]) -> Registry[Callable]:
    registry: Registry[Callable] = Registry(kind, f"cgda.{plural}", check=_signature_check(kind))
    for name, stage in builtins.items():
        registry[name] = stage
    return registry


def _safe_scale(scale: np.ndarray) -> np.ndarray:
    """A constant feature keeps scale 1, so it becomes 0 (or stays as it is) instead of NaN."""
    return np.where(scale == 0, 1.0, scale)


# ------------------------------------------------------------------------------------------ normalization


def _no_normalization(values: Values, limits: np.ndarray | None = None) -> list[np.ndarray]:
    return list(values)


def _minmax(values: Values, limits: np.ndarray | None = None) -> list[np.ndarray]:
    """(x - min) / (max - min), min and max of each feature within each demonstration."""
    return [(v - v.min(axis=0)) / _safe_scale(v.max(axis=0) - v.min(axis=0)) for v in values]


def _standardize(values: Values, limits: np.ndarray | None = None) -> list[np.ndarray]:
    """(x - mean) / std within each demonstration, population std."""
    return [(v - v.mean(axis=0)) / _safe_scale(v.std(axis=0)) for v in values]


def _whole_experiment(values: Values, limits: np.ndarray | None = None) -> list[np.ndarray]:
    """x / max, the max of each feature over all demonstrations; no minimum is subtracted."""
    maximum = _safe_scale(np.max([v.max(axis=0) for v in values], axis=0))
    return [v / maximum for v in values]


def _physical(values: Values, limits: np.ndarray | None = None) -> list[np.ndarray]:
    """(x - lo) / (hi - lo) with the sensor's fixed limits, ``limits`` of shape (2, n_features)."""
    if limits is None:
        raise SettingsError("physical normalization needs limits (--limits FILE)")
    lo, hi = np.asarray(limits, float)
    return [(v - lo) / (hi - lo) for v in values]


NORMALIZATIONS = _stage_registry(
    "normalization",
    "normalizations",
    {
        "none": _no_normalization,
        "minmax": _minmax,
        "standardize": _standardize,
        "whole-experiment": _whole_experiment,
        "physical": _physical,
    },
)


def check_limits(limits: Mapping[str, Sequence[float]], feature_names: Sequence[str]) -> np.ndarray:
    """Per-feature physical limits ``{name: [lo, hi]}`` as an array of shape (2, n_features)."""
    missing = [name for name in feature_names if name not in limits]
    if missing:
        raise SettingsError(f"no physical limits for features: {', '.join(missing)}")
    array = np.empty((2, len(feature_names)))
    for k, name in enumerate(feature_names):
        pair = limits[name]
        numbers = isinstance(pair, (list, tuple)) and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in pair
        )
        if not numbers or len(pair) != 2 or not all(np.isfinite(pair)):
            raise SettingsError(f"limits of {name!r} must be two finite numbers [lo, hi], not {pair!r}")
        if pair[1] <= pair[0]:
            raise SettingsError(f"limits of {name!r}: hi {pair[1]} <= lo {pair[0]}")
        array[:, k] = pair
    return array


# ---------------------------------------------------------------------------------------------- reduction


def _columns(values: np.ndarray) -> np.ndarray:
    """Sum the features at each time step: a 1-D signal of length n_steps."""
    return values.sum(axis=1, keepdims=True)


def _rows(values: np.ndarray) -> np.ndarray:
    """Sum each feature over time: a vector of length n_features that DTW treats as a sequence (the paper's)."""
    return values.sum(axis=0)[:, None]


def _whole(values: np.ndarray) -> np.ndarray:
    """Keep the whole matrix for multivariate DTW."""
    return values


REDUCTIONS = _stage_registry("reduction", "reductions", {"columns": _columns, "rows": _rows, "none": _whole})


# ------------------------------------------------------------------------------------------ dissimilarity


def _dtw(series: Values, band: int | None = None, n_jobs: int = -1) -> np.ndarray:
    # Imported here: numba's start-up would otherwise slow every command that only lists the stages' names.
    from cgda.dtw import distance_matrix

    return distance_matrix(series, band=band, n_jobs=n_jobs)


def resample(series: np.ndarray, n_points: int) -> np.ndarray:
    """Linear resampling over normalized time: (n_steps, n_dims) -> (n_points, n_dims)."""
    old = np.linspace(0.0, 1.0, series.shape[0])
    new = np.linspace(0.0, 1.0, n_points)
    return np.stack([np.interp(new, old, column) for column in series.T], axis=1)


def _euclidean(series: Values, band: int | None = None, n_jobs: int = -1) -> np.ndarray:
    """Euclidean distance after resampling every series to the longest one's length."""
    n_points = max(s.shape[0] for s in series)
    flat = np.stack([resample(s, n_points).ravel() for s in series])
    squared = (flat**2).sum(axis=1)
    matrix = np.sqrt(np.maximum(squared[:, None] + squared[None, :] - 2 * flat @ flat.T, 0.0))
    np.fill_diagonal(matrix, 0.0)
    return matrix


DISSIMILARITIES = _stage_registry("dissimilarity", "dissimilarities", {"dtw": _dtw, "euclidean": _euclidean})


# ---------------------------------------------------------------------------------------------- mapping


# Magnitudes above this overflow when squared; the computations that square rescale them first.
_SQUARE_SAFE = 1e150


def _row_norms(points: np.ndarray) -> np.ndarray:
    """Euclidean norms of the rows of (R, k), without overflow where the entries are huge."""
    largest = float(np.abs(points).max(initial=0.0))
    if _SQUARE_SAFE < largest < np.inf:
        return np.linalg.norm(points / largest, axis=1) * largest
    return np.linalg.norm(points, axis=1)


def classical_mds(matrix: np.ndarray, n_components: int = 2) -> np.ndarray:
    """Classical (Torgerson) metric MDS of a distance matrix (R, R) -> coordinates (R, n_components).

    Deterministic up to each axis's sign, which is fixed so that the largest coordinate is positive.
    """
    R = matrix.shape[0]
    if not np.all(np.isfinite(matrix)):
        return np.full((R, n_components), np.nan)  # no embedding; the selection refuses it as overflowed
    largest = float(matrix.max())
    if largest > _SQUARE_SAFE:
        # The squares below would overflow; MDS coordinates scale with the distances, so scale them out.
        return classical_mds(matrix / largest, n_components) * largest
    centring = np.eye(R) - np.full((R, R), 1.0 / R)
    gram = -0.5 * centring @ (matrix**2) @ centring
    eigenvalues, eigenvectors = np.linalg.eigh(gram)
    order = np.argsort(eigenvalues)[::-1][:n_components]
    coordinates = eigenvectors[:, order] * np.sqrt(np.maximum(eigenvalues[order], 0.0))
    signs = np.sign(coordinates[np.abs(coordinates).argmax(axis=0), np.arange(coordinates.shape[1])])
    return coordinates * np.where(signs == 0, 1.0, signs)


def _sum_mapping(matrix: np.ndarray) -> tuple[np.ndarray, None]:
    """V_i = sum_j DM[i, j] (the paper's eq. 8)."""
    return matrix.sum(axis=1), None


def _mds_mapping(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MDS to 2-D; V_i = distance of demonstration i from the embedding's centroid."""
    embedding = classical_mds(matrix, n_components=min(2, matrix.shape[0]))
    return _row_norms(embedding - embedding.mean(axis=0)), embedding


MAPPINGS = _stage_registry("mapping", "mappings", {"sum": _sum_mapping, "mds": _mds_mapping})


# ---------------------------------------------------------------------------------------------- filtering


def zscores(scores: np.ndarray) -> np.ndarray:
    """(V - mean) / std with the population std; all zeros where every V is equal."""
    # Equal values can still give a std of 1e-17 through rounding; compare them exactly instead.
    if np.all(scores == scores[0]):
        return np.zeros_like(scores)
    spread = scores.std()
    if not (np.isfinite(spread) and spread > 0):
        # The squares overflowed (or underflowed); z-scores do not depend on the scale, so drop it.
        scores = scores / np.max(np.abs(scores))
        spread = scores.std()
    return (scores - scores.mean()) / spread


def robust_zscores(scores: np.ndarray) -> np.ndarray:
    """(V - median) / (1.4826 MAD); where the MAD is 0 but V is not constant, 1.2533 x mean absolute deviation."""
    deviation = np.abs(scores - np.median(scores))
    scale = 1.4826 * np.median(deviation)
    if scale == 0:
        scale = 1.2533 * deviation.mean()
    return np.zeros_like(scores) if scale == 0 else (scores - np.median(scores)) / scale


def dbscan_labels(points: np.ndarray, eps: float = 1.5, min_samples: int = 2) -> np.ndarray:
    """DBSCAN cluster labels of points (R, k); -1 marks noise (an outlier)."""
    R = points.shape[0]
    distances = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
    neighbours = [np.flatnonzero(distances[i] <= eps) for i in range(R)]
    core = np.array([len(n) >= min_samples for n in neighbours])
    labels = np.full(R, -1)
    cluster = 0
    for seed in range(R):
        if labels[seed] != -1 or not core[seed]:
            continue
        labels[seed] = cluster
        frontier = list(neighbours[seed])
        while frontier:
            point = frontier.pop()
            if labels[point] == -1:
                labels[point] = cluster
                if core[point]:
                    frontier.extend(neighbours[point])
        cluster += 1
    return labels


def _zscore_filter(scores: np.ndarray, embedding: np.ndarray | None, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    z = zscores(scores)
    return z, z > alpha


def _robust_zscore_filter(
    scores: np.ndarray, embedding: np.ndarray | None, alpha: float
) -> tuple[np.ndarray, np.ndarray]:
    z = robust_zscores(scores)
    return z, z > alpha


def _dbscan_filter(scores: np.ndarray, embedding: np.ndarray | None, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """The lab's alternative: standard scaling, then DBSCAN(eps 1.5, min_samples 2); noise is discarded."""
    points = scores[:, None] if embedding is None else embedding
    spread = points.std(axis=0)
    scaled = (points - points.mean(axis=0)) / np.where(spread == 0, 1.0, spread)
    return zscores(scores), dbscan_labels(scaled) == -1


FILTERS = _stage_registry(
    "filter",
    "filters",
    {"zscore": _zscore_filter, "robust-zscore": _robust_zscore_filter, "dbscan": _dbscan_filter},
)


# ------------------------------------------------------------------------------------------ registration

STAGES: dict[str, Registry[Callable]] = {
    "normalization": NORMALIZATIONS,
    "reduction": REDUCTIONS,
    "dissimilarity": DISSIMILARITIES,
    "mapping": MAPPINGS,
    "filter": FILTERS,
}


def register(kind: str, name: str) -> Callable[[Stage], Stage]:
    """A decorator that registers a stage of one's own under ``name`` in the registry of ``kind``
    (:meth:`cgda.registry.Registry.register` of ``STAGES[kind]``).

    The stage takes and returns what the built-in stages of its kind do (the module's description).
    Registering the same function again (its module imported twice) is harmless; taking a name that
    another stage holds is an error.

    Raises
    ------
    UnknownChoiceError
        For a ``kind`` that is not one of :data:`STAGES`.
    SettingsError
        For a name that another stage of that kind holds already, or a stage that cannot be called as its
        kind is.
    """
    if kind not in STAGES:
        raise UnknownChoiceError("stage kind", kind, STAGES)
    return STAGES[kind].register(name)


# ------------------------------------------------------------------------------------------ the boundary

# A dissimilarity matrix's asymmetry and diagonal may be off by rounding of this fraction of its largest entry:
# the built-in euclidean one subtracts squares, so its near-zero entries carry the rounding of the squares.
_MATRIX_TOLERANCE = 1e-6


def call(kind: str, name: str, *args: Any, **kwargs: Any) -> Any:
    """Call the stage ``name`` of ``kind`` as the selection does, and check what it returns (the module's
    description) before anything uses it.

    A stage that raises (or calls ``sys.exit``) or returns something its kind cannot return is a
    :class:`StageError` naming the stage and its module: a plugin's garbage is refused where it enters, not
    blamed on the data or on cgda. Values that are not finite are refused only from a stage of one's own: the
    built-in stages give them where the data's values overflow, which the selection reports as such.
    """
    stage = choose(STAGES[kind], kind, name)
    module = getattr(stage, "__module__", None) or "?"
    fail = _failure(kind, name, module)
    try:
        returned = stage(*args, **kwargs)
    except CGDAError:
        raise
    except SystemExit as leaving:
        raise fail(f"called sys.exit({leaving.code!r})") from None
    except Exception as error:
        if module == __name__:
            raise  # a built-in stage's own failure is a bug in cgda, shown as one
        raise fail(f"failed: {type(error).__name__}: {error}".splitlines()[0]) from None
    _CHECKS[kind](returned, args, fail, module != __name__)
    return returned


def _failure(kind: str, name: str, module: str) -> Callable[[str], StageError]:
    return lambda problem: StageError(kind, name, module, problem)


def stage_error(kind: str, name: str, problem: str) -> StageError:
    """The error for what the stage ``name`` of ``kind`` returned over several calls (``problem``)."""
    return StageError(kind, name, getattr(STAGES[kind][name], "__module__", None) or "?", problem)


def _array(value: Any, what: str, ndim: int, fail: Callable[[str], StageError], finite: bool) -> np.ndarray:
    """``value`` if it is a real-valued array of ``ndim`` dimensions (finite where ``finite``)."""
    if not isinstance(value, np.ndarray):
        raise fail(f"returned {what} as a {type(value).__name__}, not a numpy array")
    if value.dtype.kind not in "fiu":
        raise fail(f"returned {what} of dtype {value.dtype}, not real numbers")
    if value.ndim != ndim:
        raise fail(f"returned {what} of shape {value.shape}, not {ndim}-D")
    if finite and not np.all(np.isfinite(value)):
        raise fail(f"returned {what} with {np.count_nonzero(~np.isfinite(value))} values not finite (NaN or inf)")
    return value


def _pair(returned: Any, what: str, fail: Callable[[str], StageError]) -> tuple[Any, Any]:
    if not isinstance(returned, tuple) or len(returned) != 2:
        raise fail(f"returned a {type(returned).__name__}, not a pair ({what})")
    return returned


def _check_normalization(returned: Any, args: tuple, fail: Callable[[str], StageError], finite: bool) -> None:
    values = args[0]
    if not isinstance(returned, (list, tuple)) or len(returned) != len(values):
        count = len(returned) if isinstance(returned, (list, tuple)) else type(returned).__name__
        raise fail(f"returned {count} demonstrations' values for {len(values)}, not a list of as many arrays")
    for k, (before, after) in enumerate(zip(values, returned)):
        _array(after, f"values of demonstration {k + 1}", 2, fail, finite)
        if after.shape != before.shape:
            raise fail(f"returned values of demonstration {k + 1} of shape {after.shape}, not {before.shape}")


def _check_reduction(returned: Any, args: tuple, fail: Callable[[str], StageError], finite: bool) -> None:
    series = _array(returned, "a series", 2, fail, finite)
    if series.shape[0] < 1 or series.shape[1] < 1:
        raise fail(f"returned an empty series of shape {series.shape}")


def _check_dissimilarity(returned: Any, args: tuple, fail: Callable[[str], StageError], finite: bool) -> None:
    count = len(args[0])
    matrix = _array(returned, "a dissimilarity matrix", 2, fail, finite)
    if matrix.shape != (count, count):
        raise fail(f"returned a dissimilarity matrix of shape {matrix.shape} for {count} series, not square")
    if not np.all(np.isfinite(matrix)):
        return  # a built-in stage's overflow: the selection refuses it as such
    if np.any(matrix < 0):
        raise fail(f"returned a dissimilarity matrix with negative entries (smallest {matrix.min():g})")
    tolerance = _MATRIX_TOLERANCE * float(matrix.max(initial=0.0))
    if np.any(np.abs(matrix - matrix.T) > tolerance):
        raise fail("returned a dissimilarity matrix that is not symmetric")
    if np.any(np.abs(np.diag(matrix)) > tolerance):
        raise fail("returned a dissimilarity matrix whose diagonal is not zero")


def _check_mapping(returned: Any, args: tuple, fail: Callable[[str], StageError], finite: bool) -> None:
    count = len(args[0])
    scores, embedding = _pair(returned, "scores and an embedding or None", fail)
    if _array(scores, "scores", 1, fail, finite).shape != (count,):
        raise fail(f"returned {scores.shape[0]} scores for {count} items")
    if embedding is not None and _array(embedding, "an embedding", 2, fail, finite).shape[0] != count:
        raise fail(f"returned an embedding of {embedding.shape[0]} points for {count} items")


def _check_filter(returned: Any, args: tuple, fail: Callable[[str], StageError], finite: bool) -> None:
    count = len(args[0])
    z, discard = _pair(returned, "z-scores and a boolean discard mask", fail)
    if _array(z, "z-scores", 1, fail, finite).shape != (count,):
        raise fail(f"returned {z.shape[0]} z-scores for {count} items")
    if not isinstance(discard, np.ndarray) or discard.dtype != bool:
        what = f"dtype {discard.dtype}" if isinstance(discard, np.ndarray) else f"a {type(discard).__name__}"
        raise fail(f"returned a discard mask of {what}, not a numpy array of bool")
    if discard.shape != (count,):
        raise fail(f"returned a discard mask of shape {discard.shape} for {count} items")


_CHECKS: dict[str, Callable[[Any, tuple, Callable[[str], StageError], bool], None]] = {
    "normalization": _check_normalization,
    "reduction": _check_reduction,
    "dissimilarity": _check_dissimilarity,
    "mapping": _check_mapping,
    "filter": _check_filter,
}
