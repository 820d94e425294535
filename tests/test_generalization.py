"""Generalization against slow obvious versions, its invariants, and goal files."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.interpolate import Rbf

from cgda import datasets
from cgda.demonstrations import Demonstration, DemonstrationSet, load_demonstrations
from cgda.dtw import dtw_cost
from cgda.errors import InputError, SettingsError, UnknownChoiceError
from cgda.generalization import (
    GoalTrajectory,
    generalize,
    generalize_dba,
    generalize_lab,
    lab_interval_count,
)
from cgda.runner.goal_files import load_goal, save_goal

NAMES = ("a", "b", "c", "d")


def random_demonstrations(seed: int, count: int = 4, n_features: int = 4) -> list[Demonstration]:
    """Random walks of unequal lengths, durations and irregular sampling, some on Unix-epoch clocks."""
    rng = np.random.default_rng(seed)
    demonstrations = []
    for k in range(count):
        n_steps = int(rng.integers(30, 200))
        start = rng.choice([0.0, 1.5e9 + rng.uniform(0, 1e6)])
        times = start + np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 0.3, n_steps - 1))])
        values = np.cumsum(rng.normal(size=(n_steps, n_features)), axis=0)
        demonstrations.append(Demonstration(f"demo-{k}", times, values, NAMES[:n_features]))
    return demonstrations


def slow_lab_centres(demonstrations: list[Demonstration], n_intervals: int) -> np.ndarray:
    """The lab's interval means written out with loops over intervals, demonstrations and samples."""
    n_features = len(demonstrations[0].feature_names)
    centres = []
    for k in range(n_intervals):
        low, high = k / n_intervals, (k + 1) / n_intervals
        total, count = [0.0] * n_features, 0
        for demonstration in demonstrations:
            first, last = float(demonstration.times[0]), float(demonstration.times[-1])
            for t, row in zip(demonstration.times.tolist(), demonstration.values.tolist()):
                normalized = (t - first) / (last - first)
                if low <= normalized < high or (k == n_intervals - 1 and normalized == 1.0):
                    total = [s + v for s, v in zip(total, row)]
                    count += 1
        centres.append([s / count for s in total])
    return np.array(centres)


def warped_curves(seed: int, count: int = 5) -> list[Demonstration]:
    """Noisy copies of one 2-D curve, each slow or fast in a different part."""
    rng = np.random.default_rng(seed)
    demonstrations = []
    for k in range(count):
        n_steps = int(rng.integers(40, 80))
        u = np.linspace(0.0, 1.0, n_steps) ** rng.uniform(0.6, 1.6)
        values = np.column_stack([np.sin(2 * np.pi * u), np.cos(3 * np.pi * u)]) + rng.normal(0, 0.05, (n_steps, 2))
        demonstrations.append(Demonstration(f"curve-{k}", np.linspace(0, n_steps * 0.04, n_steps), values, ("p", "q")))
    return demonstrations


# ---------------------------------------------------------------------------------------------- the lab's


@pytest.mark.parametrize("seed", range(5))
def test_lab_matches_slow_version(seed: int) -> None:
    demonstrations = random_demonstrations(seed)
    n_intervals = int(np.random.default_rng(seed).integers(2, 9))
    goal = generalize_lab(demonstrations, n_intervals=n_intervals)
    np.testing.assert_allclose(goal.values, slow_lab_centres(demonstrations, n_intervals), rtol=1e-12, atol=1e-12)
    assert goal.source_demonstrations == tuple(d.name for d in demonstrations)


def test_lab_samples_on_interval_edges_go_up_and_t_1_goes_last() -> None:
    # Normalized times 0, 1/4, 1/2, 3/4, 1 with K = 2: 1/2 opens the second interval, 1 closes it.
    values = np.array([[1.0], [2.0], [4.0], [8.0], [16.0]])
    demonstration = Demonstration("d", np.arange(5.0), values, ("a",))
    goal = generalize_lab([demonstration], n_intervals=2)
    np.testing.assert_array_equal(goal.values, [[1.5], [28.0 / 3.0]])
    # Many samples exactly on edges (2K steps of 1 s): the vectorized binning agrees with the comparisons.
    edged = [
        Demonstration("e", np.arange(2 * 7 + 1.0), np.arange(15.0)[:, None] ** 2, ("a",)),
        Demonstration("f", np.arange(4 * 7 + 1.0), np.arange(29.0)[:, None], ("a",)),
    ]
    np.testing.assert_allclose(generalize_lab(edged, n_intervals=7).values, slow_lab_centres(edged, 7), rtol=1e-12)


