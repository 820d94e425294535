"""Execution by CMA-ES on a planar three-link arm whose features are computed analytically.

cgda is robot-agnostic, so a small exact environment is a real one: the goal is what a known motion does in
it, and the search must find a motion that does the same.
"""

from __future__ import annotations

import json
import sys

import cma
import numpy as np
import pytest
from scipy.interpolate import CubicHermiteSpline, PchipInterpolator

from cgda.dtw import dtw_cost
from cgda.errors import InputError, SettingsError, UnknownChoiceError
from cgda.execution import (
    STRATEGIES,
    Environment,
    ExecutionResult,
    SearchSettings,
    execute,
    genes_to_waypoints,
    waypoints_to_trajectory,
)
from cgda.execution.search import StageSearch, _Normal
from cgda.progress import ProgressLine
from cgda.runner.checkpoint import FileCheckpoint, checkpoint_bytes, read_checkpoint

STEPS = 8  # samples per segment
KNOWN_WAYPOINTS = np.array([[-0.6, 0.2, 0.1], [0.0, 0.4, 0.3], [0.6, 0.1, 0.0]])  # [rad]


class PlanarArm:
    """Three revolute joints in a plane; the hand paints the targets it passes near.

    Features: hand x, y [m], and the percentage of targets the hand has come within ``radius`` of so far,
    which depends on the whole path, as the lab's painted wall does.
    """

    feature_names = ("x", "y", "painted")

    def __init__(self, targets: np.ndarray, radius: float = 0.05):
        self.lengths = np.array([0.4, 0.3, 0.2])  # [m]
        self.joint_lower = np.array([-1.5, -2.0, -2.0])  # [rad]
        self.joint_upper = np.array([1.5, 2.0, 2.0])  # [rad]
        self.start = np.array([0.0, 0.3, 0.3])  # [rad]
        self.targets = np.asarray(targets, dtype=float)  # (M, 2) [m]
        self.radius = radius  # [m]

    def hand(self, joints: np.ndarray) -> np.ndarray:
        """Hand positions (..., 2) [m] of joint positions (..., 3) [rad]."""
        angles = np.cumsum(joints, axis=-1)
        return np.stack([(self.lengths * np.cos(angles)).sum(-1), (self.lengths * np.sin(angles)).sum(-1)], -1)

    def rollout(self, trajectories: np.ndarray) -> np.ndarray:
        hand = self.hand(trajectories)  # (n, n_steps, 2)
        near = np.linalg.norm(hand[:, :, None, :] - self.targets, axis=-1) < self.radius
        painted = 100.0 * np.logical_or.accumulate(near, axis=1).mean(axis=-1, keepdims=True)
        return np.concatenate([hand, painted], axis=-1)


def _known_trajectory(arm: PlanarArm) -> np.ndarray:
    return waypoints_to_trajectory(arm.start, KNOWN_WAYPOINTS, STEPS)


@pytest.fixture(scope="module")
def arm() -> PlanarArm:
    # Four targets along the known motion's path: it paints 25 % per quarter of its duration.
    sketch = PlanarArm(np.empty((0, 2)))
    return PlanarArm(sketch.hand(_known_trajectory(sketch))[[6, 12, 18, 24]])


@pytest.fixture(scope="module")
def goal(arm: PlanarArm) -> np.ndarray:
    """The known motion's features, shape (25, 3): x, y, painted."""
    return arm.rollout(_known_trajectory(arm)[None])[0]


def _run(
    arm: PlanarArm, goal_values: np.ndarray, names=("x", "y"), progress=False, checkpoint=None, resume=False, **settings
) -> ExecutionResult:
    """One search, its progress shown on standard error and its checkpoint kept in a file as ``cgda run`` does."""
    line = ProgressLine(progress, sys.stderr)
    return execute(
        arm,
        goal_values,
        names,
        SearchSettings(**{"n_waypoints": 3, "steps_per_segment": STEPS, **settings}),
        progress=line.show,
        checkpoint=None if checkpoint is None else FileCheckpoint(checkpoint, resume),
    )


