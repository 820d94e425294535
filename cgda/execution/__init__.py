"""Execution: find a joint motion whose features reproduce a goal feature trajectory, with CMA-ES.

The robot is reached only through small protocols (:mod:`cgda.execution.environment`; ``robots`` implements
them with Pinocchio kinematics for the search and with PyBullet and a camera for the world), so this package
knows nothing about any robot or simulator.

- :mod:`~cgda.execution.motion`: genes -> waypoints -> a smooth joint trajectory (monotone PCHIP, at rest
  at both ends, never past its knots, so never past the joint limits).
- :mod:`~cgda.execution.search`: the one CMA-ES loop the strategies share (genes in [0, 1], private seeded
  generators, convergence tests) and the state a run resumes from;
- :mod:`~cgda.execution.settings`: the one settings object of a search, and the callbacks (progress, the
  checkpoint) its caller hands it: the execution writes no file and prints nothing;
- :mod:`~cgda.execution.strategies`: the strategies by name (FTE, IET, OET and any registered);
- :mod:`~cgda.execution.offline`: FTE and IET, which plan the whole motion in the model
  (:func:`execute`);
- :mod:`~cgda.execution.online`: OET, which plans a waypoint at a time from what the robot senses, drives
  it and senses again (:func:`execute_online`).
"""

from cgda.execution.environment import Environment, OnlineEnvironment
from cgda.execution.motion import genes_to_waypoints, waypoints_to_trajectory
from cgda.execution.offline import execute
from cgda.execution.online import execute_online
from cgda.execution.result import ExecutionResult, WaypointRecord
from cgda.execution.search import population_fitness
from cgda.execution.settings import Checkpointer, Progress, SearchSettings
from cgda.execution.strategies import STRATEGIES, Stage, Strategy, is_online

__all__ = [
    "STRATEGIES",
    "Checkpointer",
    "Environment",
    "ExecutionResult",
    "OnlineEnvironment",
    "Progress",
    "SearchSettings",
    "Stage",
    "Strategy",
    "WaypointRecord",
    "execute",
    "execute_online",
    "genes_to_waypoints",
    "is_online",
    "population_fitness",
    "waypoints_to_trajectory",
]
