"""The one CMA-ES loop every strategy runs, and the state that lets a run resume (kept by the caller).

- **Genes** live in [0, 1]. The optimizer itself is unbounded; each generation's genotypes are mapped into
  the box by cma's own bound transformation (:class:`cma.transformations.BoxConstraintsLinQuadTransformation`,
  the identity inside, smooth and periodic outside), applied to the whole population in one call. This is,
  bit for bit, what cma's ``bounds=[0, 1]`` option does candidate by candidate, at a fraction of the cost
  (``tests/test_execution.py`` checks it against that option); the step size is capped at a third of the box,
  as that option caps it.
- **Reproducibility**: each stage's optimizer draws its normal samples from its own generator seeded from
  ``(seed, stage)``, never from numpy's global one. So the optimizer is a function of where it started and what
  it was told: a checkpoint holds only those (data, :meth:`StageSearch.to_data`), and resuming rebuilds it by
  asking and telling it again (:meth:`StageSearch.from_data`), checking that every population it asks is the
  one it had asked; it resumes the same random stream.
- **Restarts** (:meth:`StageSearch.restart`): on a plateau, where every candidate ties (a painted percentage that
  no candidate raises), CMA-ES's selection is blind and its covariance shrinks in some direction until it samples
  only a sliver of the box; a search that has not improved for a while can start afresh from another mean with
  its first step size, keeping its best, on a stream of its own.
- **Stopping**: the caller enforces budgets; :meth:`StageSearch.stop_reason` gives the fitness target and
  CMA-ES's own convergence tests on its step size and covariance (its tests on equal fitness values are off:
  a painted percentage is piecewise constant, and its plateaus are not convergence).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from cgda.dtw import dtw_costs_to
from cgda.errors import InputError
from cgda.execution.settings import Checkpointer

if TYPE_CHECKING:
    import cma
    from cma.transformations import BoxConstraintsLinQuadTransformation

T = TypeVar("T")

# cma's ``bounds`` option caps every coordinate's standard deviation at this fraction of its range.
_MAX_STD = 1.0 / 3.0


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
    return dtw_costs_to(features, goal_values, metric="l1")


class _Normal:
    """Standard normal draws for CMA-ES from a private generator (cma's ``randn`` option), a stream of the
    seed, the stage and the restart alone."""

    def __init__(self, seed: int, stage: int, restart: int = 0):
        # A restart draws from a stream of its own; the first run's stream is the one it always was.
        self.generator = np.random.default_rng(np.random.SeedSequence([seed, stage] + ([restart] if restart else [])))

    def __call__(self, *shape: int) -> np.ndarray:
        return self.generator.standard_normal(shape)


def new_optimizer(
    mean: np.ndarray, sigma0: float, population: int | None, seed: int, stage: int, restart: int = 0
) -> cma.CMAEvolutionStrategy:
    """An unbounded CMA-ES from ``mean`` (N,) in [0, 1] with step ``sigma0``; None population: cma's default;
    ``restart`` > 0: the stage's restart of that number (another random stream)."""
    # Imported here, not with this module: cma imports scipy.stats and matplotlib (3 s), which the processes
    # that import cgda to teach or select, and never search, would pay for nothing.
    import cma

    options = {
        "randn": _Normal(seed, stage, restart),
        "seed": np.nan,
        "maxstd": _MAX_STD,
        # Budget and target are the caller's to enforce; the tests on equal fitness values are off.
        "maxiter": np.inf,
        "maxfevals": np.inf,
        "tolfun": 0.0,
        "tolfunhist": 0.0,
        "tolflatfitness": np.inf,
        "verbose": -9,
        "verb_disp": 0,
        "verb_log": 0,
    }
    if population is not None:
        options["popsize"] = population
    return cma.CMAEvolutionStrategy(mean, sigma0, options)


@dataclass
class StageSearch:
    """One CMA-ES run over genes in [0, 1], and the best candidate it has seen.

    Attributes
    ----------
    optimizer : cma.CMAEvolutionStrategy
    box : BoxConstraintsLinQuadTransformation
        Genotypes -> genes in [0, 1].
    origin : dict
        The arguments of :func:`new_optimizer` the optimizer was made with (``mean``, ``sigma0``, ``population``,
        ``seed``, ``stage``, ``restart``).
    told : list of (array, shape (population, N), array, shape (population,))
        Every population asked since then (genotypes) and the fitness told: with ``origin``, the optimizer.
    best_fitness : float
    best_genes : array, shape (N,), or None before the first generation
    best_features : array, or None
        What the evaluation predicted for the best candidate.
    stalled : int
        Generations since the best fitness last improved (or since the last restart).
    restarts : int
    """

    optimizer: cma.CMAEvolutionStrategy
    box: BoxConstraintsLinQuadTransformation
    origin: dict[str, Any]
    told: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    best_fitness: float = math.inf
    best_genes: np.ndarray | None = None
    best_features: np.ndarray | None = None
    stalled: int = 0
    restarts: int = 0

    @classmethod
    def start(cls, mean: np.ndarray, sigma0: float, population: int | None, seed: int, stage: int) -> StageSearch:
        from cma.transformations import BoxConstraintsLinQuadTransformation

        origin: dict[str, Any] = {
            "mean": mean,
            "sigma0": sigma0,
            "population": population,
            "seed": seed,
            "stage": stage,
            "restart": 0,
        }
        return cls(new_optimizer(**origin), BoxConstraintsLinQuadTransformation([[0.0, 1.0]]), origin)

    @property
    def population(self) -> int:
        return self.optimizer.popsize

    def stop_reason(self, target_fitness: float | None) -> str | None:
        """ "target", "converged: <CMA-ES criteria>", or None to go on (budgets are the caller's)."""
        if target_fitness is not None and self.best_fitness <= target_fitness:
            return "target"
        if self.optimizer.countiter and (criteria := self.optimizer.stop()):
            return "converged: " + ", ".join(sorted(criteria))
        return None

    def generation(self, evaluate: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]) -> None:
        """Ask a population, evaluate it, tell the optimizer.

        ``evaluate`` takes genes (n, N) in [0, 1] and returns their fitness (n,) and predicted features
        (n, ...); the best candidate is kept.
        """
        genotypes = np.asarray(self.optimizer.ask())
        genes = np.asarray(self.box(genotypes.ravel())).reshape(genotypes.shape)
        fitness, features = evaluate(genes)
        self.optimizer.tell(list(genotypes), fitness.tolist())
        self.told.append((genotypes, np.array(fitness, dtype=float)))
        self.stalled = 0 if self._keep_best(genes, fitness, features) else self.stalled + 1

    def consider(self, genes: np.ndarray, evaluate: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]) -> None:
        """Evaluate candidates ``genes`` (n, N) in [0, 1] the optimizer did not ask for (a motion known already),
        and keep the best of them if it beats the best so far; the optimizer is not told."""
        self._keep_best(genes, *evaluate(genes))

    def _keep_best(self, genes: np.ndarray, fitness: np.ndarray, features: np.ndarray) -> bool:
        """Keep the best of candidates ``genes`` (n, N) if it beats the best so far; whether it did."""
        best = int(np.argmin(fitness))
        if fitness[best] >= self.best_fitness:
            return False
        self.best_fitness = float(fitness[best])
        self.best_genes, self.best_features = genes[best], features[best]
        return True

    def restart(self, sigma0: float, seed: int, stage: int, mean: np.ndarray | None = None) -> None:
        """Start CMA-ES afresh with step ``sigma0`` and the same population, on the stage's next restart stream,
        from ``mean`` (N,) in [0, 1] or, without one, from a point drawn evenly over the box (from a stream of the
        stage and the restart: reproducible); the best candidate so far stays the best."""
        if mean is None:
            mean = np.random.default_rng([seed, stage, self.restarts]).uniform(0.0, 1.0, self.optimizer.N)
        self.restarts += 1
        self.origin = {
            "mean": mean,
            "sigma0": sigma0,
            "population": self.population,
            "seed": seed,
            "stage": stage,
            "restart": self.restarts,
        }
        self.optimizer = new_optimizer(**self.origin)
        self.told, self.stalled = [], 0

    def to_data(self) -> dict:
        """The search as a data tree (:mod:`cgda.runner.checkpoint`), for :meth:`from_data`."""
        shape = (len(self.told), self.population, self.optimizer.N)
        return {
            "origin": self.origin,
            "genotypes": np.array([entry[0] for entry in self.told], dtype=float).reshape(shape),
            "fitness": np.array([entry[1] for entry in self.told], dtype=float).reshape(shape[:2]),
            "best_fitness": self.best_fitness,
            "best_genes": self.best_genes,
            "best_features": self.best_features,
            "stalled": self.stalled,
            "restarts": self.restarts,
        }

    @classmethod
    def from_data(cls, data: dict) -> StageSearch:
        """The search :meth:`to_data` saw, its optimizer rebuilt by asking and telling it what it was told; a
        ValueError if what it asks is not what was saved (another version of cma, or a file altered)."""
        from cma.transformations import BoxConstraintsLinQuadTransformation

        saved = data["origin"]
        origin: dict[str, Any] = {
            "mean": np.asarray(saved["mean"], dtype=float),
            "sigma0": float(saved["sigma0"]),
            "population": None if saved["population"] is None else int(saved["population"]),
            "seed": int(saved["seed"]),
            "stage": int(saved["stage"]),
            "restart": int(saved["restart"]),
        }
        search = cls(new_optimizer(**origin), BoxConstraintsLinQuadTransformation([[0.0, 1.0]]), origin)
        genotypes, fitness = np.asarray(data["genotypes"], dtype=float), np.asarray(data["fitness"], dtype=float)
        if genotypes.shape != (len(fitness), search.population, search.optimizer.N) or fitness.ndim != 2:
            raise ValueError(f"its generations have the shapes {genotypes.shape} and {fitness.shape}")
        for asked, told in zip(genotypes, fitness, strict=True):
            again = np.asarray(search.optimizer.ask())
            if not np.array_equal(again, asked):
                raise ValueError("its generations do not replay (made with another version of cma?)")
            search.optimizer.tell(list(again), told.tolist())
            search.told.append((again, told))
        search.best_fitness, search.stalled = float(data["best_fitness"]), int(data["stalled"])
        search.restarts = int(data["restarts"])
        search.best_genes, search.best_features = (
            _array_or_none(data["best_genes"]),
            _array_or_none(data["best_features"]),
        )
        return search