def _assert_same(a: ExecutionResult, b: ExecutionResult) -> None:
    for name in ("best_waypoints", "best_trajectory", "best_features", "history", "stages"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert (a.best_fitness, a.evaluations, a.stop_reason, a.settings) == (
        b.best_fitness,
        b.evaluations,
        b.stop_reason,
        b.settings,
    )


# ------------------------------------------------------------------------------------------- motion


def test_the_planar_arm_meets_the_protocol(arm, goal):
    assert isinstance(arm, Environment)
    assert goal[0, 2] == 0.0 and goal[-1, 2] == 100.0 and np.all(np.diff(goal[:, 2]) >= 0)


def test_trajectory_is_pchip_through_start_and_waypoints_at_rest_at_both_ends():
    rng = np.random.default_rng(1)
    start, waypoints = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, (4, 3))
    trajectory = waypoints_to_trajectory(start, waypoints, 5)
    assert trajectory.shape == (4 * 5 + 1, 3)
    np.testing.assert_array_equal(trajectory[0], start)
    np.testing.assert_array_equal(trajectory[5::5], waypoints)
    # Independently: scipy's PCHIP velocities at the interior knots, zero at the ends.
    knots = np.vstack([start, waypoints])
    times = np.arange(5)
    velocities = PchipInterpolator(times, knots).derivative()(times)
    velocities[[0, -1]] = 0.0
    expected = CubicHermiteSpline(times, knots, velocities)(np.linspace(0, 4, 21))
    np.testing.assert_allclose(trajectory, expected, atol=1e-12)


def test_trajectory_never_leaves_the_joint_limits(arm):
    rng = np.random.default_rng(2)
    # Genes at and beyond the bounds, where an overshooting spline would leave the limits.
    genes = rng.choice([-0.5, 0.0, 0.05, 0.95, 1.0, 1.5], size=(500, 5 * 3))
    waypoints = genes_to_waypoints(genes, arm.joint_lower, arm.joint_upper)
    assert waypoints.shape == (500, 5, 3)
    trajectories = waypoints_to_trajectory(arm.start, waypoints, 10)
    assert trajectories.shape == (500, 51, 3)
    assert np.all(trajectories >= arm.joint_lower) and np.all(trajectories <= arm.joint_upper)
    # No overshoot at all: each joint's range over the motion is exactly that of its knots.
    knots = np.concatenate([np.broadcast_to(arm.start, (500, 1, 3)), waypoints], axis=1)
    np.testing.assert_array_equal(trajectories.min(axis=1), knots.min(axis=1))
    np.testing.assert_array_equal(trajectories.max(axis=1), knots.max(axis=1))
    np.testing.assert_array_equal(trajectories[7], waypoints_to_trajectory(arm.start, waypoints[7], 10))


def test_genes_span_the_joint_range():
    lower, upper = np.array([-1.0, 0.0]), np.array([1.0, 2.0])
    np.testing.assert_array_equal(
        genes_to_waypoints(np.array([0.0, 1.0, 0.5, 0.25]), lower, upper), [[-1.0, 2.0], [0.0, 0.5]]
    )


# ------------------------------------------------------------------------------------------- search


def test_fte_reproduces_a_known_motion_s_hand_path_and_stops_on_target(arm, goal):
    start_fitness = dtw_cost(arm.rollout(np.tile(arm.start, (25, 1))[None])[0, :, :2], goal[:, :2])
    result = _run(arm, goal[:, :2], max_evaluations=1500, target_fitness=0.005)
    assert start_fitness > 0.15
    assert result.stop_reason == "target" and result.best_fitness <= 0.005
    assert result.evaluations < 1500 and result.evaluations == result.history[-1, 0]
    np.testing.assert_allclose(result.best_features[-1], goal[-1, :2], atol=0.02)  # [m]
    # The result is self-consistent: its motion, sensed again, gives its features and fitness.
    np.testing.assert_array_equal(
        result.best_trajectory, waypoints_to_trajectory(arm.start, result.best_waypoints, STEPS)
    )
    np.testing.assert_array_equal(result.best_features, arm.rollout(result.best_trajectory[None])[0, :, :2])
    assert result.best_fitness == dtw_cost(result.best_features, goal[:, :2])