def test_lab_of_identical_demonstrations_is_that_of_one() -> None:
    one = random_demonstrations(7, count=1)[0]
    single = generalize_lab([one], n_intervals=5)
    copies = tuple(dataclasses.replace(one, name=f"copy-{i}") for i in range(3))
    tripled = generalize_lab(DemonstrationSet(copies), n_intervals=5)
    np.testing.assert_allclose(tripled.values, single.values, rtol=1e-12)
    np.testing.assert_allclose(single.values, slow_lab_centres([one], 5), rtol=1e-12)


@pytest.mark.parametrize(
    ("durations", "interval_seconds", "expected"),
    [
        ((35.2, 41.0, 28.5), 10.0, 3),  # whole seconds 36, 41, 29: mean 35.3 -> 35 // 10
        ((35.2, 41.0, 28.5), 3.0, 11),
        ((4.2, 5.0), 10.0, 2),  # 5 // 10 = 0, floored to a start and an end
    ],
)
def test_lab_default_interval_count(durations: tuple[float, ...], interval_seconds: float, expected: int) -> None:
    assert lab_interval_count(durations, interval_seconds) == expected
    demonstrations = [
        Demonstration(f"d{k}", np.linspace(10.0, 10.0 + duration, 400), np.ones((400, 1)), ("a",))
        for k, duration in enumerate(durations)
    ]
    goal = generalize_lab(demonstrations, interval_seconds=interval_seconds)
    assert goal.n_points == expected
    assert goal.details["n_intervals"] == expected


def test_lab_on_the_lab_recordings(icra2018) -> None:
    demonstrations = load_demonstrations(icra2018 / "iron" / "teo" / "rightArm")
    goal = generalize_lab(demonstrations, interval_seconds=3.0)
    # The lab's script: int(np.mean(ceil(durations))) / T.
    assert goal.n_points == int(np.mean([math.ceil(d.duration) for d in demonstrations])) // 3
    np.testing.assert_allclose(goal.values, slow_lab_centres(list(demonstrations), goal.n_points), rtol=1e-12)


def test_an_empty_interval_is_an_error() -> None:
    sparse = [Demonstration("sparse", [0.0, 0.1, 0.2, 1.0], np.zeros((4, 1)), ("a",))]
    with pytest.raises(SettingsError, match="interval 1 of 3"):
        generalize_lab(sparse, n_intervals=3)


def test_more_intervals_than_samples_are_refused_before_any_interval_is_made() -> None:
    sparse = [Demonstration("sparse", [0.0, 0.5, 1.0], np.zeros((3, 1)), ("a",))]
    # 10**12 edges would take 8 TB: refused from the counts alone.
    with pytest.raises(SettingsError, match="10 intervals for 3 samples"):
        generalize_lab(sparse, n_intervals=10)
    with pytest.raises(SettingsError, match="1000000000000 intervals for 3 samples"):
        generalize_lab(sparse, n_intervals=10**12)


# ---------------------------------------------------------------------------------------------- DBA


def test_dba_of_identical_series_is_that_series() -> None:
    curve = warped_curves(3, count=1)[0]
    goal = generalize_dba([curve, curve, curve])
    np.testing.assert_array_equal(goal.values, curve.values)


def test_dba_lowers_the_total_dtw_cost_of_its_start() -> None:
    demonstrations = warped_curves(11)
    goal = generalize_dba(demonstrations, n_iterations=10)

    def total(average: np.ndarray) -> float:
        return sum(dtw_cost(average, d.values, normalize=False) for d in demonstrations)

    start = next(d for d in demonstrations if d.name == goal.details["start"])
    assert total(goal.values) < 0.95 * total(start.values)
    np.testing.assert_allclose(goal.details["costs"][0], total(start.values), rtol=1e-12)
    np.testing.assert_allclose(goal.details["costs"][-1], total(goal.values), rtol=1e-12)
    assert np.all(np.diff(goal.details["costs"]) < 0)


