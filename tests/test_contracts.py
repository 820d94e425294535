"""What everything registered must satisfy, one test per kind parametrized over every member of its registry
(the tslearn ``check_estimator`` idea): the built-in stages, generalizers, strategies, engines, steps and tasks,
and the examples of one's own in tests/plugins/ (a strategy, a stage, an engine and a step, each added in one
file).

The examples are registered for this module's tests only (registries are process-wide: other tests list the
built-in names)."""

from __future__ import annotations

import inspect
import json
import math
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from cgda.demonstrations import Demonstration, DemonstrationSet, name_problem
from cgda.errors import SettingsError
from cgda.execution import STRATEGIES, SearchSettings, execute, execute_online, waypoints_to_trajectory
from cgda.execution.strategies import stages_problem
from cgda.generalization import GENERALIZERS, GoalTrajectory
from cgda.plugins import load_plugins
from cgda.registry import Registry
from cgda.runner.engines import ENGINES, run_job
from cgda.runner.steps import STEPS, Step, ordered
from cgda.stages import STAGES, call
from cgda.tasks import TASKS, Task

PLUGINS = Path(__file__).resolve().parent / "plugins"
EXAMPLES = ("halves_strategy", "center_normalization", "thread_engine", "smoothness_step")
REGISTRIES: tuple[Registry, ...] = (*STAGES.values(), GENERALIZERS, STRATEGIES, ENGINES, STEPS, TASKS)


@contextmanager
def examples() -> Iterator[None]:
    """The example plugins registered (and their modules imported) while inside; as before afterwards."""
    before = {id(registry): set(registry) for registry in REGISTRIES}
    modules = set(sys.modules)
    load_plugins(EXAMPLES, [PLUGINS])
    try:
        yield
    finally:
        for registry in REGISTRIES:
            for name in set(registry) - before[id(registry)]:
                del registry[name]
        # Only the examples' own modules go: a library's module first imported meanwhile (numpy.fft, numba's
        # registries) cannot be imported twice in one process.
        for name in set(sys.modules) - modules:
            if str(getattr(sys.modules[name], "__file__", None) or "").startswith(str(PLUGINS)):
                del sys.modules[name]


with examples():
    MEMBERS = {id(registry): sorted(registry) for registry in REGISTRIES}


def members(registry: Registry) -> list[str]:
    return MEMBERS[id(registry)]


@pytest.fixture(scope="module", autouse=True)
def with_examples() -> Iterator[None]:
    with examples():
        yield


def test_the_examples_are_among_the_members():
    assert "halves" in members(STRATEGIES) and "center" in members(STAGES["normalization"])
    assert "threads" in members(ENGINES) and "smoothness" in members(STEPS)


# ------------------------------------------------------------------------------------------- DMF's stages


def series(count: int = 5, n_features: int = 3) -> list[np.ndarray]:
    """``count`` series (n_steps_r, F) of different lengths; the third one far from the others."""
    rng = np.random.default_rng(0)
    return [rng.normal(5.0 * (r == 2), 1.0, (20 + 3 * r, n_features)) for r in range(count)]


@pytest.mark.parametrize("name", members(STAGES["normalization"]))
def test_every_normalization_keeps_the_shapes(name):
    values = series()
    limits = np.array([[-10.0] * 3, [10.0] * 3])  # (2, F): lo, hi
    normalized = STAGES["normalization"].choose(name)(values, limits)
    assert [v.shape for v in normalized] == [v.shape for v in values]
    assert all(np.all(np.isfinite(v)) for v in normalized)


@pytest.mark.parametrize("name", members(STAGES["reduction"]))
def test_every_reduction_gives_a_finite_series(name):
    reduced = STAGES["reduction"].choose(name)(series()[0])
    assert reduced.ndim == 2 and reduced.shape[0] >= 1 and np.all(np.isfinite(reduced))


@pytest.mark.parametrize("name", members(STAGES["dissimilarity"]))
def test_every_dissimilarity_is_symmetric_with_a_zero_diagonal(name):
    matrix = STAGES["dissimilarity"].choose(name)(series(), band=None, n_jobs=1)
    assert matrix.shape == (5, 5)
    np.testing.assert_allclose(matrix, matrix.T)
    np.testing.assert_array_equal(np.diag(matrix), 0.0)
    assert np.all(matrix >= 0)


@pytest.mark.parametrize("name", members(STAGES["mapping"]))
def test_every_mapping_scores_each_item(name):
    matrix = STAGES["dissimilarity"].choose("euclidean")(series(), band=None, n_jobs=1)
    scores, embedding = STAGES["mapping"].choose(name)(matrix)
    assert scores.shape == (5,) and np.all(np.isfinite(scores))
    assert embedding is None or embedding.shape[0] == 5
    assert int(np.argmax(scores)) == 2  # the far series scores highest


