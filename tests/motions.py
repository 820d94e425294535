"""What the physical tests share: a person handing the robot an object, and an arm motion along a polyline."""

from __future__ import annotations

import numpy as np

from robots.kinematic import reach
from robots.simulation import Grasp, Simulation


def handed(simulation: Simulation, name: str, where: np.ndarray) -> Grasp:
    """A person holds object ``name`` at ``where`` (3,) [m] while the robot's fingers close on it, then lets go."""
    simulation.set_position(name, where)
    simulation.carry(name, where)
    grasp = simulation.hold(name)
    simulation.put_down(name)
    return grasp


def straight_line(setup, points: np.ndarray, samples: int) -> np.ndarray:
    """Evolved-joint trajectory (samples, J) [rad] whose grasp point follows the polyline ``points`` (k, 3)."""
    s = np.linspace(0.0, 1.0, samples)
    knots = np.linspace(0.0, 1.0, len(points))
    targets = np.stack([np.interp(s, knots, points[:, axis]) for axis in range(3)], axis=1)
    arm, rows = setup.arm_start, []
    for target in targets:
        arm = reach(setup.humanoid, target, arm, setup.evolved)
        rows.append(arm[setup.evolved])
    return np.array(rows)