def test_iet_reproduces_a_known_motion_s_hand_path(arm, goal):
    result = _run(arm, goal[:, :2], strategy="iet", max_evaluations=1500, target_fitness=0.02)
    assert result.best_fitness <= 0.02 and result.stop_reason == "target"
    assert list(np.unique(result.stages)) == [0, 1, 2]
    assert result.best_fitness == dtw_cost(arm.rollout(result.best_trajectory[None])[0, :, :2], goal[:, :2])


@pytest.mark.parametrize("strategy", ["fte", "iet"])
def test_a_path_dependent_paint_goal_is_painted_whole(arm, goal, strategy):
    start_fitness = dtw_cost(np.zeros(25), goal[:, 2])
    result = _run(arm, goal[:, 2:], ("painted",), strategy=strategy, max_evaluations=1500, target_fitness=0.0)
    assert start_fitness >= 25.0
    assert result.best_fitness == 0.0 and result.stop_reason == "target" and result.evaluations < 1500
    # Zero DTW cost: the same painted levels in the same order, each for its own time.
    assert np.array_equal(np.unique(result.best_features[:, 0]), [0, 25, 50, 75, 100])
    assert np.all(np.diff(result.best_features[:, 0]) >= 0)


class RecordingArm(PlanarArm):
    """A :class:`PlanarArm` that records the shape (candidates, samples) of each rollout's trajectories."""

    def __init__(self, targets: np.ndarray):
        super().__init__(targets)
        self.shapes: list[tuple[int, int]] = []

    def rollout(self, trajectories: np.ndarray) -> np.ndarray:
        self.shapes.append(trajectories.shape[:2])
        return super().rollout(trajectories)


def test_iet_looking_ahead_evolves_the_next_stages_waypoints_too_and_keeps_its_own(arm, goal):
    recording = RecordingArm(arm.targets)
    result = _run(recording, goal[:, :2], strategy="iet", lookahead=2, max_evaluations=210, stage_evaluations=70)
    samples = np.array([shape[1] for shape in recording.shapes])
    # Stages 0 and 1 look one waypoint ahead, the last has none left: 2, 3 and 3 waypoints rolled out.
    rolled = [sorted(set(samples[result.stages == stage])) for stage in range(3)]
    assert rolled == [[2 * STEPS + 1], [3 * STEPS + 1], [3 * STEPS + 1]]
    # The waypoints kept are those the motion goes through; the result's features are its own.
    np.testing.assert_array_equal(recording.rollout(result.best_trajectory[None])[0, :, :2], result.best_features)


def test_a_refined_iet_evolves_every_waypoint_last_and_is_never_worse_than_its_incremental_motion(arm, goal):
    settings = {"strategy": "iet", "stage_evaluations": 35, "seed": 2}
    names = ("x", "y", "painted")
    # Stopped before its last stage, a run holds its last waypoint where the one before is: the incremental
    # motion the refinement starts from.
    incremental = _run(arm, goal, names, max_evaluations=71, **settings)
    recording = RecordingArm(arm.targets)
    refined = _run(recording, goal, names, max_evaluations=78, refine_sigma0=0.05, **settings)
    assert incremental.stop_reason == "budget" and refined.settings["refine_sigma0"] == 0.05
    # The incremental motion, considered once, then one generation of every waypoint's genes.
    assert recording.shapes[-2:] == [(1, 3 * STEPS + 1), (7, 3 * STEPS + 1)] and refined.evaluations == 78
    assert refined.best_fitness <= incremental.best_fitness
    assert refined.best_fitness == dtw_cost(arm.rollout(refined.best_trajectory[None])[0], goal)


