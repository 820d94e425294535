"""The block task's settings an experiment may vary: its ``[world]`` (masses, friction, the table's height, the
blocks' size; the defaults are :class:`.scene.BlockScene`'s) and its ``[perturb]`` (a push of the red block).

``[world]``'s ranges keep the scene inside the head camera's view and the arm's reach: the table top within
5 cm of its 0.9 m, the cubes 4 to 6 cm (the perception's footprint and the teacher's clearances are for those).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from pydantic import Field

from cgda.tasks import TaskSettings
from robots.tasks.block_moving.scene import BLOCK_MASS, FRICTION, BlockScene

DEFAULT = BlockScene()
TABLE_RANGE = 0.05  # [m] the table top within this of its default height


class BlockMasses(TaskSettings):
    """Each block's mass [kg]."""

    red: float = Field(BLOCK_MASS, gt=0.0, le=10.0, description="a mass > 0 and <= 10 [kg]")
    green: float = Field(BLOCK_MASS, gt=0.0, le=10.0, description="a mass > 0 and <= 10 [kg]")


class BlockWorld(TaskSettings):
    """``[world]`` of block moving: ``masses = {red = 0.1, green = 0.1}`` [kg], ``friction`` (the table's and
    the blocks' lateral friction coefficient), ``table_top`` (its height in the robot's frame [m]; the floor is
    at -1.019 m) and ``block_size`` (the cubes' side [m])."""

    masses: BlockMasses = Field(default_factory=BlockMasses)
    friction: float = Field(FRICTION, ge=0.0, le=2.0, description="a friction coefficient from 0 to 2")
    table_top: float = Field(
        DEFAULT.table_top,
        ge=DEFAULT.table_top - TABLE_RANGE,
        le=DEFAULT.table_top + TABLE_RANGE,
        description=f"a height from {DEFAULT.table_top - TABLE_RANGE:g} to {DEFAULT.table_top + TABLE_RANGE:g} [m]",
    )
    block_size: float = Field(DEFAULT.block_size, ge=0.04, le=0.06, description="a side from 0.04 to 0.06 [m]")


class BlockPerturbation(TaskSettings):
    """``[perturb]`` of block moving: the red block is pushed ``displacement`` [m] towards ``direction`` [deg]
    (from +x towards +y; drawn from the seed if left out)."""

    displacement: float = Field(0.06, gt=0.0, description="a finite number > 0 [m]")
    direction: float | None = Field(
        None, description="a finite number [deg]; leave the key out for one drawn from the seed"
    )


def world_scene(world: Mapping) -> BlockScene:
    """The scene of ``[world]`` values (a dict as :class:`BlockWorld` dumps them): the table, the blocks and the
    workspace the blocks move in (its bottom the table's top) moved up or down with the table."""
    values = BlockWorld.model_validate(dict(world))
    lift = values.table_top - DEFAULT.table_top
    (x0, y0, _), (x1, y1, z1) = DEFAULT.workspace
    return dataclasses.replace(
        DEFAULT,
        table_top=values.table_top,
        block_size=values.block_size,
        workspace=((x0, y0, values.table_top), (x1, y1, z1 + lift)),
        red_mass=values.masses.red,
        green_mass=values.masses.green,
        friction=values.friction,
    )
