"""Scripted demonstrators: a person's hand moving the scene's objects, kinematically, along human-like paths.

Human reaching follows the minimum-jerk profile (Flash and Hogan 1985): a straight path with a bell-shaped
speed. Each demonstration here is one or a few such movements between pauses, with the variety a person shows
from one demonstration to the next (durations, sides, heights, speeds, orders) and a slight tremor on whatever
the hand holds. A teacher only writes the objects' paths (the ground truth); sensing them through the camera is
:mod:`robots.teach`'s job.

All randomness comes from the generator passed in, so a demonstration is a function of its seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots.scenes import BlockScene, PaintScene

RATE_HZ = 25.0  # the lab's 40 ms perception loop


def minimum_jerk(s: np.ndarray) -> np.ndarray:
    """The minimum-jerk blend 10 s^3 - 15 s^4 + 6 s^5 of normalized time s (clipped to [0, 1]), same shape."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


def minimum_jerk_path(start: np.ndarray, end: np.ndarray, times: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Positions of a minimum-jerk move from ``start`` at ``t0`` to ``end`` at ``t1`` [s], at ``times`` (n,).

    Returns
    -------
    array, shape (n, 3): ``start`` before t0, ``end`` after t1.
    """
    blend = minimum_jerk((np.asarray(times) - t0) / (t1 - t0))[:, None]
    return np.asarray(start) + blend * (np.asarray(end) - np.asarray(start))


def tremor(rng: np.random.Generator, n_steps: int, sigma: float, smoothing: int = 8) -> np.ndarray:
    """Smooth random displacement of a hand, shape (n_steps, 3) [m], of standard deviation about ``sigma`` [m].

    White noise averaged over ``smoothing`` samples (a physiological tremor is slow at 25 Hz sampling).
    """
    noise = rng.normal(0.0, sigma * np.sqrt(smoothing), size=(n_steps + smoothing - 1, 3))
    kernel = np.ones(smoothing) / smoothing
    return np.stack([np.convolve(noise[:, k], kernel, mode="valid") for k in range(3)], axis=1)


def sample_times(duration: float, rate_hz: float = RATE_HZ) -> np.ndarray:
    """Sample times 0, 1/rate, ... up to ``duration`` [s], shape (n_steps,)."""
    return np.arange(int(round(duration * rate_hz)) + 1) / rate_hz


@dataclass(frozen=True)
class Motion:
    """What a demonstrator did: the paths of the objects.

    Attributes
    ----------
    times : array, shape (n_steps,)
        [s], from 0, at the perception rate.
    paths : dict of str to array, shape (n_steps, 3)
        Each moved object's centre [m] (the brush for paint; "red" and "green" for blocks).
    incorrect : bool
        Whether the demonstration was done wrong on purpose.
    """

    times: np.ndarray
    paths: dict[str, np.ndarray]
    incorrect: bool

    @property
    def duration(self) -> float:
        return float(self.times[-1])


class BlockTeacher:
    """Demonstrates putting the green block on top of the red one (or, incorrectly, something else).

    Correct: the red block rests at its home (re-placed to within a few millimetres each time); the green one
    starts on the table on some side of it, 9 to 14 cm away, is lifted over and set down on top of it, in 3 to
    6 s with pauses before and after. Incorrect: the red block is pushed 10 to 15 cm away, then the green one
    wanders about the same work area in two or three moves and is left at least 10 cm from it (about 5 to 9 s).

    Parameters
    ----------
    scene : BlockScene
    rate_hz : float
    tremor : float
        Standard deviation of the held block's tremor [m].
    placement : float
        Standard deviation of where a person puts a block down, and of the red block's home [m].
    """

    def __init__(self, scene: BlockScene, *, rate_hz: float = RATE_HZ, tremor: float = 0.001, placement: float = 0.002):
        self.scene, self.rate_hz, self.tremor, self.placement = scene, rate_hz, tremor, placement
        self._low = np.array(scene.workspace[0])
        self._high = np.array(scene.workspace[1])

    @staticmethod
    def sides(rng: np.random.Generator, n: int) -> np.ndarray:
        """Directions for ``n`` correct demonstrations, spread around the red block in a random order [rad]."""
        spread = 2.0 * np.pi * rng.permutation(n) / max(n, 1)
        return np.angle(np.exp(1j * (spread + rng.uniform(-np.pi, np.pi) + rng.normal(0.0, 0.15, n))))

    def demonstrate(self, rng: np.random.Generator, *, incorrect: bool = False, side: float | None = None) -> Motion:
        """One demonstration.

        Parameters
        ----------
        rng : numpy Generator
        incorrect : bool
        side : float, optional
            Direction the green block comes from, an angle about the vertical [rad] (0: from the robot's far
            side, +x); random if None.
        """
        for _ in range(1000):
            motion = (
                self._incorrect(rng)
                if incorrect
                else self._correct(rng, rng.uniform(-np.pi, np.pi) if side is None else side)
            )
            if self._plausible(motion):
                return motion
        raise RuntimeError("no collision-free block demonstration found in 1000 draws; the workspace is too small")

    def _on_table(self, xy: np.ndarray) -> np.ndarray:
        return np.array([xy[0], xy[1], self.scene.rest_height])

    def _inside(self, point: np.ndarray) -> bool:
        half = 0.5 * self.scene.block_size
        return bool(np.all(point[:2] >= self._low[:2] + half) and np.all(point[:2] <= self._high[:2] - half))

    def _red_home(self, rng: np.random.Generator) -> np.ndarray:
        return self.scene.red_start + np.r_[rng.normal(0.0, self.placement, 2), 0.0]

    def _correct(self, rng: np.random.Generator, side: float) -> Motion:
        size = self.scene.block_size
        duration = rng.uniform(3.0, 6.0)
        times = sample_times(duration, self.rate_hz)
        red = self._red_home(rng)
        radius = rng.uniform(0.09, 0.14)
        start = self._on_table(red[:2] + radius * np.array([np.cos(side), np.sin(side)]))
        end = red + [*rng.normal(0.0, self.placement, 2), size]
        t0, t1 = rng.uniform(0.2, 0.5), duration - rng.uniform(0.2, 0.5)
        green = minimum_jerk_path(start, end, times, t0, t1)
        # Lifted over the red block: a bell in height on top of the straight move (clears it by 1.5 cm or more).
        lift = rng.uniform(0.04, 0.07)
        s = np.clip((times - t0) / (t1 - t0), 0.0, 1.0)
        green[:, 2] += lift * np.sin(np.pi * s) ** 1.5
        green += self._held_tremor(rng, times, t0, t1)
        paths = {"red": np.repeat(red[None], len(times), axis=0), "green": green}
        return Motion(times, paths, incorrect=False) if self._inside(start) else Motion(times, {}, incorrect=False)

    def _incorrect(self, rng: np.random.Generator) -> Motion:
        # Two objects handled one after the other, the second through several moves: it takes longer than a
        # single pick and place, as it would a person.
        t0 = rng.uniform(0.2, 0.5)
        push = rng.uniform(1.2, 2.0)
        moves = rng.uniform(1.2, 1.8, size=rng.integers(2, 4))
        # Letting go of the red block and reaching for the green one is a movement of its own.
        split = t0 + push + rng.uniform(0.5, 1.0)
        duration = split + moves.sum() + rng.uniform(0.2, 0.5)
        times = sample_times(duration, self.rate_hz)
        red_start = self._red_home(rng)
        angle = rng.uniform(-np.pi, np.pi)
        red_end = red_start + rng.uniform(0.10, 0.15) * np.array([np.cos(angle), np.sin(angle), 0.0])
        red = minimum_jerk_path(red_start, red_end, times, t0, t0 + push)
        # The green block wanders about the same work area (around the red block's home, as far as a correct
        # demonstration starts from it), lifted or slid, and is left on the table away from the red block.
        points = [self._around(rng, red_start)]
        for _ in moves:
            point = self._around(rng, red_start)
            point[2] += rng.choice([0.0, rng.uniform(0.03, 0.08)])
            points.append(point)
        points[-1] = self._on_table(points[-1][:2])
        green = np.repeat(points[0][None], len(times), axis=0)
        edges = split + np.concatenate([[0.0], np.cumsum(moves)])
        for a, b, t_a, t_b in zip(points, points[1:], edges, edges[1:]):
            green += minimum_jerk_path(np.zeros(3), b - a, times, t_a, t_b)
        green += self._held_tremor(rng, times, split, edges[-1])
        red += self._held_tremor(rng, times, t0, t0 + push)
        paths = {"red": red, "green": green}
        inside = all(self._inside(p) for p in (red_end, *points))
        far = np.linalg.norm(points[-1][:2] - red_end[:2]) > 0.10
        return Motion(times, paths if inside and far else {}, incorrect=True)

    def _around(self, rng: np.random.Generator, centre: np.ndarray) -> np.ndarray:
        """A point on the table 8 to 16 cm from ``centre`` in a random direction."""
        angle, radius = rng.uniform(-np.pi, np.pi), rng.uniform(0.08, 0.16)
        return self._on_table(centre[:2] + radius * np.array([np.cos(angle), np.sin(angle)]))

    def _held_tremor(self, rng: np.random.Generator, times: np.ndarray, t0: float, t1: float) -> np.ndarray:
        """Tremor while held (between t0 and t1), faded in and out so that a block at rest is still."""
        envelope = np.sin(np.pi * np.clip((times - t0) / (t1 - t0), 0.0, 1.0))[:, None]
        return envelope * tremor(rng, len(times), self.tremor)

    def _plausible(self, motion: Motion) -> bool:
        """Both paths present, never below the table, and the cubes never interpenetrate."""
        if not motion.paths:
            return False
        red, green = motion.paths["red"], motion.paths["green"]
        if np.any(green[:, 2] < self.scene.rest_height - 1e-3) or np.any(red[:, 2] < self.scene.rest_height - 1e-3):
            return False
        gap = np.abs(red - green) - self.scene.block_size
        # Cubes overlap when they are closer than a side along all three axes (a millimetre of slack).
        return not np.any(np.all(gap < -1e-3, axis=1))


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
