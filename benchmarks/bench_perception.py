"""Render + perceive one head-camera frame of the block scene, per renderer and resolution.

The anchor is the lab's perception loop: 40 ms a frame (25 frames per second) at 640 x 480. A ratio below 1
keeps up with it. Run: ``.venv/bin/python benchmarks/bench_perception.py [--frames N]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from robots.camera import Camera
from robots.humanoid import Humanoid
from robots.simulation import Simulation
from robots.tasks.block_moving.perception import BlockPerception
from robots.tasks.block_moving.scene import BlockScene
from robots.tasks.block_moving.teacher import BlockTeacher

ANCHOR_MS = 40.0


def bench(renderer: str, width: int, height: int, frames: int) -> tuple[float, float, float]:
    """Median milliseconds per frame: (render, perceive, both), over a correct demonstration's frames."""
    scene = BlockScene()
    motion = BlockTeacher(scene).demonstrate(np.random.default_rng(0), side=1.0)
    with Simulation(Humanoid(posture=scene.posture), renderer=renderer) as simulation:
        scene.build(simulation)
        camera = Camera(simulation, width=width, height=height)
        perception = BlockPerception(scene.block_size, scene.workspace)
        render, perceive = [], []
        for step in np.linspace(0, len(motion.times) - 1, frames + 2).astype(int):
            for name in ("red", "green"):
                simulation.set_position(name, motion.paths[name][step])
            start = time.perf_counter()
            frame = camera.capture()
            middle = time.perf_counter()
            perception.features(frame)
            end = time.perf_counter()
            render.append(middle - start)
            perceive.append(end - middle)
    render, perceive = 1e3 * np.array(render[2:]), 1e3 * np.array(perceive[2:])  # the first renders warm up
    return float(np.median(render)), float(np.median(perceive)), float(np.median(render + perceive))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40)
    frames = parser.parse_args().frames
    print(f"{'renderer':8} {'size':>9} {'render ms':>10} {'perceive ms':>12} {'total ms':>9} {'x 40 ms':>8}")
    for renderer in ("egl", "tiny"):
        for width, height in ((640, 480), (320, 240)):
            render, perceive, total = bench(renderer, width, height, frames)
            print(
                f"{renderer:8} {width:>4}x{height:<4} {render:10.1f} {perceive:12.1f} {total:9.1f} "
                f"{total / ANCHOR_MS:8.2f}"
            )


if __name__ == "__main__":
    main()
