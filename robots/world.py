"""What a task supplies to the shared machinery: :class:`TaskWorld`, and :class:`Perturbation`.

:mod:`robots.teach` (recording a taught set), :mod:`robots.kinematic` (the search's prediction) and
:mod:`robots.sensed` (verification under physics, offline and online) are written once, for every task, against
the hooks below: the task's scene, its scripted teacher and how the teacher's hand moves the objects, how the
camera's frames become features, the features of a held object's path (the kinematic prediction) and of the
simulator's state (the truth), the robot's start and grasp, and the outcome and its success criterion. A task
subclasses :class:`robots.tasks.base.SimulatedTask`, which adds the runner's :class:`cgda.tasks.Task` methods.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from cgda.errors import SettingsError
from cgda.tasks import Task, get_task
from robots.humanoid import MODELS
from robots.perception import Seen, seen_as_scene
from robots.simulation import GRIP_FORCE


@dataclass(frozen=True)
class Perturbation:
    """A change of the world under the robot, at a moment of its motion (the executor is not told).

    Attributes
    ----------
    frame : int
        The motion's sample (counted from 1, 40 ms apart) before whose physics it happens.
    settings : dict
        The experiment's ``[perturb]`` keys (each task reads its own).
    seed : int
        What the task draws follows it.
    """

    frame: int
    settings: Mapping = field(default_factory=dict)
    seed: int = 0


class TaskWorld(Task):
    """A task played in the PyBullet world by the humanoid (see the module's description).

    Class attributes, besides :class:`cgda.tasks.Task`'s
    ----------------------------------------------------
    units : dict of str to str
        Every feature's unit (``"m"``, ``"%"``), written into a taught set's metadata.
    robots : tuple of str
        Every humanoid :data:`robots.humanoid.MODELS` builds: each can perform a task of the PyBullet world.
    default_robot : str
        The robot when a configuration names none (one of ``robots``).
    held_object : str
        The scene's body the robot holds while it executes the task.
    lets_go : bool
        Whether the robot lets go of it after the motion (and it falls and settles) before withdrawing its arm.
    evolved_joints : tuple of int
        The arm joints the search moves (indices into the arm's joints, shoulder to wrist).
    reach : float
        How far beyond the robot's grasp point the held object's centre is [m] (:class:`robots.humanoid.Humanoid`).
    grip_force : float
        The most the grasp's fixed constraint pulls with [N] (:meth:`robots.simulation.Simulation.hold`), at
        most: the grip's friction may be less.
    kinesthetic : bool
        Whether the teacher guides the robot's own arm, the held object in its hand, so that the robot holds it
        while it is taught: teaching's world is then acting (``Simulation(..., acting=True)``, the fingers close
        on it). False: a person's hand carries the objects (:meth:`robots.simulation.Simulation.carry`).
    truth_columns : tuple of str
        The columns of the simulator's ground truth written beside a taught set.
    """

    units: Mapping[str, str]
    robots: tuple[str, ...] = tuple(MODELS)
    default_robot: str = "talos"
    held_object: str
    lets_go: bool
    evolved_joints: tuple[int, ...]
    reach: float = 0.0
    grip_force: float = GRIP_FORCE
    kinesthetic: bool = False
    truth_columns: tuple[str, ...]

    # ------------------------------------------------------------------ the world

    @abstractmethod
    def scene(self):
        """A new scene: ``posture`` (joint overrides for the robot to see it) and ``build(simulation)``."""

    def world_scene(self, world: Mapping | None = None):
        """The scene of the task's ``[world]`` values ``world`` (a dict as :attr:`world_schema` dumps it), the
        one teaching, the kinematic prediction and the physical verification all use; None for the defaults.

        By default :meth:`scene` (a task without a :attr:`world_schema` has no values to take); a task with one
        overrides this, so that its prediction's geometry (table, blocks, board) is the physical scene's.
        """
        if world is not None and self.world_schema is None:
            raise SettingsError(f"the task {self.name!r} has no [world] settings")
        return self.scene()

    def reset_world(self, simulation, scene) -> None:
        """Put the scene's objects back where a verification starts them (the held one is placed by the hand)."""

    def held_pose(self, held_start: np.ndarray, hand: np.ndarray) -> np.ndarray:
        """The held object's pose (4, 4) when it is handed to the robot, its centre at ``held_start`` (3,) [m],
        the grasp frame at ``hand`` (4, 4): by default square to the world (a block on the table); a tool is
        handed turned as the hand is, its handle between the fingers."""
        pose = np.eye(4)
        pose[:3, 3] = held_start
        return pose

    def let_go(self, scene, features: np.ndarray) -> np.ndarray:
        """The prediction's final features (F,) once the robot let go of the held object (for a task that
        :attr:`lets_go`) and it came to rest: by default as they are."""
        return features

    def after_step(self, simulation, scene, state: dict) -> None:
        """Called after every physics step of teaching and verification (to mark what the held tool touched, say).

        ``state`` is the task's own per-run memory, emptied when a run starts.
        """

    def show_state(self, simulation, scene, state: dict) -> None:
        """Make the world show the task's ``state`` again (after the physics was restored to a snapshot)."""

    def perturb(self, simulation, scene, state: dict, perturbation: Perturbation) -> dict:
        """Change the world now, as ``perturbation`` says (the simulation carries it out over the next steps,
        through :meth:`after_step` and ``state``); what was done, JSON-ready, for the report."""
        raise SettingsError(f"the task {self.name!r} has no perturbation")

    def rebased(self, scene, sensed: np.ndarray, perceived: np.ndarray):
        """The scene as the robot perceives it now, for its model to plan from (by default: as it was set up).

        ``sensed`` (n_frames, R) are the raw measurements of the run so far (:meth:`perception`), ``perceived``
        (F,) the features now.
        """
        return scene

    def rebased_goal(
        self,
        goal_values: np.ndarray,
        goal_names: tuple[str, ...],
        feature_names: tuple[str, ...],
        start: np.ndarray,
        perceived: np.ndarray,
    ) -> np.ndarray:
        """The goal (K, len(goal_names)) as it reads in the world perceived now, ``perceived`` (F,) of
        ``feature_names``, where ``start`` (F,) was perceived when the motion began (by default: as it is)."""
        return goal_values

    # ------------------------------------------------------------------ teaching

    @abstractmethod
    def motions(self, scene, rngs: list[np.random.Generator], wrong: set[int], rng: np.random.Generator) -> list:
        """The scripted teacher's demonstrations (:class:`robots.teachers.Motion`), ``wrong`` the incorrect ones."""

    @abstractmethod
    def show(self, simulation, scene, motion, step: int) -> None:
        """Before the physics runs to sample ``step``: the teacher's hand takes, carries or lets go of objects."""

    # ------------------------------------------------------------------ sensing

    @abstractmethod
    def perception(self, scene, robot_in_view: bool = False):
        """A perceiver with ``sense(frame) -> (R,)``: one frame's raw measurements (NaN where hidden);
        ``robot_in_view`` for the robot's own sensing as it acts (its hand and what it holds in view), False
        for teaching."""

    @abstractmethod
    def track(self, sensed: np.ndarray, name: str) -> np.ndarray:
        """Raw measurements (n_steps, R) -> features (n_steps, F), filling what a frame missed."""

    def seen(self, sensed: np.ndarray) -> Seen:
        """Which features and objects each frame saw, from the raw measurements (n_steps, R): by default an object
        ``scene`` seen where all of a frame's measurements are finite, and every feature with it."""
        return seen_as_scene(sensed, tuple(self.feature_names))

    @abstractmethod
    def truth(self, simulation, scene, state: dict) -> np.ndarray:
        """The simulator's ground truth now, shape (len(truth_columns),)."""

    @abstractmethod
    def true_features(self, truth: np.ndarray) -> np.ndarray:
        """Ground-truth rows (..., len(truth_columns)) -> the features they mean (..., F)."""

    # ------------------------------------------------------------------ the robot

    @abstractmethod
    def start(self, humanoid, scene, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(arm pose to start the reach from (n_arm,), held object's start (3,) [m], arm pose to withdraw to
        (n_arm,) or None for the start pose)."""

    def search_box(
        self, humanoid, scene, arm_start: np.ndarray, evolved: np.ndarray, lower: np.ndarray, upper: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The evolved joints' search bounds (J,) [rad], within ``lower`` and ``upper`` (the URDF's limits and
        the span around the start): by default those. ``arm_start`` (n_arm,) is the whole arm at the start,
        ``evolved`` (J,) the evolved joints' indices in it."""
        return lower, upper

    def withdrawal(self, setup, arm: np.ndarray) -> list[np.ndarray]:
        """The whole-arm poses (n_arm,) the arm passes through from ``arm``, where the motion left it, to withdraw:
        by default straight to ``setup.arm_withdrawn``."""
        return [setup.arm_withdrawn]

    @abstractmethod
    def kinematic_features(self, scene, grasp_path: np.ndarray, hand: tuple | None = None) -> np.ndarray:
        """The kinematic prediction: grasp-point paths (..., n_steps, 3) [m] -> features (..., n_steps, F),
        with what the world does to the held object (what stops it, what it pushes).

        ``hand`` is the holding hand: (grasp-frame poses (..., n_steps, 4, 4), the corners of its collision hull
        in the grasp frame (m, 3) [m], its grasp-frame pose at the start (4, 4), where it took the object as it
        stood); None for no robot hand (a person's)."""

    @abstractmethod
    def outcome(self, perceived: np.ndarray, true: np.ndarray, predicted: np.ndarray) -> dict:
        """The task's result from the final features (F,) as the camera perceived them after the robot withdrew,
        as the simulator has them, and as the kinematics predicted them."""

    def advance(self, simulation, scene, state: dict, steps: int) -> None:
        """Run the physics ``steps`` time steps, with :meth:`after_step` after each."""
        for _ in range(steps):
            simulation.step()
            self.after_step(simulation, scene, state)


def task_world(task: TaskWorld | str) -> TaskWorld:
    """``task``, or the registered task of that name, as a task of the simulated world.

    Raises
    ------
    UnknownChoiceError
        For a name no installed package registers.
    SettingsError
        For a registered task that is not played in the simulated world.
    """
    found = get_task(task) if isinstance(task, str) else task
    if not isinstance(found, TaskWorld):
        raise SettingsError(f"the task {found.name!r} is not one of the simulated humanoid's (robots.world.TaskWorld)")
    return found
