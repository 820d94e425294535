"""The paint task's scripted demonstrator: a person sweeps the brush over every square (or stops half way).

All randomness comes from the generator passed in, so a demonstration is a function of its seed.
"""

from __future__ import annotations

import numpy as np

from cgda.demonstrations import Demonstration
from cgda.generalization import generalize
from robots.tasks.paint.prediction import predicted_painted
from robots.tasks.paint.scene import PaintScene
from robots.teachers import RATE_HZ, Motion, minimum_jerk_path, sample_times, tremor


class PaintTeacher:
    """Demonstrates painting the whole wall square by square (or, incorrectly, leaving it half done).

    The brush starts 15 cm off the wall's centre, goes to a corner square and sweeps the wall in a boustrophedon
    (by rows or by columns, from any corner), touching each square's centre with a small scrub, at a speed
    that varies between demonstrations (0.5 to 1.1 s per square) and a little from square to square; then it
    withdraws. Incorrect: it stops after 4 to 10 squares and wanders off.

    Parameters
    ----------
    scene : PaintScene
    rate_hz : float
    tremor : float
        [m]
    """

    def __init__(self, scene: PaintScene, *, rate_hz: float = RATE_HZ, tremor: float = 0.001):
        self.scene, self.rate_hz, self.tremor = scene, rate_hz, tremor

    def order(self, rng: np.random.Generator) -> np.ndarray:
        """A boustrophedon order of the squares (indices, shape (n_squares,)), from a random corner."""
        n_rows, n_columns = self.scene.wall.shape
        grid = np.arange(n_rows * n_columns).reshape(n_rows, n_columns)
        if rng.random() < 0.5:
            grid = grid.T
        if rng.random() < 0.5:
            grid = grid[::-1]
        if rng.random() < 0.5:
            grid = grid[:, ::-1]
        grid = grid.copy()
        grid[1::2] = grid[1::2, ::-1]
        return grid.ravel()

    def demonstrate(self, rng: np.random.Generator, *, incorrect: bool = False) -> Motion:
        wall = self.scene.wall
        # Brush pressed on the wall: the person's hand aims its centre 1 cm behind where it touches (a brush radius
        # in front of the plane; the wall stops it there), well within the paint radius.
        contact = wall.centres - [self.scene.brush_radius - 0.01, 0.0, 0.0]
        order = self.order(rng)
        if incorrect:
            order = order[: rng.integers(4, 11)]
        home = wall.centres.mean(axis=0) - [0.15, 0.0, 0.0]
        per_square = rng.uniform(0.5, 1.1)
        waypoints, durations = [home], []
        approach = rng.uniform(0.8, 1.2)
        for k, square in enumerate(order):
            waypoints.append(contact[square])
            durations.append(approach if k == 0 else per_square * rng.uniform(0.85, 1.15))
        if incorrect:
            waypoints.append(home + [rng.uniform(-0.1, 0.0), rng.uniform(-0.15, 0.15), rng.uniform(-0.15, 0.15)])
        else:
            waypoints.append(home)
        durations.append(rng.uniform(0.8, 1.2))
        # Short scrubbing pauses at each square (a tenth to a quarter of a second) between the moves.
        dwell = rng.uniform(0.1, 0.25, size=len(durations))
        dwell[-1] = 0.0
        pause = rng.uniform(0.2, 0.5)
        ends = pause + np.cumsum(np.asarray(durations) + dwell)
        starts = ends - dwell - np.asarray(durations)
        times = sample_times(ends[-1] + rng.uniform(0.2, 0.5), self.rate_hz)
        brush = np.repeat(home[None], len(times), axis=0)
        for a, b, t0, t1 in zip(waypoints, waypoints[1:], starts, ends - dwell):
            brush += minimum_jerk_path(np.zeros(3), b - a, times, t0, t1)
        brush += tremor(rng, len(times), self.tremor)
        return Motion(times, {"brush": brush}, incorrect=incorrect)


def truly_painted_goal(scene: PaintScene, seed: int, demos: int, n_intervals: int) -> np.ndarray:
    """The goal (n_intervals, 1) [%] the lab's generalization makes of ``demos`` correct demonstrations taught with
    ``seed``, from what they truly paint (no camera: what perception reproduces, tests/test_robots_teach.py), for
    studying the search without teaching. The demonstrations are those :func:`robots.teach.teach` records."""
    _, *streams = np.random.SeedSequence(seed).spawn(demos + 1)  # as teach(): the first picks the incorrect ones
    teacher = PaintTeacher(scene)
    demonstrations = []
    for k, stream in enumerate(streams):
        motion = teacher.demonstrate(np.random.default_rng(stream))
        painted = predicted_painted(scene, motion.paths["brush"])
        demonstrations.append(Demonstration(f"demo-{k + 1:02d}", motion.times, painted, ("painted",)))
    return generalize(demonstrations, "lab", n_intervals=n_intervals).values
