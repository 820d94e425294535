"""Fitness evaluations per second in the executor's inner loop, against the named anchors, in the same run.

One evaluation: the joint trajectory of one candidate (W = 5 waypoints, 10 steps per segment: 51 samples)
-> the held object's path -> the task's features at every sample -> DTW (``population_fitness``) to a fixed
goal (a reference motion's features at the experiments' goal points: 10 for block-moving, 193 for paint).
Batches: a CMA-ES population (16) and a large batch (256). Per task, the path comes from

- **ours**: ``KinematicEnvironment.rollout`` of the whole batch (numba product of exponentials);
- **pinocchio-loop**: Pinocchio's ``forwardKinematics`` + ``updateFramePlacement`` of the hand frame, one
  configuration per Python call, times the grasp offset;
- **pybullet-step**: a PyBullet ``Simulation`` without camera, the arm placed (``set_arm``) then ``hand_pose``
  per sample. Nothing is stepped or held: this anchor's rate is an upper bound for PyBullet's kinematics;
- **pybullet-sensed**: ``SensedEnvironment`` verification of ONE motion at 320 x 240 (the physics at 240 Hz,
  render + perceive every sample; EGL where it loads, else PyBullet's software renderer), to show why the inner
  loop neither renders nor steps.

Two more rows split ours: its forward kinematics alone and the DTW alone (the features are the rest).

Everything but the grasp poses is the same code for all: the motors' velocity limits on the arm trajectories,
the task's features from the poses (the world's stops and pushes, the hand's hull against the table and the
wall), the DTW and the goal. Before any ratio is printed, the anchors' features are checked against ours (max
|difference|, in m or %): beyond the tolerance the benchmark stops with exit status 1, as the comparison would
not be fair. Last, a short real ``execute`` run
(FTE, population 16, 400 evaluations) on the kinematic environment gives evaluations/s with CMA-ES included.
Timings are the best of ``--repeat`` runs; ``--quick`` uses a large batch of 64 and skips pybullet-sensed.

    .venv/bin/python benchmarks/bench_execution.py [--repeat 3] [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import pinocchio as pin
from timing import best_time

from cgda.errors import SettingsError
from cgda.execution import SearchSettings, execute, genes_to_waypoints, population_fitness, waypoints_to_trajectory
from cgda.tasks import task_names
from robots.kinematic import FRAME_PERIOD, KinematicEnvironment, TaskSetup, speed_limited, task_setup
from robots.sensed import SensedEnvironment
from robots.simulation import Simulation, quiet

N_WAYPOINTS = 5
STEPS_PER_SEGMENT = 10
POPULATION = 16
GOAL_POINTS = {"block-moving": 10, "paint": 193}  # as in experiments/*.toml
EXECUTE_EVALUATIONS = 400
OURS = "ours (numba FK)"
TOLERANCE = {"m": 1e-6, "%": 1e-9}  # anchors' features against ours


def followed(setup: TaskSetup, trajectories: np.ndarray) -> np.ndarray:
    """Whole-arm trajectories (..., n_steps, n_arm) as the motors follow the evolved joints' (..., n_steps, J)."""
    return speed_limited(setup.arm_trajectories(trajectories), setup.humanoid.speed * FRAME_PERIOD)


def candidate_trajectories(setup: TaskSetup, n: int, seed: int) -> np.ndarray:
    """Joint trajectories (n, 51, J) [rad] of candidates drawn uniformly over the search space."""
    genes = np.random.default_rng(seed).uniform(size=(n, N_WAYPOINTS * setup.start.shape[0]))
    waypoints = genes_to_waypoints(genes, setup.joint_lower, setup.joint_upper)
    return waypoints_to_trajectory(setup.start, waypoints, STEPS_PER_SEGMENT)