def test_dba_starts_from_the_medoid() -> None:
    demonstrations = warped_curves(5)
    sums = [sum(dtw_cost(a.values, b.values, normalize=False) for b in demonstrations) for a in demonstrations]
    assert generalize_dba(demonstrations).details["start"] == demonstrations[int(np.argmin(sums))].name
    assert (
        generalize_dba(demonstrations, init="curve-2", n_iterations=0).values.tolist()
        == demonstrations[2].values.tolist()
    )


def test_dba_keeps_a_step_sharp_where_interval_means_smear_it() -> None:
    # The same 0 -> 1 step, taken early in one demonstration and late in another.
    steps = [
        Demonstration(f"s{k}", np.linspace(0, 10, 100), (np.arange(100) >= at)[:, None] * 1.0, ("a",))
        for k, at in enumerate((20, 50, 80))
    ]
    dba_values = generalize_dba(steps).values
    assert set(np.unique(dba_values)) == {0.0, 1.0}
    lab_values = generalize_lab(steps, n_intervals=10).values
    assert np.any((lab_values > 0.2) & (lab_values < 0.8))


def test_dba_resampled_to_n_points() -> None:
    goal = generalize_dba(warped_curves(2), n_points=25, n_iterations=2)
    assert goal.values.shape == (25, 2)
    np.testing.assert_array_equal(goal.times, np.linspace(0, 1, 25))
    assert goal.details["resampled_to"] == 25


# ---------------------------------------------------------------------------------------------- both


@pytest.mark.parametrize("method", ["lab", "dba"])
def test_goal_times_are_normalized_and_arrays_read_only(method: str) -> None:
    goal = generalize(random_demonstrations(1), method)
    np.testing.assert_array_equal(goal.times, np.linspace(0.0, 1.0, goal.n_points))
    assert goal.method == method
    with pytest.raises(ValueError):
        goal.values[0, 0] = 1.0


def test_generalize_chooses_by_name() -> None:
    demonstrations = warped_curves(4)
    by_name = generalize(demonstrations, "dba", n_iterations=2)
    direct = generalize_dba(demonstrations, n_iterations=2)
    np.testing.assert_array_equal(by_name.values, direct.values)
    assert by_name.details == direct.details
    with pytest.raises(UnknownChoiceError, match="valid: dba, lab"):
        generalize(demonstrations, "mean")
    with pytest.raises(SettingsError, match="valid: n_intervals, interval_seconds"):
        generalize(demonstrations, "lab", n_points=3)


@pytest.mark.parametrize("method", ["lab", "dba"])
def test_bad_demonstrations_are_errors(method: str) -> None:
    good = random_demonstrations(2, count=2)
    with pytest.raises(SettingsError, match="at least one demonstration"):
        generalize([], method)
    other = Demonstration("other", good[1].times, good[1].values, ("a", "b", "c", "x"))
    with pytest.raises(InputError, match="other: features"):
        generalize([good[0], other], method)
    if method == "lab":
        still = Demonstration("still", [3.0, 3.0], np.zeros((2, 4)), NAMES)
        with pytest.raises(InputError, match="still: lasts 0 s"):
            generalize_lab([good[0], still])
        with pytest.raises(SettingsError, match="n_intervals must be >= 2"):
            generalize_lab(good, n_intervals=1)
    else:
        with pytest.raises(UnknownChoiceError, match="valid: demo-0, demo-1, medoid"):
            generalize_dba(good, init="first")
        with pytest.raises(UnknownChoiceError, match="metric"):
            generalize_dba(good, metric="cosine")


# ---------------------------------------------------------------------------------------------- the goal


