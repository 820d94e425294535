"""select: DMF on the taught set.

Key: the taught set's key, the ``[select]`` settings DMF takes, the physical limits (where the normalization
uses them). File: ``selection.json`` (the ``cgda select`` JSON).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from cgda._io import atomic_write, read_json_object
from cgda.report import json_text, plot_selection_block
from cgda.runner.cache import Files, step_key
from cgda.runner.config import SelectSection
from cgda.runner.scores import discard_scores
from cgda.runner.steps.base import STEPS, Cell, Hooks, Inputs, Job, Parts, Published, Say
from cgda.runner.steps.teach import Taught
from cgda.selection import dmf
from cgda.tasks import Task, get_task

VERSION = 1
# The [select] settings DMF takes (the others, such as the limits' file, are read here).
SELECT_KEYS = (
    "demonstration_selection",
    "feature_selection",
    "normalization",
    "reduction",
    "dissimilarity",
    "mapping",
    "filter",
    "alpha",
    "band",
)


@dataclass(frozen=True)
class Selected:
    """The selection: the ``cgda select`` JSON (``settings``, and ``demonstrations`` and ``features`` blocks
    for the selectors that ran)."""

    document: dict

    def kept_names(self, taught: Taught) -> tuple[list[str], list[str]]:
        """The names of the demonstrations and features the selection kept."""
        document, demonstrations = self.document, taught.demonstrations
        kept = document["demonstrations"]["kept"] if "demonstrations" in document else list(demonstrations.names)
        features = document["features"]["kept"] if "features" in document else list(demonstrations.feature_names)
        return kept, features


def select_job(taught: Taught, settings: SelectSection, limits: dict | None, n_jobs: int) -> Selected:
    """DMF on the taught set."""
    chosen = {key: getattr(settings, key) for key in SELECT_KEYS}
    return Selected(dmf(taught.demonstrations, **chosen, limits=limits, n_jobs=n_jobs).to_dict())


def limits_used(cell: Cell) -> dict | None:
    """The physical limits {feature: [lo, hi]} where the normalization uses them (so they are in the key only
    then): from the file ``[select] limits`` names, else the task's own."""
    select = cell.config.select
    if select.normalization != "physical":
        return None
    if select.limits is not None:
        return read_json_object(Path(select.limits), 'a JSON object {"feature": [lo, hi], ...}')
    return {name: [float(lo), float(hi)] for name, (lo, hi) in get_task(cell.task).physical_limits.items()}


def select_key(cell: Cell, teach: str) -> str:
    settings = {key: getattr(cell.config.select, key) for key in SELECT_KEYS}
    return step_key("select", VERSION, teach=teach, settings=settings, limits=limits_used(cell))


class SelectStep:
    name = "select"
    version = VERSION
    inputs = ("teach",)

    def key(self, cell: Cell, inputs: Inputs) -> str:
        return select_key(cell, inputs.key("teach"))

    def work(self, cell: Cell, inputs: Inputs, hooks: Hooks) -> Job | Parts:
        return Job(select_job, (inputs.result("teach"), cell.config.select, limits_used(cell), hooks.n_jobs))

    def store(self, result: Selected) -> Files:
        return {"selection.json": json_text(result.document).encode()}

    def load(self, folder: Path) -> Selected:
        return Selected(json.loads((folder / "selection.json").read_text()))

    def publish(self, result: Selected, where: Published) -> None:
        """``selection.json`` and the z-scores' plots, ``zscores-<kind>.png``."""
        document = result.document
        atomic_write(where.out / "selection.json", json_text(document))
        for kind in ("demonstrations", "features"):
            if kind in document:
                figure = plot_selection_block(kind, document[kind], document["settings"])
                atomic_write(where.out / f"zscores-{kind}.png", figure)

    def summary(self, cell: Cell, result: Selected, say: Say) -> None:
        """A line per selector, and a warning for a degenerate one."""
        document = result.document
        for kind in ("demonstrations", "features"):
            if kind in document:
                block = document[kind]
                if block["degenerate"]:
                    say.warn(
                        f"select: warning: {kind}: the scores carry no information (all equal to within rounding, "
                        f"{document['settings']['normalization']} normalization); nothing discarded"
                    )
                say.line(
                    f"select: {kind}: kept {len(block['kept'])} of {len(block['names'])}, discarded "
                    f"{', '.join(block['discarded']) or 'none'}"
                )

    def record(self, result: Selected, inputs: Inputs, task: Task) -> dict:
        """``select``: all of the selection's settings; per selector that ran (``demonstrations``,
        ``features``), its discards against the ground truth (the taught set's incorrect demonstrations, the
        task's irrelevant features), whether it was degenerate, and its names and z-scores."""
        document = result.document
        record: dict = {"select": document["settings"]}
        truth = (("demonstrations", inputs.result("teach").incorrect), ("features", task.irrelevant_features))
        for kind, expected in truth:
            if kind in document:
                block = document[kind]
                record[kind] = {
                    **discard_scores(block["discarded"], expected),
                    "degenerate": block["degenerate"],
                    "names": block["names"],
                    "zscores": block["zscores"],
                }
        return record


STEPS.register("select")(SelectStep())