@pytest.mark.parametrize("name", members(STAGES["filter"]))
def test_every_filter_gives_floats_and_bools(name):
    scores = np.array([1.0, 1.1, 9.0, 0.9, 1.05])
    zscores, discard = STAGES["filter"].choose(name)(scores, None, 0.5)
    assert zscores.shape == discard.shape == (5,)
    assert zscores.dtype.kind == "f" and discard.dtype == bool


def boundary_arguments(kind: str) -> tuple[tuple, dict]:
    """What the selection gives a stage of ``kind``: arguments and keywords, from five series (R = 5)."""
    matrix = STAGES["dissimilarity"].choose("euclidean")(series(), band=None, n_jobs=1)
    return {
        "normalization": ((series(), np.array([[-10.0] * 3, [10.0] * 3])), {}),
        "reduction": ((series()[0],), {}),
        "dissimilarity": ((series(),), {"band": None, "n_jobs": 1}),
        "mapping": ((matrix,), {}),
        "filter": ((np.array([1.0, 1.1, 9.0, 0.9, 1.05]), None, 0.5), {}),
    }[kind]


@pytest.mark.parametrize(
    "kind, name", [(kind, name) for kind, registry in STAGES.items() for name in members(registry)]
)
def test_every_stage_passes_the_registry_boundary(kind, name):
    # The selection calls every stage through cgda.stages.call, which refuses what breaks the kind's contract.
    args, keywords = boundary_arguments(kind)
    assert call(kind, name, *args, **keywords) is not None


# ------------------------------------------------------------------------------------------ generalizers


@pytest.mark.parametrize("name", members(GENERALIZERS))
def test_every_generalizer_gives_a_goal_of_the_demonstrated_features(name):
    times = np.linspace(0.0, 4.0, 41)
    values = np.column_stack([np.sin(times), times])
    demonstrations = [Demonstration(f"d{k}", times, values + 0.01 * k, ("a", "b")) for k in range(3)]
    goal = GENERALIZERS.choose(name)(demonstrations)
    assert isinstance(goal, GoalTrajectory) and goal.feature_names == ("a", "b")
    assert goal.values.shape == (goal.times.shape[0], 2) and np.all(np.isfinite(goal.values))
    assert goal.times[0] >= 0.0 and goal.times[-1] <= 1.0 and np.all(np.diff(goal.times) > 0)


# ------------------------------------------------------------------------------------------- strategies


class Arm:
    """Two revolute joints in a plane; the features are the hand's position [m]."""

    feature_names = ("x", "y")
    joint_lower = np.array([-1.5, -2.0])  # [rad]
    joint_upper = np.array([1.5, 2.0])  # [rad]
    start = np.array([0.0, 0.3])  # [rad]

    def rollout(self, trajectories: np.ndarray) -> np.ndarray:
        """(n, n_steps, 2) [rad] -> (n, n_steps, 2) [m]."""
        angles = np.cumsum(trajectories, axis=-1)
        lengths = np.array([0.4, 0.3])
        return np.stack([(lengths * np.cos(angles)).sum(-1), (lengths * np.sin(angles)).sum(-1)], -1)


@pytest.mark.parametrize("name", members(STRATEGIES))
def test_every_strategys_stages_cover_the_waypoints(name):
    strategy = STRATEGIES.choose(name)
    for n_waypoints in (1, 3, 4, 7):
        for n_goal in (2, 9, 30):
            assert stages_problem(strategy(n_waypoints, n_goal), n_waypoints, n_goal) is None


@pytest.mark.parametrize("name", members(STRATEGIES))
def test_every_offline_strategy_searches_within_its_budget(name):
    if STRATEGIES.choose(name).online:
        with pytest.raises(SettingsError, match="executes online"):
            execute(Arm(), np.zeros((5, 2)), ("x", "y"), SearchSettings(strategy=name))
        assert execute_online is not None  # the online loop has its own tests (tests/test_online_execution.py)
        return
    arm = Arm()
    goal = arm.rollout(waypoints_to_trajectory(arm.start, np.array([[0.5, 0.2], [0.2, 0.9], [-0.3, 0.6]]), 6)[None])[0]
    settings = SearchSettings(strategy=name, n_waypoints=3, steps_per_segment=6, population=6, max_evaluations=120)
    result = execute(arm, goal, ("x", "y"), settings)
    assert result.strategy == name and result.evaluations <= 120
    assert result.best_waypoints.shape == (3, 2) and result.best_trajectory.shape == (1 + 3 * 6, 2)
    assert np.all(result.best_trajectory >= arm.joint_lower) and np.all(result.best_trajectory <= arm.joint_upper)
    assert execute(arm, goal, ("x", "y"), settings).best_fitness == result.best_fitness  # same seed, same result


