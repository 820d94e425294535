"""What every scripted demonstrator shares: a person's hand moving along human-like paths, and what it did.

Human reaching follows the minimum-jerk profile (Flash and Hogan 1985): a straight path with a bell-shaped
speed. A task's teacher (in its package: ``robots/tasks/<task>/teacher.py``) makes each demonstration of one or
a few such movements between pauses, with the variety a person shows from one demonstration to the next and a
slight tremor on whatever the hand holds. A teacher only writes the objects' paths (the ground truth, a
:class:`Motion`); sensing them through the camera is :mod:`robots.teach`'s job.

All randomness comes from the generator passed in, so a demonstration is a function of its seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
        Each moved object's centre [m], by the name its scene gives the body.
    incorrect : bool
        Whether the demonstration was done wrong on purpose.
    """

    times: np.ndarray
    paths: dict[str, np.ndarray]
    incorrect: bool

    @property
    def duration(self) -> float:
        return float(self.times[-1])
