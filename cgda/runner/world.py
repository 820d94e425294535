"""A task's world as a cell runs in it: the ``[world]`` values, with ``[world.randomize]``'s drawn from the seed.

``[world]`` holds the keys of the task's :attr:`~cgda.tasks.Task.world_schema` (its defaults: the world as the
task builds it without a configuration); ``[world.randomize]`` maps any number of it (a dotted key for one in a
table, ``masses.green``) to a range ``[lo, hi]``, drawn uniformly for each seed (domain randomization)::

    [world]
    friction = 0.6
    [world.randomize]
    masses.green = [0.05, 0.3]
    friction = [0.4, 1.0]

The draws are a function of the seed alone (``numpy.random.default_rng([seed, WORLD_STREAM])``, one number per
randomized key in sorted order), so a cell's world is repeated exactly from its configuration.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

import numpy as np
from pydantic import BaseModel

# The seed's stream for the world's draws: apart from the teacher's, the start's and the perturbation's.
WORLD_STREAM = 19


def flat_keys(table: Mapping, prefix: str = "") -> dict[str, Any]:
    """A nested table's values as ``{dotted.key: value}`` (``{"masses": {"green": x}}`` -> ``{"masses.green": x}``)."""
    flat: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flat_keys(value, name + "."))
        else:
            flat[name] = value
    return flat


def set_dotted(table: dict, dotted: str, value: object) -> None:
    """Set ``table[a][b] = value`` for ``dotted`` = ``"a.b"`` (making the tables on the way)."""
    *parents, last = dotted.split(".")
    for part in parents:
        table = table.setdefault(part, {})
        if not isinstance(table, dict):
            raise KeyError(dotted)
    table[last] = value


def number_keys(schema: type[BaseModel], prefix: str = "") -> dict[str, Any]:
    """The number fields of ``schema`` (in its tables too) as ``{dotted.key: field}``: what may be randomized."""
    found: dict[str, Any] = {}
    for name, field in schema.model_fields.items():
        annotation = field.annotation
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            found.update(number_keys(annotation, f"{prefix}{name}."))
        elif annotation is float:
            found[f"{prefix}{name}"] = field
    return found


def drawn_world(values: Mapping, randomize: Mapping[str, list], seed: int) -> dict:
    """``values`` (the ``[world]`` dict) with each key of ``randomize`` (dotted, to ``[lo, hi]``) drawn uniformly
    from the seed's stream :data:`WORLD_STREAM`, in sorted key order."""
    world = copy.deepcopy(dict(values))
    rng = np.random.default_rng([seed, WORLD_STREAM])
    for dotted in sorted(randomize):
        low, high = randomize[dotted]
        set_dotted(world, dotted, float(rng.uniform(low, high)))
    return world


def world_values(config: Any) -> dict | None:
    """The task's world a cell of ``config`` (a :class:`cgda.runner.config.Experiment`: not imported, as that
    module imports this one) runs in: ``[world]``'s values, the randomized ones drawn from the
    cell's seed; None for a task without a world schema."""
    from cgda.tasks import get_task

    if get_task(config.teach.task).world_schema is None:
        return None
    return drawn_world(config.world.task_values(), config.world.randomize, config.experiment.seed)


def cell_world(config: Any) -> dict | None:
    """:func:`world_values`, or None where they are the task's defaults (nothing set, nothing randomized): the
    task then builds its world as it does without a configuration, and the steps' keys are those of a run
    without a ``[world]``."""
    from cgda.tasks import get_task

    schema = get_task(config.teach.task).world_schema
    values = world_values(config)
    if schema is None or values is None or (not config.world.randomize and values == schema().model_dump()):
        return None
    return values


def world_report(config: Any) -> dict | None:
    """What a report says of the world: ``values`` (as the cell ran in them) and ``randomized`` (the ranges drawn
    from, ``{dotted key: [lo, hi]}``); None for a task without a world schema."""
    values = world_values(config)
    return None if values is None else {"values": values, "randomized": dict(config.world.randomize)}
