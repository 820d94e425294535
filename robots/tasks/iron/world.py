"""The ironing task's settings an experiment may vary: its ``[world]`` (the iron's mass, the board cover's
friction; the defaults are :class:`.scene.IronScene`'s) and its ``[perturb]`` (the board raised or lowered).

``[world]``'s ranges stay where the robot's grip holds the iron pressed on the board (a 0.5 to 1.3 kg iron, with
friction up to 1: the fingers' friction on its handle holds about 19 N on Talos, and a 1.4 kg iron pressed and
slid with friction 1 slips, measured by the contact model's identification) and the stroke still slides
(friction up to 1).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from pydantic import Field

from cgda.tasks import TaskSettings
from robots.tasks.iron.scene import BOARD_FRICTION, IRON_MASS, IronScene

RISE_RANGE = 0.04  # [m] the board moved at most this up or down: the iron stays within the search's box


class IronWorld(TaskSettings):
    """``[world]`` of iron: ``iron_mass`` [kg] and ``friction`` (the board cover's lateral friction coefficient;
    PyBullet multiplies it by the iron's, 1)."""

    iron_mass: float = Field(IRON_MASS, ge=0.5, le=1.3, description="a mass from 0.5 to 1.3 [kg]")
    friction: float = Field(BOARD_FRICTION, ge=0.0, le=1.0, description="a friction coefficient from 0 to 1")


class IronPerturbation(TaskSettings):
    """``[perturb]`` of iron: someone moves the board (with the cloth on it) up by ``board_rise`` [m], down where
    it is negative."""

    board_rise: float = Field(
        0.02,
        ge=-RISE_RANGE,
        le=RISE_RANGE,
        description=f"a height from {-RISE_RANGE:g} to {RISE_RANGE:g} [m], negative: lowered",
    )


def world_scene(world: Mapping) -> IronScene:
    """The scene of ``[world]`` values (a dict as :class:`IronWorld` dumps them)."""
    values = IronWorld.model_validate(dict(world))
    return dataclasses.replace(IronScene(), iron_mass=values.iron_mass, board_friction=values.friction)