def test_goal_features_are_matched_by_name_not_position(arm, goal):
    forward = _run(arm, goal[:, :2], ("x", "y"), max_evaluations=200)
    swapped = _run(arm, goal[:, [1, 0]], ("y", "x"), max_evaluations=200)
    np.testing.assert_array_equal(forward.best_waypoints, swapped.best_waypoints)
    np.testing.assert_array_equal(forward.best_features, swapped.best_features[:, [1, 0]])


def test_iet_compares_each_prefix_with_the_same_fraction_of_the_goal():
    assert [stage.goal_points for stage in STRATEGIES["iet"](5, 17)] == [4, 7, 11, 14, 17]
    assert [stage.goal_points for stage in STRATEGIES["iet"](5, 6)] == [2, 3, 4, 5, 6]  # the lab's i + 1
    assert [(stage.first, stage.count) for stage in STRATEGIES["fte"](5, 17)] == [(0, 5)]


def test_the_budget_is_never_exceeded_and_history_only_improves(arm, goal):
    for strategy in ("fte", "iet"):
        result = _run(arm, goal, ("x", "y", "painted"), strategy=strategy, max_evaluations=300, population=9)
        assert result.stop_reason == "budget" and 300 - 9 < result.evaluations <= 300
        assert np.all(np.diff(result.history[:, 0]) == 9)
        for stage in np.unique(result.stages):
            assert np.all(np.diff(result.history[result.stages == stage, 1]) <= 0)
        assert result.best_waypoints.shape == (3, 3) and result.best_features.shape == (25, 3)


class GlobalRandomUser(PlanarArm):
    """The arm in a simulator that draws from numpy's global generator for its own purposes."""

    def rollout(self, trajectories: np.ndarray) -> np.ndarray:
        np.random.random(trajectories.shape[0])
        return super().rollout(trajectories)


def test_same_seed_same_result_whatever_the_global_random_state(arm, goal):
    first = _run(arm, goal[:, :2], strategy="iet", max_evaluations=300, seed=7)
    noisy = GlobalRandomUser(arm.targets)
    _assert_same(first, _run(noisy, goal[:, :2], strategy="iet", max_evaluations=300, seed=7))
    other = _run(arm, goal[:, :2], strategy="iet", max_evaluations=300, seed=8)
    assert not np.array_equal(first.best_waypoints, other.best_waypoints)


def test_the_population_s_bound_transformation_is_cma_s_bounds_option_bit_for_bit():
    def fitness(genes: np.ndarray) -> np.ndarray:  # rugged, with its optimum partly outside [0, 1]
        return np.abs(genes - np.linspace(-0.2, 1.2, genes.shape[1])).sum(axis=1) + np.sin(9 * genes).sum(axis=1)

    ours = StageSearch.start(np.full(6, 0.3), 0.4, 10, 5, 2)
    options = {
        "bounds": [0.0, 1.0],
        "randn": _Normal(5, 2),
        "seed": np.nan,
        "popsize": 10,
        "tolfun": 0.0,
        "tolfunhist": 0.0,
        "tolflatfitness": np.inf,
        "verbose": -9,
        "verb_disp": 0,
        "verb_log": 0,
    }
    theirs = cma.CMAEvolutionStrategy(np.full(6, 0.3), 0.4, options)
    for _ in range(150):
        asked = []
        ours.generation(lambda genes: (asked.append(genes) or fitness(genes), genes))
        solutions = np.asarray(theirs.ask())
        theirs.tell(list(solutions), fitness(solutions).tolist())
        np.testing.assert_array_equal(asked[0], solutions)
        assert np.all((asked[0] >= 0) & (asked[0] <= 1))
    assert (ours.optimizer.sigma, ours.optimizer.stop()) == (theirs.sigma, theirs.stop())
    assert ours.best_fitness == theirs.result.fbest


# ------------------------------------------------------------------------------------------- checkpoints


class Interrupted(Exception):
    pass


class InterruptedArm(PlanarArm):
    """The arm whose controlling process is killed at its ``after``-th rollout."""

    def __init__(self, targets: np.ndarray, after: int):
        super().__init__(targets)
        self.rollouts, self.after = 0, after

    def rollout(self, trajectories: np.ndarray) -> np.ndarray:
        self.rollouts += 1
        if self.rollouts == self.after:
            raise Interrupted
        return super().rollout(trajectories)


