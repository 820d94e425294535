"""What every task's scene shares: the floor the robot stands on, and what a scene is.

A scene (in its task's package: ``robots/tasks/<task>/scene.py``) is geometry, colours and the posture the robot
stands in to see it (head pitched and turned towards the workspace); its ``build`` adds its objects to a
:class:`robots.simulation.Simulation`. Positions are in the robot's base frame (Talos: the pelvis, x forward,
y left, z up) [m]; Talos's soles are at z = -1.019 m in half-sitting.
"""

from __future__ import annotations

from typing import Protocol

from robots.simulation import Simulation

FLOOR = -1.019  # [m] Talos's soles in half-sitting
FLOOR_GREY = (0.42, 0.42, 0.45, 1.0)


class Scene(Protocol):
    """A task's world: ``posture`` (joint name to angle [rad], for the robot to see it) and ``build``."""

    @property
    def posture(self) -> dict: ...

    def build(self, simulation: Simulation) -> None:
        """Add the scene's bodies to ``simulation``."""


def add_floor(simulation: Simulation) -> None:
    """Add the floor under the robot's soles (static, grey), which the robot stands on (:meth:`Simulation.ground`)."""
    simulation.add_box("floor", (2.5, 2.5, 0.01), (0.5, 0.0, FLOOR - 0.01), FLOOR_GREY)
    simulation.ground("floor")
