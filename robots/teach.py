"""Record a taught demonstration set the way the lab did: a person acts, the humanoid's head camera watches.

Each demonstration is recorded in a world of its own (a new simulation, the scene as built), so it depends
on the task, the seed, its index and the camera settings only, not on the demonstrations before it: the
runner may record them in parallel processes and save them together (:func:`record_demonstration`,
:func:`save_taught`). For each, the task's scripted teacher (:mod:`robots.teachers`) moves the scene's objects by hand:
the hand carries an object along the teacher's path (so what it carries pushes what it meets), and lets go
where the path stops moving it (the object then falls and settles). The physics runs between the frames;
every 40 ms the head camera renders a frame and perception turns it into features. Output folder:

- ``demo-01.csv`` ...: the lab's layout (id, time [s], features), one file per demonstration;
- ``demonstrations.json``: task, feature names (CGDA.md's order), units, rate, each demonstration's name,
  whether it was done incorrectly and its duration, the camera and the seed;
- ``truth/demo-01.csv`` ...: the simulator's ground truth per frame, read from its state (CSV with a header:
  time and the task's truth columns, such as the objects' centres);
- ``seen/demo-01.csv`` ...: per frame and feature, 1 where the camera measured it, 0 where it did not see it
  and the value is the tracker's (the last sighting held: an object hidden for a moment behind another, say)
  (CSV with a header: time and the features).

A feature not seen keeps its last sighting, as the lab's tracker did, also at a demonstration's end (the person's
arm may still hide a block there as they withdraw); the mask says which samples those are.

Everything follows from the seed: the same call writes the same files.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from cgda._io import atomic_write
from cgda.demonstrations import (
    DEMONSTRATION_SUFFIXES,
    METADATA_FILE,
    Demonstration,
    DemonstrationSet,
    demonstration_text,
    save_demonstrations,
)
from cgda.errors import SettingsError
from cgda.progress import ProgressLine
from robots.camera import Camera
from robots.humanoid import Humanoid, check_urdf
from robots.simulation import TIME_STEP, Simulation
from robots.teachers import RATE_HZ, Motion
from robots.world import TaskWorld, task_world

TRUTH_FOLDER = "truth"
SEEN_FOLDER = "seen"


class _Progress:
    """A progress bar of the frames recorded, on one line of standard error."""

    def __init__(self, label: str, total: int, enabled: bool):
        self.label, self.total = label, total
        self.done = 0
        self._line = ProgressLine(enabled, sys.stderr)
        self._start = time.monotonic()

    def advance(self, demo: int, n_demos: int) -> None:
        self.done += 1
        width = 30
        filled = int(width * self.done / self.total)
        rate = self.done / max(time.monotonic() - self._start, 1e-9)
        self._line.show(
            f"{self.label}: demo {demo}/{n_demos} [{'#' * filled}{'.' * (width - filled)}] "
            f"{self.done}/{self.total} frames, {rate:.0f} fps",
            final=self.done == self.total,
        )

    def close(self) -> None:
        self._line.end()


def _validate(demos: int, incorrect: int, width: int, height: int, out: Path) -> None:
    if not isinstance(demos, (int, np.integer)) or demos < 1:
        raise SettingsError(f"--demos must be an integer >= 1, not {demos!r}")
    if not isinstance(incorrect, (int, np.integer)) or not 0 <= incorrect <= demos:
        raise SettingsError(f"--incorrect must be an integer from 0 to --demos ({demos}), not {incorrect!r}")
    if width < 16 or height < 16:
        raise SettingsError(f"image size {width} x {height}: both must be >= 16 pixels")
    if out.exists() and not out.is_dir():
        raise SettingsError(f"{out}: exists and is not a folder")
    if out.is_dir():
        ours = {f"demo-{k:02d}.csv" for k in range(1, demos + 1)} | {METADATA_FILE}
        stale = sorted(
            p.name
            for p in out.iterdir()
            if p.is_file() and p.suffix.lower() in DEMONSTRATION_SUFFIXES and p.name not in ours
        )
        if stale:
            raise SettingsError(f"{out}: holds other demonstration files ({', '.join(stale[:3])}); use an empty folder")


def teach(
    task: TaskWorld | str,
    *,
    demos: int = 10,
    incorrect: int = 2,
    seed: int = 0,
    out: str | Path,
    progress: bool = True,
    width: int = 640,
    height: int = 480,
    renderer: str = "auto",
    robot: str = "talos",
    world: Mapping | None = None,
) -> Path:
    """Record ``demos`` demonstrations of ``task`` through the humanoid's head camera, one after the other
    in this process (each in a world of its own: :func:`record_demonstration`), and save them.

    Parameters
    ----------
    task : TaskWorld or str
        The task, or its registered name.
    demos : int
        How many demonstrations (the DMF paper: 10).
    incorrect : int
        How many of them are done wrong on purpose (the paper: 2); which ones follows from the seed.
    seed : int
    out : path
        Folder to write into (created if needed; it must not hold other demonstration files).
    progress : bool
        Draw a progress bar on standard error.
    width, height : int
        Camera image size [px].
    renderer : {"auto", "egl", "tiny"}
    robot : str
        The humanoid whose head camera watches (a key of :data:`robots.humanoid.MODELS`).
    world : dict or None
        The task's ``[world]`` values (:meth:`robots.world.TaskWorld.world_scene`); None for its defaults.

    Returns
    -------
    Path
        The output folder.

    Raises
    ------
    UnknownChoiceError
        For a task name not registered (the message lists the valid ones).
    SettingsError
        For invalid arguments.
    """
    task = task_world(task)
    out = Path(out)
    _validate(demos, incorrect, width, height, out)
    frames = sum(len(m.times) for m in _motions(task, task.world_scene(world), demos, incorrect, seed)[1])
    bar = _Progress(f"teach {task.name}", frames, progress)
    try:
        recorded = [
            record_demonstration(
                task,
                k,
                demos=demos,
                incorrect=incorrect,
                seed=seed,
                width=width,
                height=height,
                renderer=renderer,
                robot=robot,
                world=world,
                advance=partial(bar.advance, k + 1, demos),
            )
            for k in range(demos)
        ]
    finally:
        bar.close()
    return save_taught(task, recorded, seed=seed, out=out)


@dataclass(frozen=True)
class Recorded:
    """One demonstration as recorded (:func:`record_demonstration`), ready to be saved with the others.

    Attributes
    ----------
    demonstration : Demonstration
        The features the camera perceived, (n_steps, F).
    truth : Demonstration
        The simulator's ground truth at the same frames, (n_steps, T).
    seen : Demonstration
        Where the camera saw each feature at those frames, (n_steps, F): 1 seen, 0 held from the last sighting.
    incorrect : bool
        Whether the teacher did it wrong on purpose.
    duration : float
        [s]
    recording : dict
        How it was recorded (robot, camera, renderer): the taught set's metadata, the same for each of its
        demonstrations.
    """

    demonstration: Demonstration
    truth: Demonstration
    seen: Demonstration
    incorrect: bool
    duration: float
    recording: dict


def record_demonstration(
    task: TaskWorld | str,
    index: int,
    *,
    demos: int,
    incorrect: int,
    seed: int,
    width: int = 640,
    height: int = 480,
    renderer: str = "auto",
    robot: str = "talos",
    world: Mapping | None = None,
    advance: Callable[[], None] = lambda: None,
) -> Recorded:
    """Demonstration ``index`` (from 0) of a taught set of ``demos``, recorded in a world of its own.

    A new simulation is built for it, so that nothing of another demonstration (an object left where it fell,
    a body's velocity, the solver's warm start) carries over: the result is a function of the arguments
    only, the same whether it is recorded alone, after the others or in another process. ``advance`` is
    called after each frame. The arguments are :func:`teach`'s.
    """
    task = task_world(task)
    if not 0 <= index < demos:
        raise SettingsError(f"demonstration index {index} is outside 0 to {demos - 1}")
    scene = task.world_scene(world)
    wrong, motions = _motions(task, scene, demos, incorrect, seed)
    motion = motions[index]
    check_urdf(robot)
    # The demonstrating robot holds tools as the executing one does (a kinesthetic teacher guides its hand).
    humanoid = Humanoid(robot, posture=scene.posture, reach=task.reach)
    # Acting only where the robot holds the object while taught (its fingers close on it); a person's hand
    # carries it otherwise, in the lighter world the taught sets have always been recorded in.
    with Simulation(humanoid, renderer=renderer, acting=task.kinesthetic) as simulation:
        scene.build(simulation)
        camera = Camera(simulation, width=width, height=height)
        sensed, truth = _record(task, simulation, scene, task.perception(scene), camera, motion, advance)
        renderer_used = simulation.renderer
    name = f"demo-{index + 1:02d}"
    k = camera.intrinsics
    recording = {
        "robot": humanoid.name,
        "camera": {
            "frame": camera.frame,
            "renderer": renderer_used,
            "width": k.width,
            "height": k.height,
            "fx": k.fx,
            "fy": k.fy,
            "cx": k.cx,
            "cy": k.cy,
            "near_m": k.near,
            "far_m": k.far,
        },
    }
    return Recorded(
        Demonstration(name, motion.times, task.track(sensed, name), task.feature_names),
        Demonstration(name, motion.times, truth, task.truth_columns),
        _seen(task, sensed, name, motion.times),
        motion.incorrect,
        motion.duration,
        recording,
    )


def save_taught(task: TaskWorld | str, recorded: Sequence[Recorded], *, seed: int, out: str | Path) -> Path:
    """Write the recorded demonstrations (in their order) as a taught set into ``out`` (see the module's
    description); return ``out``."""
    task = task_world(task)
    out = Path(out)
    for item in recorded:
        atomic_write(out / TRUTH_FOLDER / f"{item.truth.name}.csv", demonstration_text(item.truth, "csv"))
        atomic_write(out / SEEN_FOLDER / f"{item.seen.name}.csv", demonstration_text(item.seen, "csv"))
    recording = recorded[0].recording
    metadata = {
        "task": task.name,
        "features": list(task.feature_names),
        "units": {name: task.units[name] for name in task.feature_names},
        "rate_hz": RATE_HZ,
        "demonstrations": [
            {"name": item.demonstration.name, "incorrect": item.incorrect, "duration_s": round(item.duration, 3)}
            for item in recorded
        ],
        "seed": seed,
        "robot": recording["robot"],
        "camera": recording["camera"],
        "frame": f"robot base ({recording['robot']}'s base link: x forward, y left, z up)",
        "physics": {"time_step_s": TIME_STEP},
        "truth": {"folder": TRUTH_FOLDER, "columns": ["time", *task.truth_columns]},
    }
    demonstrations = DemonstrationSet(tuple(item.demonstration for item in recorded), metadata, "lab")
    save_demonstrations(demonstrations, out, file_format="lab", metadata=metadata)
    return out


def _seen(task: TaskWorld, sensed: np.ndarray, name: str, times: np.ndarray) -> Demonstration:
    """Where the camera saw each feature of a demonstration's raw measurements ``sensed`` (n_steps, R) at ``times``
    (n_steps,) [s], (n_steps, F) of 1 and 0. A feature not seen (even at the end, where the person's arm may
    still hide a block) keeps its last sighting in the demonstration, as the lab's tracker did; this mask says
    which samples those are."""
    seen = task.seen(sensed)
    return Demonstration(name, times, seen.features.astype(float), task.feature_names)


def _motions(task: TaskWorld, scene, demos: int, incorrect: int, seed: int) -> tuple[set[int], list[Motion]]:
    """Which demonstrations are done wrong, and every demonstration's scripted motion: all follow from the seed."""
    choice, *streams = np.random.SeedSequence(seed).spawn(demos + 1)
    choice_rng = np.random.default_rng(choice)
    wrong = {int(k) for k in choice_rng.choice(demos, size=incorrect, replace=False)}
    return wrong, task.motions(scene, [np.random.default_rng(s) for s in streams], wrong, choice_rng)


def _record(
    task: TaskWorld, simulation: Simulation, scene, sensor, camera: Camera, motion: Motion, advance
) -> tuple[np.ndarray, np.ndarray]:
    """One demonstration: the raw measurements (n_steps, R) of each frame and the truth (n_steps, T) at it."""
    state: dict = {}
    task.reset_world(simulation, scene)
    sensed, truth = [], []
    for step, time_s in enumerate(motion.times):
        task.show(simulation, scene, motion, step)
        if step > 0:
            previous = motion.times[step - 1]
            task.advance(simulation, scene, state, int(round(time_s / TIME_STEP)) - int(round(previous / TIME_STEP)))
        sensed.append(sensor.sense(camera.capture()))
        truth.append(task.truth(simulation, scene, state))
        advance()
    return np.array(sensed), np.array(truth)
