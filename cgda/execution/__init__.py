"""Execution: find a joint motion whose features reproduce a goal feature trajectory, with CMA-ES.

The robot is reached only through small protocols (:mod:`cgda.execution.environment`; ``robots`` implements
them with Pinocchio kinematics for the search and with PyBullet and a camera for the world), so this package
knows nothing about any robot or simulator.

- :mod:`~cgda.execution.motion`: genes -> waypoints -> a smooth joint trajectory (monotone PCHIP, at rest
  at both ends, never past its knots, so never past the joint limits).
- :mod:`~cgda.execution.search`: the one CMA-ES loop the strategies share (genes in [0, 1], private seeded
  generators, convergence tests) and the checkpoint file.
- :mod:`~cgda.execution.offline`: FTE and IET, which plan the whole motion in the model
  (:func:`execute`);
- :mod:`~cgda.execution.online`: OET, which plans a waypoint at a time from what the robot senses, drives
  it and senses again (:func:`execute_online`).
"""

from cgda.execution.environment import Environment, OnlineEnvironment
from cgda.execution.motion import genes_to_waypoints, waypoints_to_trajectory
from cgda.execution.offline import ONLINE_STRATEGIES, STRATEGIES, execute
from cgda.execution.online import execute_online
from cgda.execution.result import ExecutionResult, WaypointRecord
from cgda.execution.search import population_fitness

__all__ = [
    "ONLINE_STRATEGIES",
    "STRATEGIES",
    "Environment",
    "ExecutionResult",
    "OnlineEnvironment",
    "WaypointRecord",
    "execute",
    "execute_online",
    "genes_to_waypoints",
    "population_fitness",
    "waypoints_to_trajectory",
]