def test_resample_interpolates_through_the_points() -> None:
    times = np.linspace(0.0, 1.0, 9)
    curve = np.column_stack([np.sin(2 * np.pi * times), np.full(9, 3.5)])
    goal = GoalTrajectory(("s", "c"), times, curve, "test")
    np.testing.assert_allclose(goal.resample(9), curve, atol=1e-12)
    dense = goal.resample(101)
    u = np.linspace(0.0, 1.0, 101)
    # Points antisymmetric about t = 1/2 need no constant term, so there the interpolant is the lab's own,
    # scipy's legacy Rbf with its default shape: this checks the translation of epsilon.
    np.testing.assert_allclose(dense[:, 0], Rbf(times, curve[:, 0], function="multiquadric")(u), atol=1e-9)
    np.testing.assert_allclose(dense[20:81, 0], np.sin(2 * np.pi * u[20:81]), atol=0.01)
    # A constant stays exactly constant (the lab's Rbf bulges by about 2 % between the points).
    np.testing.assert_allclose(dense[:, 1], 3.5, rtol=1e-12)
    with pytest.raises(SettingsError):
        goal.resample(1)


def test_select_features() -> None:
    goal = generalize_lab(random_demonstrations(3), n_intervals=4)
    selected = goal.select_features(["c", "a"])
    assert selected.feature_names == ("c", "a")
    np.testing.assert_array_equal(selected.values, goal.values[:, [2, 0]])
    with pytest.raises(SettingsError, match="unknown feature 'z'; features: a, b, c, d"):
        goal.select_features(["z"])


@pytest.mark.parametrize(
    ("times", "values"),
    [
        ([0.0, 1.0], [[1.0]]),  # times and values differ in length
        ([0.0], [[1.0]]),  # one point
        ([0.0, 0.5, 0.5, 1.0], [[1.0]] * 4),  # not strictly increasing
        ([0.1, 1.0], [[1.0], [2.0]]),  # not starting at 0
        ([0.0, 1.0], [[1.0], [np.nan]]),
    ],
)
def test_invalid_goals_are_refused(times: list, values: list) -> None:
    with pytest.raises(ValueError):
        GoalTrajectory(("a",), times, values, "test")


@pytest.mark.parametrize("method", ["lab", "dba"])
def test_json_round_trip_is_exact(tmp_path, method: str) -> None:
    goal = generalize(random_demonstrations(4), method)
    loaded = load_goal(save_goal(goal, tmp_path / "goal.json"))
    np.testing.assert_array_equal(loaded.times, goal.times)
    np.testing.assert_array_equal(loaded.values, goal.values)
    assert (loaded.feature_names, loaded.method, loaded.source_demonstrations, loaded.details) == (
        goal.feature_names,
        goal.method,
        goal.source_demonstrations,
        goal.details,
    )
    assert [p.name for p in tmp_path.iterdir()] == ["goal.json"]


def test_csv_round_trip_keeps_the_points(tmp_path) -> None:
    goal = generalize_lab(random_demonstrations(5), n_intervals=6)
    path = save_goal(goal, tmp_path / "goal.csv")
    assert path.read_text().splitlines()[0] == "time,a,b,c,d"
    loaded = load_goal(path)
    np.testing.assert_array_equal(loaded.times, goal.times)
    np.testing.assert_array_equal(loaded.values, goal.values)
    assert (loaded.feature_names, loaded.method) == (goal.feature_names, "csv")


def test_a_hand_written_csv_goal(tmp_path) -> None:
    path = tmp_path / "paint.csv"
    path.write_text("time,painted\n0,0\n0.25,10\n0.5,40\n0.75,80\n1,100\n")
    goal = load_goal(path)
    np.testing.assert_array_equal(goal.values[:, 0], [0, 10, 40, 80, 100])


GOOD_JSON = {
    "format": "cgda-goal-trajectory",
    "method": "lab",
    "feature_names": ["a"],
    "times": [0.0, 1.0],
    "values": [[1.0], [2.0]],
}


