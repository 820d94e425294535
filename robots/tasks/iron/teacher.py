"""The ironing task's scripted teacher: a person guides the robot's own arm through a stroke of the iron.

Kinesthetic teaching, as the lab taught TEO: the person holds the robot's hand (the iron in it, level) and moves
it; the arm's joints follow (here: the arm's motors follow the joint angles that put the hand where the person's
hand is, :meth:`IronTeacher.demonstrate`), while the robot records its encoders, its wrist sensor and its camera.
A demonstration: from over the cloth's centre the iron goes to one end of the cloth (which one varies), comes down
on it and presses by a depth profile (its peak follows the demonstration: 10 to 25 N on the board's cover), strokes
across the whole cloth at a varying speed, lifts and comes back. Incorrect ones iron in the air (the same stroke
2 cm above the cloth) or press only half the cloth (the stroke stops half way and lifts).

All randomness comes from the generator passed in, so a demonstration is a function of its seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots.humanoid import Humanoid
from robots.tasks.iron.scene import BOARD_STIFFNESS, IronScene
from robots.teachers import RATE_HZ, Motion, minimum_jerk, sample_times, tremor
from robots.wrist import reach_pointing

HOVER = 0.03  # [m] the soleplate over the cover, before and after the stroke
# [N/m] the board's cover pressed flat (four contact points): the person feels it, and presses by it
FEEL = 4.0 * BOARD_STIFFNESS
PEAK_FORCE = (12.0, 22.0)  # [N] a correct demonstration's peak pressing force, drawn per demonstration
AIR = 0.02  # [m] above the cover: the incorrect stroke that irons the air
LIFT = 0.01  # [m] above the start, the person stops keeping the iron square (only level: IronTeacher.arm_path)
# [m] where the person leaves the iron, from over the cloth: up and to the robot's right, out of the camera's way
ASIDE = np.array([0.0, -0.22, 0.12])


@dataclass(frozen=True)
class KinestheticMotion(Motion):
    """A :class:`robots.teachers.Motion` of the robot's own hand: ``paths["iron"]`` is where the person puts the
    iron's centre; ``kind`` is "correct", "air" or "half"."""

    kind: str = "correct"


class IronTeacher:
    """Demonstrates ironing the whole cloth (or, incorrectly, ironing the air or half of it)."""

    def __init__(self, scene: IronScene, *, rate_hz: float = RATE_HZ):
        self.scene, self.rate_hz = scene, rate_hz

    def path(self, rng: np.random.Generator, kind: str) -> tuple[np.ndarray, np.ndarray]:
        """Times (n,) [s] and the iron centre's path (n, 3) [m] of one demonstration (``kind``: "correct", "air"
        or "half")."""
        scene = self.scene
        hover = scene.hover
        span = 0.5 * scene.cells[1] * scene.cell - scene.iron_half[1] + 0.005  # [m] the stroke's half length
        direction = 1.0 if rng.random() < 0.5 else -1.0
        x = rng.uniform(-0.005, 0.005)
        begin = hover + [x, -direction * span, 0.0]
        end = hover + [x, direction * span * (-0.5 if kind == "half" else 1.0), 0.0]
        peak = rng.uniform(*PEAK_FORCE) / FEEL
        depth = -AIR if kind == "air" else peak
        moves = [  # (to, duration [s]); a depth ramps in on the way down and stays through the stroke
            (begin, rng.uniform(0.4, 0.6)),
            (begin - [0.0, 0.0, HOVER + depth], rng.uniform(0.5, 0.7)),
            (end - [0.0, 0.0, HOVER + depth], rng.uniform(1.2, 1.8) * (0.5 if kind == "half" else 1.0)),
            (end, rng.uniform(0.4, 0.6)),
            (hover + ASIDE, rng.uniform(0.8, 1.0)),
        ]
        pause = rng.uniform(0.1, 0.3)
        ends = pause + np.cumsum([duration for _, duration in moves])
        times = sample_times(ends[-1] + rng.uniform(0.1, 0.3), self.rate_hz)
        path = np.repeat(hover[None], len(times), axis=0)
        previous = hover
        for (to, _), t1, t0 in zip(moves, ends, np.r_[pause, ends[:-1]]):
            path += minimum_jerk((times - t0) / (t1 - t0))[:, None] * (to - previous)
            previous = to
        # The press swells a little in the stroke's middle, as a person leans on the iron.
        stroking = (times > ends[1]) & (times < ends[2])
        swell = np.where(stroking, np.sin(np.pi * (times - ends[1]) / (ends[2] - ends[1])), 0.0)
        path[:, 2] -= 0.2 * max(depth, 0.0) * swell
        return times, path + tremor(rng, len(times), 0.0005)

    def demonstrate(self, rng: np.random.Generator, *, kind: str = "correct") -> KinestheticMotion:
        times, path = self.path(rng, kind)
        return KinestheticMotion(times, {"iron": path}, incorrect=kind != "correct", kind=kind)

    @staticmethod
    def arm_path(humanoid: Humanoid, path: np.ndarray, start: np.ndarray) -> np.ndarray:
        """The robot's joint angles (n_steps, n_arm_joints) [rad] along the person's path (n_steps, 3) [m] of the
        iron's centre, from ``start`` (n_arm_joints,): the hand kept as it took the iron (the person holds it
        level and square) up to :data:`LIFT` above the start, and level alone above that, on the way aside (the
        wrist cannot keep the iron square there)."""
        joints = np.arange(humanoid.n_joints)
        rotation = humanoid.hand_poses(start)[:3, :3]
        top = humanoid.hand_positions(start)[2] + LIFT
        arm, q = [], start
        for point in path:
            q = reach_pointing(
                humanoid, point, q, joints, rotation=rotation if point[2] <= top else None, iterations=30
            )
            arm.append(q)
        return np.array(arm)
