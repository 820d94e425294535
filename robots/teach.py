"""Record a taught demonstration set the way the lab did: a person acts, the humanoid's head camera watches.

For each demonstration a scripted teacher (:mod:`robots.teachers`) moves the scene's objects; every 40 ms the
simulator places them, the head camera renders a frame and perception turns it into features. Output folder:

- ``demo-01.csv`` ...: the lab's layout (id, time [s], features), one file per demonstration;
- ``demonstrations.json``: task, feature names (CGDA.md's order), units, rate, each demonstration's name,
  whether it was done incorrectly and its duration, the camera and the seed;
- ``truth/demo-01.csv`` ...: the simulator's ground truth per frame (CSV with a header: time, the objects'
  true centres and, for paint, the true percentage painted).

Everything follows from the seed: the same call writes the same files.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from cgda._io import atomic_write
from cgda.demonstrations import (DEMONSTRATION_SUFFIXES, METADATA_FILE, Demonstration, DemonstrationSet,
                                 demonstration_text, save_demonstrations)
from cgda.errors import SettingsError
from cgda.progress import ProgressLine
from robots.camera import Camera
from robots.features import BLOCK_FEATURES, PAINT_FEATURES, UNITS, painted_percentage, painted_squares
from robots.humanoid import Humanoid
from robots.perception import BlockPerception, WallPerception, hold_last_seen, tracked_block_features
from robots.scenes import BlockScene, PaintScene
from robots.simulation import Simulation
from robots.teachers import RATE_HZ, BlockTeacher, Motion, PaintTeacher

TASKS = ("block-moving", "paint")
TRUTH_FOLDER = "truth"


class _Blocks:
    """The block-moving task: a red and a green cube, 13 features."""

    features = BLOCK_FEATURES
    truth_columns = ("red_x", "red_y", "red_z", "green_x", "green_y", "green_z")

    def __init__(self, simulation: Simulation, scene: BlockScene):
        self.simulation, self.scene = simulation, scene
        self.teacher = BlockTeacher(scene)
        self.perception = BlockPerception(scene.block_size, scene.workspace)

    def motions(self, rngs: list[np.random.Generator], wrong: set[int], rng: np.random.Generator) -> list[Motion]:
        sides = iter(self.teacher.sides(rng, len(rngs) - len(wrong)))
        return [self.teacher.demonstrate(r, incorrect=True) if k in wrong else
                self.teacher.demonstrate(r, side=next(sides)) for k, r in enumerate(rngs)]

    def show(self, motion: Motion, step: int) -> None:
        for name in ("red", "green"):
            self.simulation.set_position(name, motion.paths[name][step])

    def sense(self, frame) -> np.ndarray:
        """Red and green centres, shape (6,) [m], NaN where hidden."""
        return np.concatenate(self.perception.locate(frame))

    @staticmethod
    def track(sensed: np.ndarray, name: str) -> np.ndarray:
        return tracked_block_features(sensed, name)

    def truth(self, motion: Motion) -> np.ndarray:
        return np.hstack([motion.paths["red"], motion.paths["green"]])


class _Paint:
    """The paint task: a brush paints the wall's squares, 1 feature (the percentage painted)."""

    features = PAINT_FEATURES
    truth_columns = ("brush_x", "brush_y", "brush_z", "painted")

    def __init__(self, simulation: Simulation, scene: PaintScene):
        self.simulation, self.scene = simulation, scene
        self.teacher = PaintTeacher(scene)
        self.perception = WallPerception(scene.wall)
        self._painted: np.ndarray | None = None

    def motions(self, rngs: list[np.random.Generator], wrong: set[int], rng: np.random.Generator) -> list[Motion]:
        return [self.teacher.demonstrate(r, incorrect=k in wrong) for k, r in enumerate(rngs)]

    def show(self, motion: Motion, step: int) -> None:
        if step == 0:
            self._painted = painted_squares(motion.paths["brush"], self.scene.wall.centres, self.scene.wall.radius)
        self.simulation.set_position("brush", motion.paths["brush"][step])
        if step == 0 or np.any(self._painted[step] != self._painted[step - 1]):
            self.scene.show_painted(self.simulation, self._painted[step])

    def sense(self, frame) -> np.ndarray:
        return np.array([self.perception.percentage(frame)])

    @staticmethod
    def track(sensed: np.ndarray, name: str) -> np.ndarray:
        return hold_last_seen(sensed, name)

    def truth(self, motion: Motion) -> np.ndarray:
        wall = self.scene.wall
        return np.hstack([motion.paths["brush"], painted_percentage(motion.paths["brush"], wall.centres,
                                                                    wall.radius)[:, None]])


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
        self._line.show(f"{self.label}: demo {demo}/{n_demos} [{'#' * filled}{'.' * (width - filled)}] "
                        f"{self.done}/{self.total} frames, {rate:.0f} fps", final=self.done == self.total)

    def close(self) -> None:
        self._line.end()


