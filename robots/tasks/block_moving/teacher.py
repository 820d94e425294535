"""The block task's scripted demonstrator: a person's hand puts the green block on the red one (or does not).

All randomness comes from the generator passed in, so a demonstration is a function of its seed.
"""

from __future__ import annotations

import numpy as np

from robots.tasks.block_moving.scene import BlockScene
from robots.teachers import RATE_HZ, Motion, minimum_jerk_path, sample_times, tremor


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