@pytest.mark.parametrize("strategy", ["fte", "iet"])
def test_resuming_an_interrupted_run_ends_as_an_uninterrupted_one(arm, goal, tmp_path, strategy):
    # The stage budget is set, not derived from max_evaluations, so that it stays the same on resume.
    settings = {"strategy": strategy, "stage_evaluations": 200, "seed": 3}
    straight = _run(arm, goal, ("x", "y", "painted"), max_evaluations=600, **settings)
    path = tmp_path / "run.checkpoint"
    # 294 = 196 (stage 1: 28 generations of 7) + 14 generations: room for those, not for the completion
    # rollout too, which the budget must keep for an unfinished IET run.
    interrupted = _run(arm, goal, ("x", "y", "painted"), max_evaluations=294, checkpoint=path, **settings)
    assert interrupted.evaluations <= 294 and interrupted.stop_reason == "budget"
    if strategy == "iet":
        # Stopped in stage 2 of 3: the last waypoint holds the second one's pose.
        assert interrupted.stages[-1] == 1
        np.testing.assert_array_equal(interrupted.best_waypoints[2], interrupted.best_waypoints[1])
        assert interrupted.best_fitness == dtw_cost(interrupted.best_features, goal)
    np.random.seed(12345)  # a new process would not have the interrupted one's global random state
    resumed = _run(arm, goal, ("x", "y", "painted"), max_evaluations=600, checkpoint=path, resume=True, **settings)
    _assert_same(straight, resumed)
    again = _run(arm, goal, ("x", "y", "painted"), max_evaluations=600, checkpoint=path, resume=True, **settings)
    _assert_same(straight, again)  # a finished run resumed with the same budget does nothing more


@pytest.mark.parametrize("strategy, extra", [("fte", {}), ("iet", {}), ("iet", {"lookahead": 2, "refine_sigma0": 0.1})])
def test_a_run_killed_between_checkpoints_resumes_to_the_uninterrupted_result(arm, goal, tmp_path, strategy, extra):
    # The checkpoint is rewritten at most once a second, so a kill loses the generations since: resuming
    # from whatever state it holds repeats them and ends where the uninterrupted run ends.
    settings = {"strategy": strategy, "max_evaluations": 420, "seed": 4, **extra}
    straight = _run(arm, goal[:, :2], **settings)
    path = tmp_path / "run.checkpoint"
    with pytest.raises(Interrupted):
        _run(InterruptedArm(arm.targets, after=30), goal[:, :2], checkpoint=path, **settings)
    assert path.exists()
    _assert_same(straight, _run(arm, goal[:, :2], checkpoint=path, resume=True, **settings))


def test_resume_without_a_checkpoint_file_starts_afresh(arm, goal, tmp_path):
    path = tmp_path / "new.checkpoint"
    resumed = _run(arm, goal[:, :2], max_evaluations=120, checkpoint=path, resume=True)
    _assert_same(_run(arm, goal[:, :2], max_evaluations=120), resumed)
    assert path.exists()


def test_a_checkpoint_refuses_other_settings_other_goals_and_foreign_files(arm, goal, tmp_path):
    path = tmp_path / "run.checkpoint"
    _run(arm, goal[:, :2], max_evaluations=60, checkpoint=path)
    with pytest.raises(InputError, match="sigma0=0.3 \\(now 0.2\\)"):
        _run(arm, goal[:, :2], max_evaluations=60, sigma0=0.2, checkpoint=path, resume=True)
    with pytest.raises(InputError, match="different goal"):
        _run(arm, goal[:, :2] + 0.1, max_evaluations=60, checkpoint=path, resume=True)
    path.write_bytes(b"not a pickle")
    with pytest.raises(InputError, match="run.checkpoint: not a readable .npz archive"):
        _run(arm, goal[:, :2], max_evaluations=60, checkpoint=path, resume=True)


