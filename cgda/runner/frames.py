"""Recorded demonstrations in the executing robot's frames: ``[demonstrations] frames``.

A recording made on another robot (the lab's TEO) holds its sensors' readings in that robot's frames: its
wrist sensor's axes, its base's origin, its hand's orientation. Before the selection sees them (after the join
and ``feature_names``), ``frames`` puts them into the frames of the task that executes them:

- ``axes = {Fz = "-Fz", Fy = "-Fy", ...}``: each named feature takes the value of a recorded feature, its sign
  flipped by a leading ``-`` (a sensor mounted turned, or its axes' other convention). Every value is read from
  the recording as it was, so ``{Fx = "Fy", Fy = "Fx"}`` swaps two axes. A mapping of a wrench's axes should be a
  rotation (flip two axes, or swap two and flip one), so that its torques stay the moments of its forces.
- ``rebase = ["X", "Y", "Z", ...]``: each named feature relative to its demonstration's first sample, added to
  the task's start value (:meth:`cgda.tasks.Task.start_features`): a hand's path, moved to start where the
  executing robot's hand starts; a force, tared at the first sample as the task's sensor is at its start.
- ``rebase_rotation = ["axis_x", "axis_y", "axis_z", "angle"]``: an orientation as a unit axis and an angle
  [deg], re-based as a rotation: ``R(t) R(0)^T``, the hand's turn since the first sample in the base frame,
  applied to the task's start orientation.

The base frames of the two robots are taken to agree in their axes (x forward, y left, z up, as both TEO's and
Talos's are): a re-based path moves as the recorded one did, from the task's start.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from cgda.demonstrations import Demonstration, DemonstrationSet
from cgda.errors import SettingsError

ROTATION_COLUMNS = 4  # a unit axis (3) and an angle [deg]


def frames_problem(frames: Mapping, feature_names: Sequence[str]) -> str | None:
    """What is wrong with ``frames`` (``[demonstrations] frames``'s values) for recorded features named
    ``feature_names``, in one sentence naming the key, or None."""
    recorded = ", ".join(feature_names)
    for key, value in frames.get("axes", {}).items():
        source = value[1:] if value.startswith("-") else value
        if key not in feature_names:
            return f"frames.axes: {key} = {value!r}: {key!r} is not a recorded feature (recorded: {recorded})"
        if source not in feature_names:
            return f"frames.axes: {key} = {value!r}: {source!r} is not a recorded feature (recorded: {recorded})"
    for key in ("rebase", "rebase_rotation"):
        for name in frames.get(key) or ():
            if name not in feature_names:
                return f"frames.{key}: {name!r} is not a recorded feature (recorded: {recorded})"
    rotation = frames.get("rebase_rotation")
    if rotation is not None and len(rotation) != ROTATION_COLUMNS:
        return f"frames.rebase_rotation: {len(rotation)} features; an axis-angle is 4 (axis x, y, z, angle [deg])"
    if rotation is not None and set(rotation) & set(frames.get("rebase") or ()):
        return "frames: a feature both in rebase and in rebase_rotation (re-base each one once)"
    return None


def needs_start(frames: Mapping | None) -> bool:
    """Whether ``frames`` re-bases anything onto the task's start."""
    return frames is not None and bool(frames.get("rebase") or frames.get("rebase_rotation"))


def in_frames(demonstrations: DemonstrationSet, frames: Mapping, start: Mapping[str, float]) -> DemonstrationSet:
    """The demonstrations with ``frames`` applied (see the module): axes first, then the re-basing onto
    ``start`` (``{feature: value}``, the task's start; every re-based feature must be in it).

    Raises
    ------
    SettingsError
        Where ``frames`` names a feature the demonstrations lack, or a re-based feature the start lacks.
    """
    names = demonstrations.feature_names
    wrong = frames_problem(frames, names)
    if wrong is not None:
        raise SettingsError(f"[demonstrations] {wrong}")
    rebased = [*(frames.get("rebase") or ()), *(frames.get("rebase_rotation") or ())]
    missing = [name for name in rebased if name not in start]
    if missing:
        given = ", ".join(start) or "none"
        raise SettingsError(
            f"[demonstrations] frames: the task gives no start value of {', '.join(missing)} to re-base on "
            f"(it gives: {given})"
        )
    out = []
    for demonstration in demonstrations:
        values = _axes(demonstration.values, names, frames.get("axes", {}))
        values = _rebased(values, names, frames.get("rebase") or (), start)
        if frames.get("rebase_rotation"):
            values = _rebased_rotation(values, names, frames["rebase_rotation"], start)
        out.append(Demonstration(demonstration.name, demonstration.times, values, names))
    metadata = {**demonstrations.metadata, "frames": dict(frames)}
    return DemonstrationSet(tuple(out), metadata, demonstrations.file_format)


def _axes(values: np.ndarray, names: Sequence[str], axes: Mapping[str, str]) -> np.ndarray:
    """``values`` (n_steps, F) with each column of ``axes`` taken from its signed source column (n_steps, F)."""
    out = np.array(values, dtype=float)
    for key, value in axes.items():
        sign, source = (-1.0, value[1:]) if value.startswith("-") else (1.0, value)
        out[:, list(names).index(key)] = sign * values[:, list(names).index(source)]
    return out


def _rebased(values: np.ndarray, names: Sequence[str], rebase: Sequence[str], start: Mapping) -> np.ndarray:
    """Each column of ``rebase`` minus its first sample plus its start value, (n_steps, F)."""
    out = np.array(values, dtype=float)
    for name in rebase:
        column = list(names).index(name)
        out[:, column] = values[:, column] - values[0, column] + float(start[name])
    return out


def _rebased_rotation(values: np.ndarray, names: Sequence[str], columns: Sequence[str], start: Mapping) -> np.ndarray:
    """The axis-angle columns (axis x, y, z, angle [deg]) as ``R(t) R(0)^T R_start``, (n_steps, F); the axis on
    the side of the start's, so that the re-based path starts at the task's own axis and angle."""
    index = [list(names).index(name) for name in columns]
    recorded = _rotations(values[:, index])
    origin_axis_angle = np.array([[float(start[name]) for name in columns]])
    origin = _rotations(origin_axis_angle)[0]
    rebased = recorded * recorded[0].inv() * origin
    rotvec = rebased.as_rotvec()
    angle = np.linalg.norm(rotvec, axis=1)
    reference = origin_axis_angle[0, :3] / max(float(np.linalg.norm(origin_axis_angle[0, :3])), 1e-12)
    axis = np.where(angle[:, None] > 1e-9, rotvec / np.maximum(angle, 1e-12)[:, None], reference)
    flip = axis @ reference < 0.0
    axis[flip] *= -1.0
    angle = np.where(flip, 2.0 * np.pi - angle, angle)
    out = np.array(values, dtype=float)
    out[:, index] = np.column_stack([axis, np.degrees(angle)])
    return out


def _rotations(axis_angle: np.ndarray) -> Rotation:
    """Axis-angles (n, 4): a unit axis and an angle [deg], as rotations (the axis normalised: recordings round)."""
    axis = axis_angle[:, :3]
    norm = np.linalg.norm(axis, axis=1, keepdims=True)
    if np.any(norm < 1e-9):
        raise SettingsError("[demonstrations] frames.rebase_rotation: an axis of zero length in the recording")
    return Rotation.from_rotvec(axis / norm * np.radians(axis_angle[:, 3:4]))