def _validate(task: str, demos: int, incorrect: int, width: int, height: int, out: Path) -> None:
    if task not in TASKS:
        raise SettingsError(f"unknown task {task!r}; valid: {', '.join(TASKS)}")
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
        stale = sorted(p.name for p in out.iterdir()
                       if p.is_file() and p.suffix.lower() in DEMONSTRATION_SUFFIXES and p.name not in ours)
        if stale:
            raise SettingsError(f"{out}: holds other demonstration files ({', '.join(stale[:3])}); "
                                "use an empty folder")


def teach(task: str, *, demos: int = 10, incorrect: int = 2, seed: int = 0, out: str | Path,
          progress: bool = True, width: int = 640, height: int = 480, renderer: str = "auto") -> Path:
    """Record ``demos`` demonstrations of ``task`` through the humanoid's head camera.

    Parameters
    ----------
    task : {"block-moving", "paint"}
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

    Returns
    -------
    Path
        The output folder.

    Raises
    ------
    SettingsError
        For invalid arguments (the message lists the valid tasks).
    """
    out = Path(out)
    _validate(task, demos, incorrect, width, height, out)
    sequence = np.random.SeedSequence(seed)
    choice, *streams = sequence.spawn(demos + 1)
    choice_rng = np.random.default_rng(choice)
    wrong = {int(k) for k in choice_rng.choice(demos, size=incorrect, replace=False)}
    scene = BlockScene() if task == "block-moving" else PaintScene()
    humanoid = Humanoid("talos", posture=scene.posture)
    with Simulation(humanoid, renderer=renderer) as simulation:
        scene.build(simulation)
        camera = Camera(simulation, width=width, height=height)
        recorder = _Blocks(simulation, scene) if task == "block-moving" else _Paint(simulation, scene)
        motions = recorder.motions([np.random.default_rng(s) for s in streams], wrong, choice_rng)
        bar = _Progress(f"teach {task}", sum(len(m.times) for m in motions), progress)
        recorded = []
        try:
            for k, motion in enumerate(motions):
                name = f"demo-{k + 1:02d}"
                values = np.array(list(_sense(recorder, camera, motion, bar, k + 1, demos)))
                recorded.append(Demonstration(name, motion.times, recorder.track(values, name), recorder.features))
        finally:
            bar.close()
        renderer_used = simulation.renderer
    for demonstration, motion in zip(recorded, motions):
        truth = Demonstration(demonstration.name, motion.times, recorder.truth(motion), recorder.truth_columns)
        atomic_write(out / TRUTH_FOLDER / f"{demonstration.name}.csv", demonstration_text(truth, "csv"))
    k = camera.intrinsics
    metadata = {
        "task": task,
        "features": list(recorder.features),
        "units": {name: UNITS[name] for name in recorder.features},
        "rate_hz": RATE_HZ,
        "demonstrations": [{"name": d.name, "incorrect": m.incorrect, "duration_s": round(m.duration, 3)}
                           for d, m in zip(recorded, motions)],
        "seed": seed,
        "robot": humanoid.name,
        "camera": {"frame": camera.frame, "renderer": renderer_used, "width": k.width, "height": k.height,
                   "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "near_m": k.near, "far_m": k.far},
        "frame": "robot base (Talos base_link: x forward, y left, z up)",
        "truth": {"folder": TRUTH_FOLDER, "columns": ["time", *recorder.truth_columns]},
    }
    save_demonstrations(DemonstrationSet(tuple(recorded), metadata, "lab"), out, file_format="lab", metadata=metadata)
    return out


def _sense(recorder: _Blocks | _Paint, camera: Camera, motion: Motion, bar: _Progress, demo: int,
           n_demos: int) -> Iterator[np.ndarray]:
    """Each frame's features, shape (n_features,), as the objects follow the motion."""
    for step in range(len(motion.times)):
        recorder.show(motion, step)
        yield recorder.sense(camera.capture())
        bar.advance(demo, n_demos)