class PinocchioLoop:
    """Anchor: the task's features with Pinocchio's forward kinematics, one configuration per Python call."""

    def __init__(self, setup: TaskSetup):
        humanoid = setup.humanoid
        self.setup = setup
        self.model = humanoid.model
        self.data = self.model.createData()
        self.frame = self.model.getFrameId(humanoid.hand_frame)
        self.grasp = pin.SE3(np.eye(3), humanoid.grasp_offset)
        self.arm_q = [self.model.idx_qs[self.model.getJointId(name)] for name in humanoid.arm_joint_names]
        self.reference = humanoid.reference_configuration

    def rollout(self, trajectories: np.ndarray) -> np.ndarray:
        arm = followed(self.setup, trajectories)
        q = np.broadcast_to(self.reference, arm.shape[:-1] + self.reference.shape).copy()
        q[..., self.arm_q] = arm
        flat = q.reshape(-1, self.reference.shape[0])
        poses = np.empty((flat.shape[0], 4, 4))
        for index, configuration in enumerate(flat):
            pin.forwardKinematics(self.model, self.data, configuration)
            poses[index] = (pin.updateFramePlacement(self.model, self.data, self.frame) * self.grasp).homogeneous
        return self.setup.features_from_poses(poses.reshape(arm.shape[:-1] + (4, 4)))


class PyBulletStep:
    """Anchor: the task's features read from PyBullet, the arm reset to every sample in turn."""

    def __init__(self, setup: TaskSetup):
        self.setup = setup
        # No camera, so the renderer is never used; "tiny" saves loading the EGL plugin.
        with quiet():
            self.simulation = Simulation(setup.humanoid, renderer="tiny")

    def rollout(self, trajectories: np.ndarray) -> np.ndarray:
        arm = followed(self.setup, trajectories)
        flat = arm.reshape(-1, arm.shape[-1])
        poses = np.empty((flat.shape[0], 4, 4))
        for index, angles in enumerate(flat):
            self.simulation.set_arm(angles)
            poses[index] = self.simulation.hand_pose()
        return self.setup.features_from_poses(poses.reshape(arm.shape[:-1] + (4, 4)))

    def close(self) -> None:
        self.simulation.close()


def sensed_seconds(setup: TaskSetup, trajectory: np.ndarray, goal: np.ndarray) -> tuple[str, float, float]:
    """(renderer, seconds, max |simulated truth - ours|) of one physical, sensed evaluation of ``trajectory`` at
    320 x 240 (a random motion: the world may well disagree with the prediction)."""
    for renderer in ("egl", "tiny"):
        with SensedEnvironment(setup, width=320, height=240, renderer=renderer) as sensed:
            try:
                # A two-sample replay builds the world and warms the renderer up outside the timing.
                with quiet():
                    sensed.verify(trajectory[:2])
            except SettingsError:
                continue  # no EGL here: the software renderer
            start = time.perf_counter()
            verification = sensed.verify(trajectory)
            population_fitness(verification.perceived[None], goal)
            elapsed = time.perf_counter() - start
        truth_error = np.abs(verification.truth - KinematicEnvironment(setup).rollout(trajectory[None])[0]).max()
        return renderer, elapsed, float(truth_error)
    raise SettingsError("neither PyBullet renderer works here")


def agreement(setup: TaskSetup, methods: dict, batches: tuple[int, ...], unit: str) -> bool:
    """Print each anchor's largest feature difference from ours; True if all are within the tolerance."""
    agree = True
    for batch in batches:
        trajectories = candidate_trajectories(setup, batch, seed=0)
        features = methods[OURS](trajectories)
        for name in ("pinocchio-loop", "pybullet-step"):
            error = float(np.abs(methods[name](trajectories) - features).max())
            within = error < TOLERANCE[unit]
            agree &= within
            print(
                f"  {batch:5d}  max |{name} - ours| = {error:.1e} {unit}"
                + ("" if within else f"  EXCEEDS the tolerance of {TOLERANCE[unit]:.0e} {unit}")
            )
    return agree


