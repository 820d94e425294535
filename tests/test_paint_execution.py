"""Paint execution (issue 4): FTE and IET paint the whole wall, as the head camera sees it, in under 1000
evaluations, with the settings of experiments/paint.toml.

The fast tests search in the kinematic environment against the goal `cgda run` would generalize, built here
without the camera: the teacher's demonstrations (same seeds as :func:`robots.teach.teach`), their true painted
percentage (which perception reproduces: test_robots_teach) and the lab's interval means (as many as the motion has samples). The slow tests run
the whole pipeline, camera included.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from cgda.execution import SearchSettings, execute
from cgda.runner.config import load_config
from cgda.tasks import get_task
from robots.kinematic import KinematicEnvironment, task_setup
from robots.tasks.paint.prediction import painted_squares
from robots.tasks.paint.teacher import truly_painted_goal

PAINT = get_task("paint")
CONFIG = load_config(Path(__file__).resolve().parents[1] / "experiments" / "paint.toml")
BUDGET = 1000  # the issue's: fewer evaluations than this


def taught_goal(seed: int, demos: int) -> np.ndarray:
    """The generalized goal (K, 1) [%] of ``demos`` correct paint demonstrations taught with ``seed``."""
    return truly_painted_goal(PAINT.scene(), seed, demos, CONFIG["generalize"]["n_intervals"])


@pytest.fixture(scope="module")
def paint_env() -> KinematicEnvironment:
    return KinematicEnvironment(task_setup("paint"))


def test_a_fast_brush_paints_what_it_passes_between_samples():
    centres = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 3.0, 0.0]])
    # Two samples on either side of the first two centres, then a stop short of the third.
    path = np.array([[0.0, -0.5, 0.0], [0.0, 1.5, 0.0], [0.0, 2.85, 0.1]])
    np.testing.assert_array_equal(painted_squares(path, centres, 0.2), [[0, 0, 0], [1, 1, 0], [1, 1, 1]])
    # Passing beside a centre, farther than the radius, paints nothing.
    np.testing.assert_array_equal(painted_squares(path + [0.3, 0.0, 0.0], centres, 0.2)[-1], [0, 0, 0])
    # At rest, a path paints only where it is.
    assert painted_squares(np.zeros((4, 3)), centres, 0.2)[:, 0].all()


def test_the_paint_search_starts_on_the_wall_with_nothing_painted(paint_env):
    setup = paint_env.setup
    wall = setup.scene.wall
    assert setup.joint_names == tuple(setup.humanoid.arm_joint_names[k] for k in PAINT.evolved_joints)
    assert len(setup.joint_names) == 3  # as the lab evolved three of TEO's joints
    np.testing.assert_allclose(
        paint_env.grasp_path(setup.start[None])[0],
        wall.centres.mean(axis=0) - [setup.scene.brush_radius, 0.0, 0.0],
        atol=1e-3,
    )
    assert paint_env.rollout(setup.start[None, None])[0, 0, 0] == 0.0
    assert np.all(setup.joint_lower >= setup.humanoid.lower[list(PAINT.evolved_joints)])
    assert np.all(setup.joint_upper <= setup.humanoid.upper[list(PAINT.evolved_joints)])


# Seeds 2 and 4: the lab's IET (no lookahead, no refinement) walks into a dead end there, 81 % and 25 % painted.
@pytest.mark.parametrize("strategy", ["fte", "iet"])
@pytest.mark.parametrize("seed", [0, 1, 2, 4])
def test_the_paint_search_paints_the_whole_wall_in_under_1000_evaluations(paint_env, strategy, seed):
    settings = CONFIG["execute"]
    goal = taught_goal(seed, CONFIG["teach"]["demos"])
    n_samples = settings["n_waypoints"] * settings["steps_per_segment"] + 1
    assert goal.shape == (n_samples, 1) and goal[0, 0] < 1.0 and goal[-1, 0] == 100.0
    result = execute(
        paint_env,
        goal,
        ("painted",),
        SearchSettings(
            strategy=strategy,
            n_waypoints=settings["n_waypoints"],
            steps_per_segment=settings["steps_per_segment"],
            population=settings["population"],
            sigma0=settings["sigma0"],
            max_evaluations=settings["max_evaluations"],
            target_fitness=settings["target_fitness"],
            seed=seed,
            # As cgda run searches: IET keeps the last stage's evaluations (FTE has one stage).
            final_evaluations=settings["final_evaluations"] if strategy == "iet" else None,
            lookahead=settings["lookahead"] if strategy == "iet" else 1,
            refine_sigma0=settings["refine_sigma0"] if strategy == "iet" else None,
        ),
    )
    assert result.evaluations < BUDGET
    # The prediction knows the physics (issue 7: the motors' velocity limits, a brush that paints only pressed
    # on the wall, a hand the wall stops, a margin on the paint radius), and still paints it all.
    assert result.best_features[-1, 0] == 100.0
    # The motion stays within the search's bounds, and what the search predicted is what the path paints.
    assert np.all(result.best_trajectory >= paint_env.joint_lower - 1e-12)
    assert np.all(result.best_trajectory <= paint_env.joint_upper + 1e-12)
    np.testing.assert_array_equal(paint_env.rollout(result.best_trajectory[None])[0], result.best_features)


@pytest.fixture(scope="module")
def paint_cache(tmp_path_factory) -> Path:
    """One cache for both strategies' runs: the second reuses the first's taught set, selection and goal."""
    return tmp_path_factory.mktemp("paint-cache")


@pytest.mark.slow
@pytest.mark.parametrize("strategy", ["fte", "iet"])
def test_cgda_run_paints_the_whole_wall_as_the_camera_sees_it(tmp_path, paint_cache, strategy):
    from cgda.runner.experiment import run_experiment

    config = copy.deepcopy(CONFIG)
    config["execute"]["strategy"] = strategy
    for section in ("teach", "verify"):
        config[section]["width"], config[section]["height"] = 320, 240
    report = run_experiment(config, tmp_path / strategy, progress=False, cache=paint_cache)
    execution = report["execution"]
    assert execution["evaluations"] < BUDGET
    # The whole wall, as the simulated brush painted it and as the camera sees it.
    assert execution["true_final_painted_percent"] == execution["final_painted_percent"] == 100.0
