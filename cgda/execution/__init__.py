"""Execution: find a joint motion whose features reproduce a goal feature trajectory, with CMA-ES.

The robot is reached only through small protocols (:mod:`cgda.execution.environment`; ``robots`` implements
them with Pinocchio kinematics for the search and with PyBullet and a camera for the world), so this package
knows nothing about any robot or simulator.

- :mod:`~cgda.execution.motion`: genes -> waypoints -> a smooth joint trajectory (monotone PCHIP, at rest
  at both ends, never past its knots, so never past the joint limits).
- :mod:`~cgda.execution.search`: the one CMA-ES loop the strategies share (genes in [0, 1], private seeded
  generators, convergence tests) and the checkpoint file.
- :mod:`~cgda.execution.offline`: FTE and IET, which plan the whole motion in the model.
"""

from cgda.execution.environment import Environment
from cgda.execution.motion import genes_to_waypoints, waypoints_to_trajectory
from cgda.execution.offline import STRATEGIES, ExecutionResult, execute
from cgda.execution.search import population_fitness

__all__ = ["STRATEGIES", "Environment", "ExecutionResult", "execute", "genes_to_waypoints", "population_fitness",
           "waypoints_to_trajectory"]
