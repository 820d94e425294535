"""The block task's world: a table with a red and a green cube on it (the DMF paper's experiment).

A table top at z = -0.12 m is 0.9 m above the floor. The scene is laid out for Talos's right arm and head camera:
every block position is within the grasp point's reach and inside the camera's view (tests check both).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robots.scenes import add_floor
from robots.simulation import Simulation

TABLE_GREY = (0.80, 0.80, 0.76, 1.0)
RED = (0.85, 0.07, 0.07, 1.0)
GREEN = (0.08, 0.70, 0.15, 1.0)
BLOCK_MASS = 0.1  # [kg] a 5 cm cube of wood
FRICTION = 0.6  # every body's lateral friction (PyBullet's default; it multiplies two bodies' at a contact)


@dataclass(frozen=True)
class BlockScene:
    """A table in front of the robot with a red and a green cube on it (the DMF paper's experiment).

    Attributes
    ----------
    posture : dict of joint name to angle [rad]
        Torso leaned forward and head pitched down and turned slightly right, to look at the table.
    table_top : float
        [m] (0.9 m above the floor).
    table_centre : tuple of 2 float
        (x, y) [m].
    table_size : tuple of 2 float
        (depth along x, width along y) [m].
    block_size : float
        Side of each cube [m].
    red_home : tuple of 2 float
        (x, y) where the red block rests [m].
    workspace : tuple of two 3-tuples
        Lower and upper corners of the box the blocks move in [m]: inside the camera's view and the hand's reach.
    red_mass, green_mass : float
        [kg]
    friction : float
        The lateral friction coefficient of the table and both blocks.
    """

    name: str = "block-moving"
    posture: dict = field(default_factory=lambda: {"torso_2_joint": 0.3, "head_1_joint": 0.785, "head_2_joint": -0.3})
    table_top: float = -0.12
    table_centre: tuple[float, float] = (0.62, -0.15)
    table_size: tuple[float, float] = (0.64, 1.0)
    table_thickness: float = 0.04
    block_size: float = 0.05
    red_home: tuple[float, float] = (0.53, -0.19)
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (0.38, -0.40, -0.12),
        (0.68, 0.02, 0.10),
    )
    red_mass: float = BLOCK_MASS
    green_mass: float = BLOCK_MASS
    friction: float = FRICTION

    @property
    def rest_height(self) -> float:
        """z of a block's centre when it rests on the table [m]."""
        return self.table_top + 0.5 * self.block_size

    @property
    def red_start(self) -> np.ndarray:
        """The red block's resting centre, shape (3,) [m]."""
        return np.array([*self.red_home, self.rest_height])

    def build(self, simulation: Simulation) -> None:
        """Add the floor and the table (static), the two blocks (named "red" and "green", dynamic, the green one
        on the red one at its home)."""
        half = 0.5 * self.block_size
        add_floor(simulation)
        simulation.add_box(
            "table",
            (0.5 * self.table_size[0], 0.5 * self.table_size[1], 0.5 * self.table_thickness),
            (*self.table_centre, self.table_top - 0.5 * self.table_thickness),
            TABLE_GREY,
            friction=self.friction,
        )
        simulation.add_box("red", (half, half, half), self.red_start, RED, mass=self.red_mass, friction=self.friction)
        simulation.add_box(
            "green",
            (half, half, half),
            self.red_start + [0.0, 0.0, self.block_size],
            GREEN,
            mass=self.green_mass,
            friction=self.friction,
        )
