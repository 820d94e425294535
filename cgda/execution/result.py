"""What an execution returns, whatever the strategy."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cgda._io import read_only


@dataclass(frozen=True)
class WaypointRecord:
    """One waypoint of an online execution (OET): what was sensed, what was planned, what it cost.

    Attributes
    ----------
    sensed_joints : array, shape (J,)
        The arm's joints as read before planning [rad].
    sensed_features : array, shape (F,)
        The goal's features as perceived before planning.
    waypoint : array, shape (J,)
        The plan: the best waypoint found in the model, then driven [rad].
    evaluations : int
        Candidates rolled out in the model for this waypoint.
    fitness : float
        The best candidate's fitness: DTW of the features perceived so far followed by its predicted segment
        to the goal's prefix (for the last waypoint, both ends held: :mod:`cgda.execution.online`).
    perceived_fitness : float
        After driving it: DTW of the features perceived so far to the same prefix of the goal.
    goal_points : int
        The length of that prefix.
    stop_reason : str
        Why the search for this waypoint ended.
    unseen : int
        Of the goal's features at the samples driven for this waypoint, how many the robot did not see (the
        environment's ``seen``): those are the model's prediction of that sample, not measurements.
    """

    sensed_joints: np.ndarray
    sensed_features: np.ndarray
    waypoint: np.ndarray
    evaluations: int
    fitness: float
    perceived_fitness: float
    goal_points: int
    stop_reason: str
    unseen: int = 0

    def __post_init__(self) -> None:
        for name in ("sensed_joints", "sensed_features", "waypoint"):
            object.__setattr__(self, name, read_only(getattr(self, name)))

    def to_dict(self) -> dict:
        return {
            "sensed_joints": self.sensed_joints.tolist(),
            "sensed_features": self.sensed_features.tolist(),
            "waypoint": self.waypoint.tolist(),
            "evaluations": int(self.evaluations),
            "fitness": float(self.fitness),
            "perceived_fitness": float(self.perceived_fitness),
            "goal_points": int(self.goal_points),
            "stop_reason": self.stop_reason,
            "unseen": int(self.unseen),
        }


@dataclass(frozen=True)
class ExecutionResult:
    """The best motion found and how the search went.

    Attributes
    ----------
    strategy : str
        ``"fte"``, ``"iet"`` or ``"oet"``.
    feature_names : tuple of str, length F
        The goal's features, the columns of ``best_features``.
    best_waypoints : array, shape (W, J)
        [rad]. For an IET run stopped before its last stage, the waypoints not evolved yet hold the last
        evolved pose. For OET, the waypoints driven.
    best_trajectory : array, shape (n_steps, J)
        [rad], n_steps = W * steps_per_segment + 1. For OET, the joints commanded, segment by segment.
    best_features : array, shape (n_steps, F)
        What the environment predicted for ``best_trajectory``; for OET, what was perceived while driving it.
    best_fitness : float
        DTW cost of ``best_features`` to the whole goal.
    evaluations : int
        Candidates rolled out, the final completion of an unfinished IET run included.
    history : array, shape (n_generations, 2)
        After each generation: evaluations so far, and the best fitness so far of the current stage
        (in IET, a prefix of the motion against a prefix of the goal).
    stages : array of int, shape (n_generations,)
        The stage each generation belonged to (all 0 for FTE).
    settings : dict
        The keyword arguments of :func:`execute`, resolved (the population and the stage budget).
    stop_reason : str
        ``"target"``, ``"budget"`` or ``"converged: <CMA-ES criteria>"`` (for OET, the last waypoint's).
    waypoint_log : tuple of WaypointRecord
        OET only, one per waypoint driven; empty for FTE and IET.
    """

    strategy: str
    feature_names: tuple[str, ...]
    best_waypoints: np.ndarray
    best_trajectory: np.ndarray
    best_features: np.ndarray
    best_fitness: float
    evaluations: int
    history: np.ndarray
    stages: np.ndarray
    settings: dict
    stop_reason: str
    waypoint_log: tuple[WaypointRecord, ...] = field(default=())

    def __post_init__(self) -> None:
        for name in ("best_waypoints", "best_trajectory", "best_features", "history"):
            object.__setattr__(self, name, read_only(getattr(self, name)))
        object.__setattr__(self, "stages", read_only(self.stages, int))
        object.__setattr__(self, "feature_names", tuple(self.feature_names))
        object.__setattr__(self, "waypoint_log", tuple(self.waypoint_log))

    @classmethod
    def from_dict(cls, data: dict) -> ExecutionResult:
        """The result :meth:`to_dict` gave."""
        data = dict(data)
        log = tuple(WaypointRecord(**record) for record in data.pop("waypoints", ()))
        return cls(**data, waypoint_log=log)

    def to_dict(self) -> dict:
        """Everything as JSON-ready Python values (lists, not arrays)."""
        return {
            "strategy": self.strategy,
            "feature_names": list(self.feature_names),
            "best_fitness": float(self.best_fitness),
            "evaluations": int(self.evaluations),
            "stop_reason": self.stop_reason,
            "settings": dict(self.settings),
            "best_waypoints": self.best_waypoints.tolist(),
            "best_trajectory": self.best_trajectory.tolist(),
            "best_features": self.best_features.tolist(),
            "history": self.history.tolist(),
            "stages": self.stages.tolist(),
            "waypoints": [record.to_dict() for record in self.waypoint_log],
        }