def _killed_saving_every_generation(arm: PlanarArm, goal: np.ndarray, path, after: int, **settings) -> dict:
    """A search killed at its ``after``-th rollout, its checkpoint saved after every generation (interval 0): the
    checkpoint's content."""
    search = SearchSettings(**{"n_waypoints": 3, "steps_per_segment": STEPS, **settings})
    with pytest.raises(Interrupted):
        execute(
            InterruptedArm(arm.targets, after), goal, ("x", "y"), search, checkpoint=FileCheckpoint(path, interval=0)
        )
    return read_checkpoint(path)


@pytest.mark.parametrize("strategy", ["fte", "iet"])
def test_a_checkpoint_of_any_generation_rebuilds_the_optimizer_to_the_same_bytes(arm, goal, tmp_path, strategy):
    # Killed in the middle of a stage: the optimizer is rebuilt from the data alone, by asking and telling it
    # again its generations so far, to the uninterrupted run's result.
    settings = {"strategy": strategy, "max_evaluations": 420, "seed": 5}
    straight = _run(arm, goal[:, :2], **settings)
    path = tmp_path / "run.checkpoint"
    state = _killed_saving_every_generation(arm, goal[:, :2], path, after=29, **settings)["state"]
    # FTE: 28 generations of 10 in its one stage; IET: 20 of 7 in the first stage (its 140), 8 in the second.
    assert (state["stage"], state["search"]["genotypes"].shape) == (
        (0, (28, 10, 9)) if strategy == "fte" else (1, (8, 7, 3))
    )
    resumed = _run(arm, goal[:, :2], checkpoint=path, resume=True, **settings)
    assert json.dumps(resumed.to_dict()) == json.dumps(straight.to_dict())


def test_a_checkpoint_whose_generations_do_not_replay_is_refused(arm, goal, tmp_path):
    path = tmp_path / "run.checkpoint"
    content = _killed_saving_every_generation(arm, goal[:, :2], path, after=10, max_evaluations=420, seed=5)
    content["state"]["search"]["genotypes"][3, 0, 0] += 1e-12  # one candidate of one generation, altered
    path.write_bytes(checkpoint_bytes(content))
    with pytest.raises(
        InputError, match=r"run.checkpoint: not an execution checkpoint of this version \(its generations do not replay"
    ):
        _run(arm, goal[:, :2], max_evaluations=420, seed=5, checkpoint=path, resume=True)


# ------------------------------------------------------------------------------------------- interface


def test_unknown_strategy_and_feature_list_the_valid_ones(arm, goal):
    with pytest.raises(UnknownChoiceError, match="unknown strategy 'xet'; valid: fte, iet, oet"):
        _run(arm, goal[:, :2], strategy="xet")
    with pytest.raises(SettingsError, match="'oet' executes online, in the world: use execute_online"):
        _run(arm, goal[:, :2], strategy="oet")
    with pytest.raises(UnknownChoiceError, match="unknown feature 'z'; valid: painted, x, y"):
        _run(arm, goal[:, :2], ("x", "z"))