def test_a_strategy_that_leaves_a_waypoint_out_is_refused_when_registered():
    from cgda.execution.strategies import Stage, Strategy

    with pytest.raises(SettingsError, match="do not|cover"):
        STRATEGIES.register("broken")(Strategy(lambda n_waypoints, n_goal: (Stage(0, 1, n_goal),)))
    assert "broken" not in STRATEGIES


# ---------------------------------------------------------------------------------------------- engines


@pytest.mark.parametrize("name", members(ENGINES))
def test_every_engine_runs_jobs_and_returns_their_outcomes(name):
    engine_class = ENGINES.choose(name)
    try:
        engine_class.check_options(None)
    except SettingsError as error:  # an engine whose extra is not installed says so in one line
        assert "\n" not in str(error) and "install" in str(error)
        return
    with engine_class(2) as engine:
        assert engine.workers == 2 and engine.name == name
        # A function of the standard library: every engine's workers can import it (Ray's cannot import this
        # test module).
        outcomes = [engine.submit(math.sqrt, x).result() for x in (4.0, 9.0)]
        failed = engine.submit(math.sqrt, -1.0).result()
    assert [(ok, value) for ok, value, _ in outcomes] == [(True, 2.0), (True, 3.0)]
    assert failed[:2] == (False, "ValueError: math domain error") and all(seconds >= 0 for *_, seconds in outcomes)
    assert run_job((), (), math.sqrt, (25.0,))[:2] == (True, 5.0)


# ------------------------------------------------------------------------------------------------ steps


@pytest.mark.parametrize("name", members(STEPS))
def test_every_step_is_a_step_of_its_name_reading_registered_steps(name):
    step = STEPS.choose(name)
    assert isinstance(step, Step) and step.name == name
    assert isinstance(step.version, int) and step.version >= 1
    order = [s.name for s in ordered()]
    assert all(needed in order and order.index(needed) < order.index(name) for needed in step.inputs)
    # A sweep calls record(result, inputs, task) on every step a cell reached.
    assert list(inspect.signature(step.record).parameters) == ["result", "inputs", "task"]


def executed(trajectory: np.ndarray):
    """An execution (FTE) whose best motion is ``trajectory`` (n_steps, J) [rad], its goal (2, 1)."""
    from cgda.execution import ExecutionResult
    from cgda.runner.steps import Executed

    execution = ExecutionResult(
        "fte", ("x",), trajectory[1:], trajectory, np.zeros((len(trajectory), 1)), 0.25, 7, np.zeros((1, 2)),
        np.zeros(1), {}, "budget",
    )  # fmt: skip
    return Executed(execution, np.zeros((2, 1)), "")


def test_the_built_in_steps_records_are_what_a_sweep_scores():
    from cgda.runner.steps import Selected, Taught, Verified

    task = TASKS.choose("block-moving")
    described = [{"name": "demo-01", "incorrect": False}, {"name": "demo-02", "incorrect": True}]
    times = np.linspace(0.0, 1.0, 5)
    demonstrations = [Demonstration(d["name"], times, np.zeros((5, 1)), ("x",)) for d in described]
    taught = Taught(DemonstrationSet(tuple(demonstrations), {"demonstrations": described}), {})
    block = {"names": ["demo-01", "demo-02"], "zscores": [-1.0, 1.0], "discarded": ["demo-02"], "degenerate": False}
    selected = Selected({"settings": {"alpha": 0.5}, "demonstrations": {**block, "kept": ["demo-01"]}})
    records = {
        "teach": STEPS.choose("teach").record(taught, Given("t"), task),
        "select": STEPS.choose("select").record(selected, Given("t", teach=taught), task),
        "execute": STEPS.choose("execute").record(executed(np.zeros((3, 1))), Given("t"), task),
        "verify": STEPS.choose("verify").record(
            Verified({"predicted": {"green_on_red_error_m": 0.01}, "perceived": None}, {}), Given("t"), task
        ),
    }
    assert records["teach"] == {}
    assert records["select"] == {
        "select": {"alpha": 0.5},
        "demonstrations": {
            "discarded": ["demo-02"],
            "expected": ["demo-02"],
            "precision": 1.0,
            "recall": 1.0,
            "right": True,
            "degenerate": False,
            "names": ["demo-01", "demo-02"],
            "zscores": [-1.0, 1.0],
        },
    }
    assert records["execute"] == {
        "execution": {"strategy": "fte", "best_fitness": 0.25, "evaluations": 7, "stop_reason": "budget"}
    }
    # Without the camera, success is judged on the prediction.
    outcome = {"predicted": {"green_on_red_error_m": 0.01}, "perceived": None}
    assert records["verify"] == {"outcome": outcome, "success": True}
    assert all(json.loads(json.dumps(record)) == record for record in records.values())


# ------------------------------------------------------------------------------------------------ tasks


