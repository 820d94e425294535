"""The paint task's settings an experiment may vary: its ``[world]`` (where the board stands, the brush's
friction; the defaults are :class:`.task.Paint`'s scene) and its ``[perturb]`` (painted squares wiped clean).

``[world]``'s ranges keep the whole wall inside the right hand's reach and the head camera's view: the board
within 5 cm of where it stands, nearer or farther, higher or lower.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from pydantic import Field

from cgda.tasks import TaskSettings
from robots.tasks.paint.scene import BRUSH_FRICTION, PaintScene

BOARD_RANGE = 0.05  # [m] the board within this of where it stands by default


def _float_range(default: float, what: str) -> dict:
    low, high = default - BOARD_RANGE, default + BOARD_RANGE
    return {"ge": low, "le": high, "description": f"{what} from {low:.3f} to {high:.3f} [m]"}


def paint_world(default: PaintScene) -> type[PaintWorldBase]:
    """The ``[world]`` schema of a paint scene whose defaults are ``default``'s."""
    centre = default.wall.centres.mean(axis=0)

    class PaintWorld(PaintWorldBase):
        """``[world]`` of paint: ``board_distance`` (x of the wall's painted plane in the robot's frame [m]),
        ``board_height`` (z of the wall's centre [m]), ``friction`` (the brush's lateral friction coefficient)."""

        board_distance: float = Field(default.wall.x, **_float_range(default.wall.x, "a distance"))
        board_height: float = Field(float(centre[2]), **_float_range(float(centre[2]), "a height"))
        friction: float = Field(BRUSH_FRICTION, ge=0.0, le=2.0, description="a friction coefficient from 0 to 2")

    return PaintWorld


class PaintWorldBase(TaskSettings):
    """What every paint ``[world]`` schema is (:func:`paint_world` makes them)."""


class PaintPerturbation(TaskSettings):
    """``[perturb]`` of paint: this many painted squares are wiped clean."""

    squares: int = Field(3, ge=1, description="an integer >= 1")


def world_scene(default: PaintScene, schema: type[TaskSettings], world: Mapping) -> PaintScene:
    """``default`` with the board moved where ``[world]``'s values (a dict as ``schema`` dumps them) put it, and
    the brush's friction."""
    values = schema.model_validate(dict(world)).model_dump()
    centre = default.wall.centres.mean(axis=0)
    shift = (values["board_distance"] - default.wall.x, 0.0, values["board_height"] - float(centre[2]))
    return dataclasses.replace(default, wall=default.wall.scaled(1.0, shift), brush_friction=values["friction"])
