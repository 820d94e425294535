"""DMF's two selectors: drop the inconsistent demonstrations, then the irrelevant features.

Each selector is a pipeline of named stages (:mod:`cgda.stages`): normalize -> (reduce) -> dissimilarity
-> mapping -> filter. Results are frozen and hold everything a report needs, so reports never recompute.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cgda._io import read_only
from cgda.demonstrations import DemonstrationSet
from cgda.errors import SettingsError
from cgda.stages import (
    DISSIMILARITIES,
    FILTERS,
    MAPPINGS,
    NORMALIZATIONS,
    REDUCTIONS,
    call,
    check_limits,
    choose,
    stage_error,
)


@dataclass(frozen=True)
class Selection:
    """The outcome of one selector.

    Attributes
    ----------
    kind : {"demonstrations", "features"}
    names : tuple of str, length n
        What was selected among (demonstration names or feature names).
    distance_matrices : array, shape (R, R) for demonstrations, (n_features, R, R) for features
    scores : array, shape (n,)
        The mapped values V, before filtering.
    zscores : array, shape (n,)
    discard : array of bool, shape (n,)
    settings : dict
    embedding : array, shape (n, k), optional
        The MDS coordinates, where the mapping made them.
    degenerate : bool
        The scores carry no information (all equal to within rounding), so nothing was discarded and the
        z-scores are all 0.
    """

    kind: str
    names: tuple[str, ...]
    distance_matrices: np.ndarray
    scores: np.ndarray
    zscores: np.ndarray
    discard: np.ndarray
    settings: dict
    embedding: np.ndarray | None = None
    degenerate: bool = False

    def __post_init__(self) -> None:
        for name in ("distance_matrices", "scores", "zscores", "discard", "embedding"):
            value = getattr(self, name)
            object.__setattr__(self, name, None if value is None else read_only(value, dtype=None))
        object.__setattr__(self, "names", tuple(self.names))

    @property
    def kept_indices(self) -> tuple[int, ...]:
        return tuple(int(k) for k in np.flatnonzero(~self.discard))

    @property
    def discarded_indices(self) -> tuple[int, ...]:
        return tuple(int(k) for k in np.flatnonzero(self.discard))

    @property
    def kept(self) -> tuple[str, ...]:
        return tuple(self.names[k] for k in self.kept_indices)

    @property
    def discarded(self) -> tuple[str, ...]:
        return tuple(self.names[k] for k in self.discarded_indices)

    @property
    def warning(self) -> str | None:
        """One line for a degenerate selection, None otherwise."""
        if not self.degenerate:
            return None
        return (
            f"{self.kind}: the scores carry no information (all equal to within rounding, "
            f"{self.settings['normalization']} normalization); nothing discarded"
        )

    def to_dict(self) -> dict:
        """The block of the ``cgda select`` JSON contract."""
        return {
            "names": list(self.names),
            "scores": self.scores.tolist(),
            "zscores": self.zscores.tolist(),
            "kept": list(self.kept),
            "discarded": list(self.discarded),
            "degenerate": self.degenerate,
        }


@dataclass(frozen=True)
class DMFResult:
    """Both selectors in sequence, and the demonstrations that survive them.

    Attributes
    ----------
    demonstrations : Selection or None
        None where demonstration selection was not run.
    features : Selection or None
    kept : DemonstrationSet
        The kept demonstrations with only the kept features.
    settings : dict
    """

    demonstrations: Selection | None
    features: Selection | None
    kept: DemonstrationSet
    settings: dict = field(default_factory=dict)

    @property
    def warnings(self) -> tuple[str, ...]:
        """One line per degenerate selection."""
        lines = (s.warning for s in (self.demonstrations, self.features) if s is not None)
        return tuple(line for line in lines if line is not None)

    def to_dict(self) -> dict:
        """The ``cgda select`` JSON contract (ARCHITECTURE.md)."""
        out: dict = {"settings": dict(self.settings)}
        if self.demonstrations is not None:
            out["demonstrations"] = self.demonstrations.to_dict()
        if self.features is not None:
            out["features"] = self.features.to_dict()
        return out


def _settings(
    normalization: str, dissimilarity: str, mapping: str, filter: str, alpha: float, band: int | None, **extra: object
) -> dict:
    for registry, kind, name in (
        (NORMALIZATIONS, "normalization", normalization),
        (DISSIMILARITIES, "dissimilarity", dissimilarity),
        (MAPPINGS, "mapping", mapping),
        (FILTERS, "filter", filter),
    ):
        choose(registry, kind, name)
    if not np.isfinite(alpha):
        raise SettingsError(f"alpha must be a finite number, not {alpha}")
    return {
        "normalization": normalization,
        **extra,
        "filter": filter,
        "alpha": float(alpha),
        "dissimilarity": dissimilarity,
        "mapping": mapping,
        "band": band,
    }


# Scores that differ by less than this fraction of the largest score the data could give differ by rounding
# alone: a sum of n float64 terms is off by about n * 1e-16 of their magnitude, far below it.
ROUNDING = 1e-9


def uninformative(scores: np.ndarray, bound: float) -> bool:
    """Whether ``scores`` (n,) are all equal to within rounding, ``bound`` being the largest they could be.

    Standardizing each demonstration and then summing its rows gives every demonstration the same rows
    (all about 1e-13): their scores then rank rounding errors, and a z-score filter would discard on noise.
    """
    return bool(np.ptp(scores) <= ROUNDING * bound)


def _filtered(
    filter: str, scores: np.ndarray, embedding: np.ndarray | None, alpha: float, bound: float
) -> tuple[np.ndarray, np.ndarray, bool]:
    """z-scores (n,), discard (n,) and whether the scores were degenerate (then nothing is discarded)."""
    # An embedding (MDS) can tell points apart whose scores (distances from its centre) are equal.
    if uninformative(scores, bound) and (embedding is None or uninformative(embedding.ravel(), bound)):
        return np.zeros(len(scores)), np.zeros(len(scores), bool), True
    z, discard = call("filter", filter, scores, embedding, alpha)
    return z, discard, False


def _normalized(
    demonstrations: DemonstrationSet, normalization: str, limits: Mapping[str, Sequence[float]] | None
) -> list[np.ndarray]:
    limit_array = None if limits is None else check_limits(limits, demonstrations.feature_names)
    return call("normalization", normalization, demonstrations.values, limit_array)


def select_demonstrations(
    demonstrations: DemonstrationSet,
    *,
    normalization: str = "none",
    reduction: str = "columns",
    dissimilarity: str = "dtw",
    mapping: str = "sum",
    filter: str = "zscore",
    alpha: float = 0.5,
    limits: Mapping[str, Sequence[float]] | None = None,
    band: int | None = None,
    n_jobs: int = -1,
) -> Selection:
    """DMF as a demonstration selector: discard the demonstrations unlike the others.

    normalize each -> reduce each to a series -> R x R dissimilarity -> V per demonstration -> filter.
    """
    settings = _settings(normalization, dissimilarity, mapping, filter, alpha, band, reduction=reduction)
    choose(REDUCTIONS, "reduction", reduction)
    if len(demonstrations) < 2:
        raise SettingsError(f"demonstration selection needs at least 2 demonstrations, not {len(demonstrations)}")
    normalized = _normalized(demonstrations, normalization, limits)
    series = [call("reduction", reduction, v) for v in normalized]
    widths = sorted({s.shape[1] for s in series})
    if len(widths) > 1:
        raise stage_error("reduction", reduction, f"returned series of different widths {widths}")
    matrix = call("dissimilarity", dissimilarity, series, band=band, n_jobs=n_jobs)
    scores, embedding = call("mapping", mapping, matrix)
    # A dissimilarity is at most about the largest |entry| of the series, which the reduction of |values|
    # bounds: a sum over n terms of magnitude m can be off by rounding of n * m, even where it cancels to 0.
    magnitude = max(float(np.abs(call("reduction", reduction, np.abs(v))).max()) for v in normalized)
    z, discard, degenerate = _filtered(filter, scores, embedding, alpha, len(demonstrations) * magnitude)
    return Selection(
        "demonstrations", demonstrations.names, matrix, scores, z, discard, settings, embedding, degenerate
    )


def select_features(
    demonstrations: DemonstrationSet,
    *,
    normalization: str = "none",
    dissimilarity: str = "dtw",
    mapping: str = "sum",
    filter: str = "zscore",
    alpha: float = 0.5,
    limits: Mapping[str, Sequence[float]] | None = None,
    band: int | None = None,
    n_jobs: int = -1,
    matrices: np.ndarray | None = None,
) -> Selection:
    """DMF as a feature selector: discard the features that vary most between demonstrations.

    normalize -> one R x R DTW matrix per feature -> V_total = sum of all its entries (eq. 10) -> filter
    across features. ``matrices`` (shape (n_features, R, R)), when given, are those matrices already computed
    with these settings (:func:`dmf` passes what demonstration selection computed).
    """
    settings = _settings(normalization, dissimilarity, mapping, filter, alpha, band)
    if mapping != "sum":
        raise SettingsError(
            f"feature selection maps each feature's matrix by its sum; mapping {mapping!r} "
            "applies to demonstration selection only"
        )
    normalized = _normalized(demonstrations, normalization, limits)
    if matrices is None:
        matrices = np.stack(
            [
                call("dissimilarity", dissimilarity, [v[:, [f]] for v in normalized], band=band, n_jobs=n_jobs)
                for f in range(len(demonstrations.feature_names))
            ]
        )
    scores = matrices.sum(axis=(1, 2))
    magnitude = max(float(np.abs(v).max()) for v in normalized)
    z, discard, degenerate = _filtered(filter, scores, None, alpha, len(demonstrations) ** 2 * magnitude)
    return Selection(
        "features", demonstrations.feature_names, matrices, scores, z, discard, settings, degenerate=degenerate
    )


# Normalizations of each demonstration on its own: a demonstration's normalized values do not depend on which
# others are in the set (whole-experiment's do).
_PER_DEMONSTRATION = ("none", "minmax", "standardize", "physical")


def _shared_matrix(
    chosen: Selection | None, demonstrations: DemonstrationSet, normalization: str, reduction: str
) -> np.ndarray | None:
    """The feature selector's one matrix, shape (1, R_kept, R_kept), when demonstration selection computed it.

    With a single feature, a per-demonstration normalization and a reduction that leaves one column as it is,
    demonstration selection compared exactly the series feature selection compares: the kept rows and columns
    of its matrix are that matrix, and computing it again would double the command's DTW work.
    """
    if (
        chosen is None
        or len(demonstrations.feature_names) != 1
        or normalization not in _PER_DEMONSTRATION
        or reduction not in ("columns", "none")
    ):
        return None
    kept = np.array(chosen.kept_indices)
    return chosen.distance_matrices[np.ix_(kept, kept)][None]


def dmf(
    demonstrations: DemonstrationSet,
    *,
    demonstration_selection: bool = True,
    feature_selection: bool = True,
    normalization: str = "none",
    reduction: str = "columns",
    dissimilarity: str = "dtw",
    mapping: str = "sum",
    filter: str = "zscore",
    alpha: float = 0.5,
    limits: Mapping[str, Sequence[float]] | None = None,
    band: int | None = None,
    n_jobs: int = -1,
) -> DMFResult:
    """Demonstration selection on all demonstrations, then feature selection on the raw data of the kept ones."""
    common: dict[str, Any] = dict(
        normalization=normalization,
        dissimilarity=dissimilarity,
        filter=filter,
        alpha=alpha,
        limits=limits,
        band=band,
        n_jobs=n_jobs,
    )
    settings = _settings(normalization, dissimilarity, mapping, filter, alpha, band, reduction=reduction)
    choose(REDUCTIONS, "reduction", reduction)
    chosen_demonstrations = None
    kept = demonstrations
    # Overflow in huge values is not silent: _usable refuses a result that is not finite.
    with np.errstate(all="ignore"):
        if demonstration_selection:
            chosen_demonstrations = _usable(
                select_demonstrations(demonstrations, reduction=reduction, mapping=mapping, **common)
            )
            kept = demonstrations.subset(chosen_demonstrations.kept_indices)
        chosen_features = None
        if feature_selection:
            chosen_features = _usable(
                select_features(
                    kept,
                    **common,
                    matrices=_shared_matrix(chosen_demonstrations, demonstrations, normalization, reduction),
                )
            )
            kept = kept.select_features(chosen_features.kept)
    return DMFResult(chosen_demonstrations, chosen_features, kept, settings)


def _usable(selection: Selection) -> Selection:
    """The selection, unless its numbers overflowed or it discarded everything (nothing would be left)."""
    numbers = (selection.distance_matrices, selection.scores, selection.zscores)
    if not all(np.all(np.isfinite(array)) for array in numbers):
        raise SettingsError(
            f"the {selection.kind} selection overflowed: the values are too large for its sums "
            "of distances; rescale them (smaller units) and select again"
        )
    if not selection.kept:
        settings = selection.settings
        raise SettingsError(
            f"the {selection.kind} selection ({settings['filter']}, alpha {settings['alpha']:g}) "
            f"discarded every one of the {len(selection.names)} {selection.kind}; nothing is left"
        )
    return selection
