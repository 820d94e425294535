"""A small library of block actions that share the 13 block features, taught through the head camera.

Three things a person does with the red and the green block of :class:`.scene.BlockScene`:

- ``"green-onto-red"``: the green block is lifted onto the red one (:class:`.teacher.BlockTeacher`'s
  correct demonstration);
- ``"green-beside-red"``: the green block is lifted and set down on the table beside the red one, a quarter
  turn round it from where it started (counter-clockwise seen from above), 7 to 9 cm from it centre to centre;
- ``"red-pushed-away"``: the red block is slid 10 to 15 cm along the table, away from the green block, which
  stays where it is.

All three start from the same layout (the red block at its home, the green one on the table 9 to 14 cm from
it, as BlockTeacher's) and take 3 to 6 s with pauses before and after, so that only what the action does to
the blocks tells them apart, not where they start or how long it takes.

The green block starts on one side of the red one (the robot's left by default), within a sector of directions
rather than from all round it: the lab's recognizer compares all 13 features, and the green block's position
(x2, y2) and the differences (x1-x2, y1-y2) carry the start layout, which three demonstrations per action cannot
average out when it varies all round. On the true paths (12 libraries of 3 demonstrations per action, 20 queries
per action for each), DTW misrecognizes 41 % of the queries when the green block starts from all round, 5 % with
a 90 degree sector, and none of the 720 with the default 46 degrees.

Every frame is sensed as :mod:`robots.teach` senses a taught set: the simulator places the blocks every 40 ms,
the head camera renders a frame, :class:`.perception.BlockPerception` locates the blocks, and
:func:`.perception.tracked_block_features` holds a block where it was last seen while hidden.

All randomness comes from the generator passed in, so a demonstration is a function of its seed.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from cgda.demonstrations import Demonstration
from cgda.errors import UnknownChoiceError
from robots.camera import Camera
from robots.humanoid import Humanoid
from robots.simulation import Simulation
from robots.tasks.block_moving.features import BLOCK_FEATURES
from robots.tasks.block_moving.perception import BlockPerception, tracked_block_features
from robots.tasks.block_moving.scene import BlockScene
from robots.tasks.block_moving.teacher import BlockTeacher
from robots.teachers import RATE_HZ, Motion, minimum_jerk_path, sample_times, tremor

ACTIONS = ("green-onto-red", "green-beside-red", "red-pushed-away")


class ActionTeacher:
    """Demonstrates any of :data:`ACTIONS` (see the module's description).

    Parameters
    ----------
    scene : BlockScene
    rate_hz : float
    tremor : float
        Standard deviation of a moved block's tremor [m].
    placement : float
        Standard deviation of the red block's home [m] (re-placed by hand before each demonstration).
    sides : tuple of 2 float
        The green block starts from a direction drawn uniformly between these angles about the vertical
        [rad] (0: the red block's far side from the robot, +x; pi/2: its left, +y). By default the robot's
        left, within 0.4 rad (23 degrees) of straight left.
    """

    def __init__(
        self,
        scene: BlockScene,
        *,
        rate_hz: float = RATE_HZ,
        tremor: float = 0.001,
        placement: float = 0.002,
        sides: tuple[float, float] = (0.5 * np.pi - 0.4, 0.5 * np.pi + 0.4),
    ):
        self.scene, self.rate_hz, self.tremor, self.placement, self.sides = scene, rate_hz, tremor, placement, sides
        self._onto = BlockTeacher(scene, rate_hz=rate_hz, tremor=tremor, placement=placement)
        half = 0.5 * scene.block_size
        # Where a block's centre may go: its whole footprint inside the workspace.
        self._low = np.array(scene.workspace[0]) + [half, half, 0.0]
        self._high = np.array(scene.workspace[1]) - [half, half, 0.0]

    def demonstrate(self, action: str, rng: np.random.Generator, *, side: float | None = None) -> Motion:
        """One demonstration of ``action``.

        Parameters
        ----------
        action : str
            One of :data:`ACTIONS`.
        rng : numpy Generator
        side : float, optional
            Direction of the green block's start from the red block, an angle about the vertical [rad] (0: the
            red block's far side from the robot, +x); drawn from ``sides`` if None.

        Returns
        -------
        Motion
            Paths of "red" and "green", shape (n_steps, 3) each [m]; ``incorrect`` is False.
        """
        if action not in ACTIONS:
            raise UnknownChoiceError("block action", action, ACTIONS)
        side = rng.uniform(*self.sides) if side is None else side
        if action == "green-onto-red":
            return self._onto.demonstrate(rng, side=side)
        make = self._beside if action == "green-beside-red" else self._pushed
        # Rejection sampling, as BlockTeacher's: a draw whose blocks leave the workspace or collide is redrawn.
        for _ in range(1000):
            motion = make(rng, side)
            if self._plausible(motion):
                return motion
        raise RuntimeError(f"no plausible {action!r} demonstration found in 1000 draws; the workspace is too small")

    def _on_table(self, xy: np.ndarray) -> np.ndarray:
        return np.array([xy[0], xy[1], self.scene.rest_height])

    def _layout(self, rng: np.random.Generator, side: float) -> tuple[np.ndarray, np.ndarray]:
        """The red block's home and the green block's start, shapes (3,) [m], as BlockTeacher's correct ones."""
        red = self.scene.red_start + np.r_[rng.normal(0.0, self.placement, 2), 0.0]
        radius = rng.uniform(0.09, 0.14)
        return red, self._on_table(red[:2] + radius * np.array([np.cos(side), np.sin(side)]))

    def _timing(self, rng: np.random.Generator) -> tuple[np.ndarray, float, float]:
        """Sample times (n_steps,) [s] of a 3 to 6 s demonstration, and the move's start and end [s]."""
        duration = rng.uniform(3.0, 6.0)
        return sample_times(duration, self.rate_hz), rng.uniform(0.2, 0.5), duration - rng.uniform(0.2, 0.5)

    def _moved_tremor(self, rng: np.random.Generator, times: np.ndarray, t0: float, t1: float) -> np.ndarray:
        """Tremor while moved (between t0 and t1), shape (n_steps, 3) [m], faded so that a block at rest is still."""
        envelope = np.sin(np.pi * np.clip((times - t0) / (t1 - t0), 0.0, 1.0))[:, None]
        return envelope * tremor(rng, len(times), self.tremor)

    def _beside(self, rng: np.random.Generator, side: float) -> Motion:
        times, t0, t1 = self._timing(rng)
        red, start = self._layout(rng, side)
        # On the red block's next side round: a move about as long as onto's, not a nudge from where it already is.
        beside = side + 0.5 * np.pi + rng.normal(0.0, 0.2)
        end = self._on_table(red[:2] + rng.uniform(0.07, 0.09) * np.array([np.cos(beside), np.sin(beside)]))
        green = minimum_jerk_path(start, end, times, t0, t1)
        # Picked up and set down: a bell in height; a path that would go through the red block is redrawn.
        s = np.clip((times - t0) / (t1 - t0), 0.0, 1.0)
        green[:, 2] += rng.uniform(0.03, 0.06) * np.sin(np.pi * s) ** 1.5
        green += self._moved_tremor(rng, times, t0, t1)
        return Motion(times, {"red": np.repeat(red[None], len(times), axis=0), "green": green}, incorrect=False)

    def _pushed(self, rng: np.random.Generator, side: float) -> Motion:
        times, t0, t1 = self._timing(rng)
        red_start, green = self._layout(rng, side)
        # Away from the green block, so that the push never runs into it.
        away = side + np.pi + rng.normal(0.0, 0.3)
        red_end = red_start + rng.uniform(0.10, 0.15) * np.array([np.cos(away), np.sin(away), 0.0])
        red = minimum_jerk_path(red_start, red_end, times, t0, t1)
        # Slid on the table: the hand's tremor moves it across the table, never into or off it.
        red += self._moved_tremor(rng, times, t0, t1) * [1.0, 1.0, 0.0]
        return Motion(times, {"red": red, "green": np.repeat(green[None], len(times), axis=0)}, incorrect=False)

    def _plausible(self, motion: Motion) -> bool:
        """Both blocks inside the workspace, never below the table, and never interpenetrating."""
        red, green = motion.paths["red"], motion.paths["green"]
        for path in (red, green):
            if np.any(path[:, :2] < self._low[:2]) or np.any(path[:, :2] > self._high[:2]):
                return False
            if np.any(path[:, 2] < self.scene.rest_height - 1e-3) or np.any(path[:, 2] > self._high[2]):
                return False
        gap = np.abs(red - green) - self.scene.block_size
        # Cubes overlap when they are closer than a side along all three axes (a millimetre of slack).
        return not np.any(np.all(gap < -1e-3, axis=1))


def record(
    action: str,
    rng: np.random.Generator,
    camera: Camera,
    *,
    teacher: ActionTeacher,
    name: str,
    side: float | None = None,
) -> Demonstration:
    """One demonstration of ``action``, sensed through ``camera`` every 40 ms as :mod:`robots.teach` does.

    Parameters
    ----------
    action : str
        One of :data:`ACTIONS`.
    rng : numpy Generator
    camera : Camera
        The head camera of a simulation in which ``teacher.scene`` is built (its blocks named "red" and "green").
    teacher : ActionTeacher
    name : str
        The demonstration's name.
    side : float, optional
        See :meth:`ActionTeacher.demonstrate`.

    Returns
    -------
    Demonstration
        Times from 0 at the teacher's rate, shape (n_steps,) [s]; the 13 :data:`.features.BLOCK_FEATURES`
        as perceived, shape (n_steps, 13) [m].
    """
    motion = teacher.demonstrate(action, rng, side=side)
    perception = BlockPerception(teacher.scene.block_size, teacher.scene.workspace)
    frames = []
    for step in range(len(motion.times)):
        for block in ("red", "green"):
            camera.simulation.set_position(block, motion.paths[block][step])
        frames.append(np.concatenate(perception.locate(camera.capture())))
    return Demonstration(name, motion.times, tracked_block_features(np.array(frames), name), BLOCK_FEATURES)


def record_actions(
    seeds: Mapping[str, Iterable[int]],
    *,
    teacher: ActionTeacher | None = None,
    width: int = 320,
    height: int = 240,
    renderer: str = "auto",
) -> dict[str, list[Demonstration]]:
    """Demonstrations of several actions, one per seed, recorded in one simulated world.

    Parameters
    ----------
    seeds : mapping of action name to seeds
        The demonstration of action a with seed s is a function of (a, s) alone (its generator is seeded with
        the action's index in :data:`ACTIONS` and s), so two actions with the same seed are independent.
    teacher : ActionTeacher, optional
        An ActionTeacher of the default BlockScene if None.
    width, height : int
        Camera image size [px]; 320 x 240 locates the blocks to about a millimetre (160 x 120 to a few).
    renderer : {"auto", "egl", "tiny"}

    Returns
    -------
    dict of action name to list of Demonstration
        In the order of ``seeds``; demonstration names are ``"<action>-<seed>"``.
    """
    teacher = teacher or ActionTeacher(BlockScene())
    for action in seeds:
        if action not in ACTIONS:
            raise UnknownChoiceError("block action", action, ACTIONS)
    scene = teacher.scene
    with Simulation(Humanoid("talos", posture=scene.posture), renderer=renderer) as simulation:
        scene.build(simulation)
        camera = Camera(simulation, width=width, height=height)
        return {
            action: [
                record(
                    action,
                    np.random.default_rng([ACTIONS.index(action), seed]),
                    camera,
                    teacher=teacher,
                    name=f"{action}-{seed}",
                )
                for seed in action_seeds
            ]
            for action, action_seeds in seeds.items()
        }