@pytest.mark.parametrize("name", members(TASKS))
def test_every_task_is_a_task_of_its_name(name):
    task = TASKS.choose(name)
    assert isinstance(task, Task) and task.name == name
    assert set(task.irrelevant_features) <= set(task.feature_names)
    assert set(task.physical_limits) == set(task.feature_names)
    assert all(lo < hi for lo, hi in task.physical_limits.values())
    # The robots a config may name for it: checked at load, so each must be a plain name.
    assert isinstance(task.robots, tuple) and all(isinstance(robot, str) and robot for robot in task.robots)


def a_set(feature_names: tuple[str, ...], limits: np.ndarray, count: int = 3) -> DemonstrationSet:
    """``count`` demonstrations of 20 samples over 0.8 s, drawn within ``limits`` (2, F): lo, hi."""
    rng = np.random.default_rng(0)
    times = np.linspace(0.0, 0.8, 20)
    values = [rng.uniform(limits[0], limits[1], (20, len(feature_names))) for _ in range(count)]
    return DemonstrationSet(
        tuple(Demonstration(f"demo-{k + 1:02d}", times, v, feature_names) for k, v in enumerate(values)), {}
    )


@pytest.mark.parametrize("name", members(TASKS))
def test_every_tasks_figures_are_pngs_under_plain_file_names(name):
    task = TASKS.choose(name)
    limits = np.array([task.physical_limits[f] for f in task.feature_names]).T
    figures = task.figures(a_set(task.feature_names, limits), incorrect=("demo-02",))
    assert isinstance(figures, dict)
    for file_name, png in figures.items():
        assert name_problem(file_name) is None and file_name.endswith(".png"), file_name
        assert isinstance(png, bytes) and png.startswith(b"\x89PNG\r\n\x1a\n"), file_name
    # A recorded set may hold other features than the task's: its figures are then of what is there, or none.
    assert isinstance(task.figures(a_set(("a", "b"), np.array([[0.0, 0.0], [1.0, 1.0]]))), dict)


def test_the_example_stage_is_chosen_on_the_command_line(tmp_path, capsys, monkeypatch):
    from cgda.cli import main
    from cgda.demonstrations import DemonstrationSet, save_demonstrations

    times = np.linspace(0.0, 2.0, 30)
    shapes = [np.column_stack([np.sin(times), times]) + (3.0 if k == 1 else 0.01 * k) for k in range(4)]
    demonstrations = tuple(Demonstration(f"demo-{k + 1:02d}", times, v, ("a", "b")) for k, v in enumerate(shapes))
    save_demonstrations(DemonstrationSet(demonstrations, {}), tmp_path / "taught", file_format="csv")
    monkeypatch.syspath_prepend(str(PLUGINS))
    arguments = ["select", str(tmp_path / "taught"), "--plugin", "center_normalization", "--json", "-"]
    assert main([*arguments, "--normalization", "center", "--no-feature-selection"]) == 0
    assert '"normalization": "center"' in capsys.readouterr().out


class Given:
    """Inputs of a step: the results given, by step name, and their keys (``tag``: which results these are)."""

    def __init__(self, tag: str, **results: object):
        self.tag, self.results = tag, results

    def key(self, name: str) -> str:
        return f"{name}-{self.tag}"

    def result(self, name: str) -> object:
        return self.results[name]


def test_the_example_step_runs_after_the_execution_and_stores_what_it_loads(tmp_path):
    from cgda.execution import ExecutionResult
    from cgda.runner.steps import Executed, Hooks

    order = [s.name for s in ordered()]
    assert order.index("smoothness") > order.index("execute")
    step = STEPS.choose("smoothness")
    trajectory = np.array([[0.0, 0.0], [0.0, 0.1], [0.0, 0.4], [0.0, 0.5]])  # [rad], every 40 ms
    execution = ExecutionResult(
        "fte", ("x",), trajectory[1:], trajectory, np.zeros((4, 1)), 0.0, 1, np.zeros((1, 2)), np.zeros(1), {}, "budget"
    )
    inputs = Given("a", execute=Executed(execution, np.zeros((2, 1)), ""))
    job = step.work(None, inputs, Hooks())
    result = job.function(*job.args)
    assert result.joint == 1 and result.peak == pytest.approx(0.2 / 0.04**2)  # 0.1 then 0.3 then 0.1 rad a sample
    assert step.key(None, inputs) != step.key(None, Given("b"))  # the execution's key is in it
    for name, content in step.store(result).items():
        (tmp_path / name).write_bytes(content)
    assert step.load(tmp_path) == result
    # Its line in a sweep's results.jsonl holds its score.
    assert step.record(result, inputs, TASKS.choose("block-moving")) == {
        "smoothness": {"peak": result.peak, "joint": 1}
    }
