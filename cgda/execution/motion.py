"""Motions: a genome of normalized genes -> joint waypoints -> a smooth joint trajectory through them."""

from __future__ import annotations

import functools

import numpy as np
from numba import njit

from cgda._io import read_only
from cgda.errors import SettingsError


@functools.lru_cache(maxsize=8)
def _hermite_basis(steps_per_segment: int) -> np.ndarray:
    """Cubic Hermite basis (h00, h10, h01, h11) at the samples of one unit segment, shape (4, s), read-only.

    The samples are at u = 1/s, ..., 1: a segment's first sample is the previous segment's last one.
    """
    u = np.arange(1, steps_per_segment + 1) / steps_per_segment
    return read_only(np.stack([2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2]))


@njit(cache=True, nogil=True)
def _pchip(knots, basis, out):
    """Fill ``out`` (n, W * s + 1, J) with the PCHIP through ``knots`` (n, W + 1, J), at rest at both ends.

    ``basis`` (4, s) is :func:`_hermite_basis`. A compiled loop: the search builds a population's motions
    every generation, and numpy's temporaries for them cost half as much as the kinematics.
    """
    n, n_knots, J = knots.shape
    s = basis.shape[1]
    for k in range(n):
        for j in range(J):
            out[k, 0, j] = knots[k, 0, j]
            velocity = 0.0  # at rest at the start
            for i in range(n_knots - 1):
                left, right = knots[k, i, j], knots[k, i + 1, j]
                # The harmonic mean of the neighbouring slopes at the next interior knot, zero where the joint
                # turns back or at the last knot.
                next_velocity = 0.0
                if i + 2 < n_knots:
                    before, after = right - left, knots[k, i + 2, j] - right
                    if before * after > 0:
                        next_velocity = 2 * before * after / (before + after)
                low, high = min(left, right), max(left, right)
                for u in range(s):
                    value = (
                        basis[0, u] * left + basis[1, u] * velocity + basis[2, u] * right + basis[3, u] * next_velocity
                    )
                    # Each segment is monotone between its end knots; this only removes rounding past them.
                    out[k, 1 + i * s + u, j] = min(max(value, low), high)
                velocity = next_velocity


def waypoints_to_trajectory(start: np.ndarray, waypoints: np.ndarray, steps_per_segment: int) -> np.ndarray:
    """Smooth joint trajectory from ``start`` through the waypoints, at rest at both ends.

    A monotone piecewise cubic (Fritsch-Carlson PCHIP) through ``start`` and the waypoints, one time unit
    per segment: at an interior knot the velocity is the harmonic mean of the neighbouring slopes (zero
    where the joint turns back), at the two ends it is zero. On each segment every joint stays between the
    segment's end values, so the trajectory stays within any box that holds ``start`` and the waypoints.

    Parameters
    ----------
    start : array, shape (J,)
        Initial pose [rad].
    waypoints : array, shape (W, J) or (n, W, J)
        Poses to pass through [rad]; a population of motions along the first axis.
    steps_per_segment : int
        Samples per segment (>= 1).

    Returns
    -------
    array, shape (n_steps, J) or (n, n_steps, J), n_steps = W * steps_per_segment + 1
        Sample 0 is ``start``, sample ``(i + 1) * steps_per_segment`` is waypoint ``i`` exactly.
    """
    if steps_per_segment < 1:
        raise SettingsError(f"steps_per_segment must be >= 1, not {steps_per_segment}")
    waypoints = np.asarray(waypoints, dtype=float)
    single = waypoints.ndim == 2
    batch = waypoints[None] if single else waypoints
    if batch.ndim != 3 or batch.shape[1] == 0:
        raise ValueError(f"waypoints must have shape (W, J) or (n, W, J) with W >= 1, not {waypoints.shape}")
    n, W, J = batch.shape
    start = np.asarray(start, dtype=float)
    if start.shape != (J,):
        raise ValueError(f"start has shape {start.shape}, the waypoints have {J} joints")
    knots = np.ascontiguousarray(np.concatenate([np.broadcast_to(start, (n, 1, J)), batch], axis=1))  # (n, W + 1, J)
    trajectory = np.empty((n, W * steps_per_segment + 1, J))
    _pchip(knots, _hermite_basis(steps_per_segment), trajectory)
    return trajectory[0] if single else trajectory


def genes_to_waypoints(genes: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Map normalized genes to joint waypoints.

    Parameters
    ----------
    genes : array, shape (..., W * J)
        In [0, 1]; values outside are clipped, so a waypoint is always within the limits.
    lower, upper : array, shape (J,)
        Joint limits [rad].

    Returns
    -------
    array, shape (..., W, J) [rad]
    """
    genes = np.clip(np.asarray(genes, dtype=float), 0.0, 1.0)
    J = lower.shape[0]
    unit = genes.reshape(*genes.shape[:-1], genes.shape[-1] // J, J)
    return lower + unit * (upper - lower)


def waypoints_to_genes(waypoints: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The genes of joint waypoints (the inverse of :func:`genes_to_waypoints`): ``waypoints`` (W, J) or (J,)
    [rad] -> genes (W * J,) in [0, 1], a waypoint outside the limits clipped to them."""
    return np.clip((np.asarray(waypoints, dtype=float) - lower) / (upper - lower), 0.0, 1.0).ravel()