def run(task: str, batches: tuple[int, ...], repeat: int, sensed: bool) -> bool:
    """Print the task's table; False (and no ratios) if the anchors' features disagree with ours."""
    setup = task_setup(task)
    ours = KinematicEnvironment(setup)
    reference = ours.rollout(candidate_trajectories(setup, 1, seed=1))[0]
    goal = reference[np.linspace(0, reference.shape[0] - 1, GOAL_POINTS[task]).round().astype(int)]
    unit = "/".join(sorted({setup.task.units[name] for name in setup.feature_names}))
    pinocchio, pybullet = PinocchioLoop(setup), PyBulletStep(setup)
    methods = {OURS: ours.rollout, "pinocchio-loop": pinocchio.rollout, "pybullet-step": pybullet.rollout}
    n_features = len(setup.feature_names)
    print(
        f"\n{task}: {n_features} feature{'s' * (n_features > 1)} [{unit}], {setup.start.shape[0]} joints, "
        f"{N_WAYPOINTS * STEPS_PER_SEGMENT + 1} samples per motion, goal of {goal.shape[0]} points"
    )
    if not agreement(setup, methods, batches, unit):
        pybullet.close()
        return False
    print(f"  {'batch':>5}  {'method':16} {'evaluations/s':>14} {'us/evaluation':>14} {'ours/anchor':>12}")
    ours_rate = {}  # batch -> evaluations/s
    for batch in batches:
        trajectories = candidate_trajectories(setup, batch, seed=0)
        population_fitness(ours.rollout(trajectories[:2]), goal)  # load numba's cache outside the timing
        rates = {}
        for name, rollout in methods.items():
            elapsed = best_time(lambda: population_fitness(rollout(trajectories), goal), repeat)
            rates[name] = batch / elapsed
            ratio = "" if name == OURS else f"{rates[OURS] / rates[name]:11.1f}x"
            print(f"  {batch:5d}  {name:16} {rates[name]:14,.0f} {elapsed / batch * 1e6:14.1f} {ratio:>12}")
        ours_rate[batch] = rates[OURS]
        # Where ours spends its time: the forward kinematics, then the DTW; features are the rest.
        kinematics = best_time(lambda: ours.grasp_path(trajectories), repeat)
        features = ours.rollout(trajectories)
        dtw = best_time(lambda: population_fitness(features, goal), repeat)
        for part, seconds in (("(ours: FK only)", kinematics), ("(DTW only)", dtw)):
            print(f"  {batch:5d}  {part:16} {batch / seconds:14,.0f} {seconds / batch * 1e6:14.1f}")
    pybullet.close()
    if sensed:
        trajectory = candidate_trajectories(setup, 1, seed=0)[0]
        renderer, seconds, truth_error = sensed_seconds(setup, trajectory, goal)
        print(
            f"  {1:5d}  {'pybullet-sensed':16} {1 / seconds:14.2f} {seconds * 1e6:14,.0f} "
            f"{ours_rate[POPULATION] * seconds:11,.0f}x   ({renderer}, 320x240, {seconds:.2f} s; "
            f"max |simulated truth - ours| = {truth_error:.3g} {unit})"
        )

    def search():
        return execute(
            ours,
            goal,
            setup.feature_names,
            SearchSettings(
                n_waypoints=N_WAYPOINTS,
                steps_per_segment=STEPS_PER_SEGMENT,
                population=POPULATION,
                max_evaluations=EXECUTE_EVALUATIONS,
            ),
        )

    # The first run warms cma up outside the timing; the timed runs repeat its result (same seed).
    result = search()
    elapsed = best_time(search, repeat)
    print(
        f"  execute FTE, population {POPULATION}: {result.evaluations} evaluations in {elapsed:.3f} s = "
        f"{result.evaluations / elapsed:,.0f} evaluations/s end to end ({result.stop_reason}, best fitness "
        f"{result.best_fitness:.3g}); the inner loop alone is "
        f"{100 * result.evaluations / ours_rate[POPULATION] / elapsed:.0f} % of that time"
    )
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="a large batch of 64 instead of 256, no sensed replay")
    args = parser.parse_args()
    batches = (POPULATION, 64 if args.quick else 256)
    for task in task_names():
        if not run(task, batches, args.repeat, sensed=not args.quick):
            sys.exit(f"{task}: the anchors' features differ from ours: the comparison is not fair, no ratio printed")


if __name__ == "__main__":
    main()