def _array_or_none(value: object) -> np.ndarray | None:
    return None if value is None else np.asarray(value, dtype=float)


class Resumable:
    """A run's state kept by the caller's :class:`~cgda.execution.settings.Checkpointer`, with what it belongs to.

    The state is a data tree (no objects: :mod:`cgda.runner.checkpoint`), saved with the run's ``format``,
    ``settings`` and goal ``digest``; on loading, a state of another format, goal or settings (except those in
    ``resumable``, which may change when a run is resumed) is refused, and so is one its ``restore`` cannot
    rebuild the run from. Without a checkpointer nothing is saved or loaded.
    """

    def __init__(
        self,
        checkpointer: Checkpointer | None,
        format: str,
        settings: dict,
        digest: str,
        *,
        resumable: tuple[str, ...] = (),
    ):
        self.checkpointer, self.format, self.settings, self.digest = checkpointer, format, settings, digest
        self.resumable = resumable

    def save(self, state: dict, force: bool = False) -> None:
        if self.checkpointer is not None:
            content = {"format": self.format, "settings": self.settings, "goal": self.digest, "state": state}
            self.checkpointer.save(content, force)

    def load(self, restore: Callable[[dict], T]) -> T | None:
        """``restore`` of the saved state, after checking it belongs to this run; None if there is none."""
        content = None if self.checkpointer is None else self.checkpointer.load()
        if content is None or self.checkpointer is None:
            return None
        where = self.checkpointer.where
        if not isinstance(content, dict) or content.get("format") != self.format:
            raise InputError(where, "not an execution checkpoint of this version")
        if content.get("goal") != self.digest:
            raise InputError(where, "the checkpoint was made for a different goal")
        saved = content.get("settings")
        if not isinstance(saved, dict) or not isinstance(content.get("state"), dict):
            raise InputError(where, "not an execution checkpoint of this version")
        changed = [
            f"{key}={saved.get(key)!r} (now {value!r})"
            for key, value in self.settings.items()
            if key not in self.resumable and saved.get(key) != value
        ]
        if changed:
            raise InputError(where, f"the checkpoint was made with other settings: {', '.join(changed)}")
        try:
            return restore(content["state"])
        except (KeyError, TypeError, ValueError, IndexError, AttributeError) as error:
            raise InputError(where, f"not an execution checkpoint of this version ({error})") from None
