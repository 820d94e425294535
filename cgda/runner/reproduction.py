"""What a reproduction is (:class:`Reproduction`, its :class:`Trials`) and the registry of them; run by
:mod:`cgda.runner.reproduce`, cgda's own defined in :mod:`cgda.runner.reproductions`."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from cgda.datasets import EXPERIMENTS
from cgda.registry import Registry

FOLDER = EXPERIMENTS / "reproduce"


@dataclass(frozen=True)
class Trials:
    """A part of a reproduction that is no sweep: independent trials, one job each on the engine, recorded as a
    sweep's cells are (``results.jsonl``, one line each, ``--resume`` computing the missing ones).

    Attributes
    ----------
    settings : tuple of dict
        Each trial's settings (JSON-ready); every one runs on every seed.
    function : callable
        ``function(seed, settings) -> dict``: the trial's figures, JSON-ready, merged into its record. A
        module-level function (the engine sends it to a worker by reference).
    seeds : int or None
        A costly part's size: it runs on the first ``seeds`` of the reproduction's chosen seeds only (None: on
        all of them).
    """

    settings: tuple[dict, ...]
    function: Callable[[int, dict], dict]
    seeds: int | None = None

    def seeds_of(self, chosen: Sequence[int]) -> tuple[int, ...]:
        """The seeds this part runs on, of the reproduction's ``chosen`` ones."""
        return tuple(chosen if self.seeds is None else chosen[: self.seeds])


@dataclass(frozen=True)
class Reproduction:
    """A published result to make again.

    Attributes
    ----------
    name : str
        ``cgda reproduce NAME``'s name.
    title : str
    source : str
        The publication whose figures stand beside ours.
    parts : tuple of str
        Its sweep files, by name, in :data:`FOLDER` (``<part>.toml``).
    trials : dict of str to Trials
        Its parts that are no sweep (:class:`Trials`), by name; run after the sweeps.
    analyse : callable
        ``analyse({part: records}) -> figures``: the figures (JSON-ready) from each part's ``results.jsonl``.
    render : callable
        ``render(results) -> markdown``: the body of ``results.md`` from ``results.json``'s content.
    snippets : callable
        ``snippets(results) -> {key: markdown}``: the pieces the documentation cites, by key (see
        :mod:`cgda.runner.publish`).
    files : callable
        ``files(out, records) -> {name: bytes}``: the figures (PNG) ``results.md`` cites; {} for none.
    """

    name: str
    title: str
    source: str
    parts: tuple[str, ...]
    analyse: Callable[[Mapping[str, list[dict]]], dict]
    render: Callable[[Mapping], str]
    snippets: Callable[[Mapping], dict[str, str]]
    files: Callable[[Mapping[str, list[dict]]], dict[str, bytes]] = lambda records: {}
    trials: Mapping[str, Trials] = dataclasses.field(default_factory=dict)

    def sweep_file(self, part: str, folder: Path = FOLDER) -> Path:
        return folder / f"{part}.toml"


# cgda's own, and those of installed distributions (entry points in "cgda.reproductions": robots' recognition).
REPRODUCTIONS: Registry[Reproduction] = Registry("reproduction", "cgda.reproductions")


def register(reproduction: Reproduction) -> Reproduction:
    return REPRODUCTIONS.register(reproduction.name)(reproduction)


def seed_text(seeds: Sequence[int]) -> str:
    if len(seeds) > 1 and list(seeds) == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}-{seeds[-1]}"
    return ", ".join(map(str, seeds))