def test_settings_that_cannot_work_are_refused(arm, goal):
    with pytest.raises(SettingsError, match="max_evaluations: 9 is less than 10, one generation of 10 \\(valid: >= 10"):
        _run(arm, goal[:, :2], max_evaluations=9)
    with pytest.raises(SettingsError, match="less than 8, one generation of 7 and the completed motion's"):
        _run(arm, goal[:, :2], strategy="iet", max_evaluations=7, stage_evaluations=7)
    with pytest.raises(SettingsError, match="max_evaluations: 8 is less than 21, 3 stages of one generation of 7"):
        _run(arm, goal[:, :2], strategy="iet", max_evaluations=8)
    with pytest.raises(SettingsError, match="stage_evaluations: 6 is less than one generation of 7 \\(valid: >= 7\\)"):
        _run(arm, goal[:, :2], strategy="iet", max_evaluations=100, stage_evaluations=6)
    smallest = _run(arm, goal[:, :2], strategy="iet", max_evaluations=8, stage_evaluations=7)
    assert smallest.evaluations == 8 and smallest.best_waypoints.shape == (3, 3)
    with pytest.raises(SettingsError, match="final_rest: for an online strategy only"):
        _run(arm, goal[:, :2], final_rest=3)
    # IET keeps final_evaluations for its last stage (the other two share the rest); FTE has no last stage.
    kept = _run(arm, goal[:, :2], strategy="iet", max_evaluations=100, final_evaluations=40)
    assert kept.settings["stage_evaluations"] == 30 and kept.evaluations <= 100
    assert np.count_nonzero(kept.stages == 2) >= np.count_nonzero(kept.stages == 0)
    with pytest.raises(SettingsError, match="final_evaluations: for a search of several stages"):
        _run(arm, goal[:, :2], final_evaluations=20)
    with pytest.raises(SettingsError, match="lookahead, refine_sigma0: for a search of several stages"):
        _run(arm, goal[:, :2], lookahead=2, refine_sigma0=0.1)
    with pytest.raises(SettingsError, match="lookahead must be >= 1 stage"):
        _run(arm, goal[:, :2], strategy="iet", lookahead=0)
    with pytest.raises(SettingsError, match="refine_sigma0 must be > 0"):
        _run(arm, goal[:, :2], strategy="iet", refine_sigma0=0.0)
    with pytest.raises(SettingsError, match="goal_values"):
        _run(arm, goal, ("x", "y"))


def test_result_to_dict_is_json_and_progress_is_one_line_on_stderr(arm, goal, capsys):
    result = _run(arm, goal[:, :2], strategy="iet", max_evaluations=100, progress=True)
    assert json.loads(json.dumps(result.to_dict())) == result.to_dict()
    assert result.to_dict()["best_waypoints"] == result.best_waypoints.tolist()
    assert result.to_dict()["settings"]["stage_evaluations"] == 33
    err = capsys.readouterr().err
    assert err.endswith("\n") and err.count("\n") == 1
    assert err.rstrip().split("\r")[-1].startswith(f"IET stage 3/3: {result.evaluations}/100 evaluations, best ")


def test_a_restarted_search_keeps_its_best_and_draws_a_stream_of_its_own():
    def flat(genes):  # a plateau: every candidate ties
        return np.zeros(len(genes)), genes

    search = StageSearch.start(np.full(3, 0.1), 0.2, 6, seed=4, stage=2)
    for _ in range(3):
        search.generation(flat)
    assert search.stalled == 2  # the first generation set the best; the next two tied with it
    best = search.best_genes.copy()
    search.restart(0.2, seed=4, stage=2, mean=np.full(3, 0.5))
    assert (search.restarts, search.stalled, search.best_fitness) == (1, 0, 0.0)
    np.testing.assert_array_equal(search.best_genes, best)
    np.testing.assert_allclose(search.optimizer.mean, 0.5)
    # Its draws are neither the first run's nor random: the stage's restart stream, the same every time.
    first, again = _Normal(4, 2), _Normal(4, 2, restart=1)
    np.testing.assert_array_equal(search.optimizer.opts["randn"](5, 3), again(5, 3))
    assert not np.array_equal(_Normal(4, 2, restart=1)(5, 3), first(5, 3))


def test_a_restart_without_a_mean_starts_from_a_point_drawn_over_the_box_the_same_every_time():
    means = []
    for _ in range(2):
        search = StageSearch.start(np.full(3, 0.1), 0.2, 6, seed=4, stage=2)
        search.restart(0.2, seed=4, stage=2)
        first = search.optimizer.mean.copy()
        search.restart(0.2, seed=4, stage=2)
        means.append((first, search.optimizer.mean.copy()))
    np.testing.assert_array_equal(means[0], means[1])
    first, second = means[0]
    assert not np.allclose(first, second)  # each restart from a point of its own
    for mean in (first, second):
        assert np.all((mean >= 0.0) & (mean <= 1.0)) and not np.allclose(mean, 0.1)