@pytest.mark.parametrize(
    ("name", "content", "problem"),
    [
        ("goal.json", "{not json", "not valid JSON"),
        ("goal.json", "[1, 2]", "not a goal trajectory"),
        ("goal.json", json.dumps({**GOOD_JSON, "format": "cgda-selection"}), "not a goal trajectory"),
        ("goal.json", json.dumps({k: v for k, v in GOOD_JSON.items() if k != "values"}), "missing entries: values"),
        ("goal.json", json.dumps({**GOOD_JSON, "feature_names": "a"}), "feature_names"),
        ("goal.json", json.dumps({**GOOD_JSON, "values": [[1.0], ["x"]]}), "table of numbers"),
        ("goal.json", json.dumps({**GOOD_JSON, "values": [[1.0], [2.0], [3.0]]}), "do not match"),
        ("goal.json", json.dumps({**GOOD_JSON, "times": [1.0, 0.0]}), "increase strictly"),
        ("goal.csv", "painted,level\n0,0\n1,1\n", "no 'time' column"),
        ("goal.csv", "0 0 1\n1 1 2\n", "header row"),
        ("goal.csv", "time,a\n0,1\n0.5,x\n1,2\n", "not a number"),
        ("goal.csv", "time,a\n0,1\n2,2\n", "from 0 to 1"),
        ("goal.txt", "time,a\n0,1\n1,2\n", "valid suffixes"),
    ],
)
def test_bad_goal_files_are_input_errors(tmp_path, name: str, content: str, problem: str) -> None:
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(InputError, match=problem) as error:
        load_goal(path)
    assert str(path) in str(error.value)


def test_missing_goal_file_and_unknown_suffix(tmp_path) -> None:
    with pytest.raises(InputError, match="no such file"):
        load_goal(tmp_path / "absent.json")
    goal = GoalTrajectory(("a",), [0.0, 1.0], [[1.0], [2.0]], "test")
    with pytest.raises(SettingsError, match="valid suffixes: .json, .csv"):
        save_goal(goal, tmp_path / "goal.npz")
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------------------------------------- the lab's script

LAB_OUTPUTS = datasets.path("xgnitive-generalization")


def slow_lab_script_centres(demonstrations: list[Demonstration], n_intervals: int) -> np.ndarray:
    """xgnitive's cgda-generalization.py, from its rules: d = 1.0 / K, samples with d*k <= t < d*(k+1)."""
    step = 1.0 / n_intervals
    n_features = len(demonstrations[0].feature_names)
    centres = []
    for k in range(n_intervals):
        total, count = [0.0] * n_features, 0
        for demonstration in demonstrations:
            first, last = float(demonstration.times[0]), float(demonstration.times[-1])
            for t, row in zip(demonstration.times.tolist(), demonstration.values.tolist()):
                if step * k <= (t - first) / (last - first) < step * (k + 1):
                    total = [s + v for s, v in zip(total, row)]
                    count += 1
        centres.append([s / count for s in total])
    return np.array(centres)


@pytest.mark.parametrize("seed", range(3))
def test_lab_compatible_matches_the_scripts_rules(seed: int) -> None:
    demonstrations = random_demonstrations(seed)
    n_intervals = int(np.random.default_rng(seed).integers(2, 9))
    goal = generalize_lab(demonstrations, n_intervals=n_intervals, lab_compatible=True)
    np.testing.assert_allclose(goal.values, slow_lab_script_centres(demonstrations, n_intervals), rtol=1e-12)
    assert goal.details["lab_compatible"] is True


def test_lab_compatible_leaves_out_the_last_samples() -> None:
    # Normalized times 0, 1/4, 1/2, 3/4, 1 with K = 2: the last sample (t = 1) is in no interval.
    demonstration = Demonstration("d", np.arange(5.0), np.array([[1.0], [2.0], [4.0], [8.0], [16.0]]), ("a",))
    np.testing.assert_array_equal(
        generalize_lab([demonstration], n_intervals=2, lab_compatible=True).values, [[1.5], [6.0]]
    )
    # K = 10 on normalized times k/20: the lab's edge (1.0 / 10) * 3 = 0.30000000000000004 lies above 0.3, so
    # the sample at t = 0.3 stays in the interval below, where the default's edge 3 / 10 moves it up.
    edged = Demonstration("e", np.arange(21.0), np.arange(21.0)[:, None], ("a",))
    assert 6 / 20 == 3 / 10 < (1.0 / 10) * 3
    lab = generalize_lab([edged], n_intervals=10, lab_compatible=True).values
    np.testing.assert_array_equal(lab[2:4, 0], [5.0, 7.0])
    np.testing.assert_array_equal(generalize_lab([edged], n_intervals=10).values[2:4, 0], [4.5, 6.5])
    np.testing.assert_array_equal(lab, slow_lab_script_centres([edged], 10))


@pytest.mark.parametrize("seed", range(3))
def test_demonstrated_ends_add_the_mean_first_and_last_samples(seed: int) -> None:
    demonstrations = random_demonstrations(seed)
    n_intervals = int(np.random.default_rng(seed).integers(2, 9))
    goal = generalize_lab(demonstrations, n_intervals=n_intervals, demonstrated_ends=True)
    centres = generalize_lab(demonstrations, n_intervals=n_intervals)
    assert goal.n_points == n_intervals + 2 and goal.details["demonstrated_ends"] is True
    np.testing.assert_allclose(
        goal.times, [0.0, *[(k + 0.5) / n_intervals for k in range(n_intervals)], 1.0], rtol=1e-15
    )
    np.testing.assert_array_equal(goal.values[1:-1], centres.values)
    firsts, lasts = [d.values[0] for d in demonstrations], [d.values[-1] for d in demonstrations]
    np.testing.assert_allclose(goal.values[0], np.sum(firsts, axis=0) / len(firsts), rtol=1e-12)
    np.testing.assert_allclose(goal.values[-1], np.sum(lasts, axis=0) / len(lasts), rtol=1e-12)
    with pytest.raises(SettingsError, match="choose one"):
        generalize_lab(demonstrations, n_intervals=n_intervals, demonstrated_ends=True, lab_compatible=True)


def test_the_paint_recordings_goal_ends_where_they_end(icra2018) -> None:
    # Every recording starts at 0 % and ends at 100 %; the lab's last centre is the mean of the last 10 s.
    demonstrations = load_demonstrations(icra2018 / "paint" / "paintSquaresOnScreen")
    assert all(d.values[0, 0] == 0.0 and d.values[-1, 0] == 100.0 for d in demonstrations)
    lab = generalize_lab(demonstrations, interval_seconds=10.0, lab_compatible=True)
    assert 0.0 == lab.values[0, 0] and 96.0 < lab.values[-1, 0] < 97.0
    goal = generalize_lab(demonstrations, interval_seconds=10.0, demonstrated_ends=True)
    assert (goal.values[0, 0], goal.values[-1, 0]) == (0.0, 100.0)
    # Interpolated for execution, it still ends at the whole wall, and nowhere asks for more.
    dense = goal.resample(97)[:, 0]
    assert dense[-1] == pytest.approx(100.0, abs=1e-9) and dense.max() <= 100.0 + 1e-9


@pytest.mark.parametrize(
    ("outputs", "recordings", "features", "interval_seconds"),
    [
        ("percentage-painted-centers.txt", "paint/paintSquaresOnScreen", None, 10.0),
        ("jr3-centers.txt", "iron/jr3", ("f1", "f2", "f3"), 3.0),
        ("rightArm-centers.txt", "iron/teo/rightArm", None, 3.0),
    ],
)
def test_lab_compatible_reproduces_the_labs_saved_outputs(
    icra2018, outputs, recordings, features, interval_seconds
) -> None:
    demonstrations = load_demonstrations(icra2018 / recordings)
    if features is not None:
        demonstrations = demonstrations.select_features(features)
    expected = np.loadtxt(LAB_OUTPUTS / outputs, ndmin=2)
    goal = generalize_lab(demonstrations, interval_seconds=interval_seconds, lab_compatible=True)
    # Printed as the lab printed them ("%f"), every decimal equal.
    assert [[f"{v:f}" for v in row] for row in goal.values] == [[f"{v:f}" for v in row] for row in expected]
    # The default rule keeps each demonstration's last sample, so its last centre differs.
    default = generalize_lab(demonstrations, interval_seconds=interval_seconds)
    np.testing.assert_allclose(default.values[:-1], goal.values[:-1], rtol=1e-12)
    assert np.abs(default.values[-1] - expected[-1]).max() > 1e-3
