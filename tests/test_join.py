"""Demonstrations seen by several sensors, joined file by file: `cgda join`, `--join`, `[demonstrations] from = [..]`.

Checked against independent references: the lab's own saved generalization outputs, computed by the lab from each
sensor's folder alone (the first folder's features must reproduce them to every printed decimal), and linear
functions of time, which linear interpolation must carry over exactly.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from cgda import datasets
from cgda.cli import main
from cgda.demonstrations import (
    Demonstration,
    DemonstrationSet,
    join_demonstrations,
    load_demonstrations,
    load_joined,
    save_demonstrations,
)
from cgda.errors import InputError
from cgda.generalization import generalize_lab
from cgda.runner.config import load_config
from cgda.runner.steps.teach import recorded_key, recorded_set

LAB_OUTPUTS = datasets.path("xgnitive-generalization")
JR3 = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
ARM = ("X", "Y", "Z", "axis_x", "axis_y", "axis_z", "angle")


def digest(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()}


def printed(values):
    """As the lab's script printed its centres ("%f")."""
    return [[f"{v:f}" for v in row] for row in values]


@pytest.fixture(scope="module")
def iron():
    return datasets.path("icra2018/iron")


def test_the_labs_iron_recordings_join_with_their_sensors_names_and_clock_offsets(iron):
    joined = load_joined([iron / "jr3", iron / "teo" / "rightArm"])
    demonstrations = joined.demonstrations
    assert demonstrations.names == tuple(f"reduced-data-{k}" for k in range(1, 5))
    assert demonstrations.feature_names == JR3 + ARM
    # The lab's two machines: the arm's clock about 608.6 s ahead of the JR3's in every demonstration.
    offsets = [joined.offsets[name][0] for name in demonstrations.names]
    assert np.allclose(offsets, [608.947, 608.708, 608.669, 608.551], atol=1e-3)
    assert joined.warnings == ()  # durations equal within 0.7 %
    jr3 = load_demonstrations(iron / "jr3")
    for alone, both in zip(jr3, demonstrations):
        # The first folder's samples and times unchanged, bit for bit; none dropped.
        assert np.array_equal(both.times, alone.times) and np.array_equal(both.values[:, :6], alone.values)
    assert demonstrations.metadata["clock_offsets"]["reduced-data-1"] == [joined.offsets["reduced-data-1"][0]]


@pytest.mark.parametrize(
    ("first", "exact", "interpolated", "saved", "tolerance"),
    [
        # The arm's pose interpolated at the JR3's times: within 0.9 mm and 0.11 deg of the lab's own centres.
        ("jr3", ("Fx", "Fy", "Fz"), ARM, "rightArm-centers.txt", [1e-3] * 3 + [3e-3] * 3 + [0.11]),
        # The JR3's forces interpolated at the arm's: they change faster, so within 1 N only.
        ("teo/rightArm", ARM, ("Fx", "Fy", "Fz"), "jr3-centers.txt", [1.0] * 3),
    ],
)
def test_the_joined_goal_reproduces_the_labs_per_sensor_outputs(iron, first, exact, interpolated, saved, tolerance):
    """The lab generalized each sensor's folder alone (T = 3 s, K = 9); its iron goal took X, Y, Z from the arm's
    centres and Fz from the JR3's (xgnitive's CgdaIronFitnessFunction). Joined, the first folder's features give
    the lab's centres to every printed decimal; the other folder's, interpolated, come close."""
    second = "teo/rightArm" if first == "jr3" else "jr3"
    demonstrations = load_joined([iron / first, iron / second]).demonstrations
    goal = generalize_lab(demonstrations, interval_seconds=3.0, lab_compatible=True)
    assert goal.n_points == 9
    own = "jr3-centers.txt" if first == "jr3" else "rightArm-centers.txt"
    assert printed(goal.select_features(exact).values) == printed(np.loadtxt(LAB_OUTPUTS / own))
    other = goal.select_features(interpolated).values
    error = np.abs(other - np.loadtxt(LAB_OUTPUTS / saved)).max(axis=0)
    assert (error < tolerance).all() and error.max() > 1e-6  # interpolated: close, not the same samples


def _set(name_times_values, names, metadata=None):
    return DemonstrationSet(
        tuple(
            Demonstration(name, np.asarray(t, float), np.asarray(v, float), names) for name, t, v in name_times_values
        ),
        metadata or {},
    )


def test_a_linear_signal_is_joined_exactly_on_the_first_folders_times():
    base_times = np.arange(0.0, 2.01, 0.1)
    other_times = 1000.0 + np.arange(0.0, 2.05, 0.07)  # another clock, another rate
    base = _set([("d1", base_times, np.column_stack([np.sin(base_times)]))], ("a",))
    other = _set([("d1", other_times, np.column_stack([3 * other_times - 2, -other_times]))], ("b", "c"))
    joined = join_demonstrations([base, other])
    (demonstration,) = joined.demonstrations
    assert joined.offsets == {"d1": (1000.0,)} and demonstration.feature_names == ("a", "b", "c")
    on_other_clock = demonstration.times + 1000.0
    np.testing.assert_allclose(demonstration.values[:, 1], 3 * on_other_clock - 2, rtol=1e-12)
    np.testing.assert_allclose(demonstration.values[:, 2], -on_other_clock, rtol=1e-12)
    # A given offset instead of the starts: shifted by 0.5 s, the first 0.5 s of the base lie before the other's
    # recording, so those samples (but one period's worth, 0.07 s, held) are dropped.
    shifted = join_demonstrations([base, other], offsets=[999.5])
    (demonstration,) = shifted.demonstrations
    assert demonstration.times[0] == pytest.approx(0.5) and demonstration.times[-1] == pytest.approx(2.0)
    np.testing.assert_allclose(demonstration.values[:, 1], 3 * (demonstration.times + 999.5) - 2, rtol=1e-12)


def test_durations_that_differ_by_more_than_5_percent_are_named_in_a_warning(tmp_path):
    t = np.linspace(0.0, 10.0, 51)
    base = _set([("d1", t, t[:, None]), ("d2", t, t[:, None])], ("a",))
    other = _set([("d1", t * 1.04, t[:, None]), ("d2", t * 1.06, t[:, None])], ("b",))
    joined = join_demonstrations(
        [base, other], files=[{"d1": "A/d1.csv", "d2": "A/d2.csv"}, {"d1": "B/d1.csv", "d2": "B/d2.csv"}]
    )
    (warning,) = joined.warnings
    assert "A/d2.csv lasts 10.000 s and B/d2.csv 10.600 s" in warning and "5.7 %" in warning


@pytest.fixture
def sensors(tmp_path):
    """Two folders of the same three demonstrations, in the lab's headerless format, with named features."""
    rng = np.random.default_rng(1)
    folders = []
    for sensor, names, clock in (("force", ("Fz",), 0.0), ("arm", ("X", "Y"), 608.6)):
        demonstrations = []
        for k in range(3):
            n = int(rng.integers(30, 40))
            t = clock + np.cumsum(rng.uniform(0.18, 0.22, n))
            demonstrations.append(Demonstration(f"demo-{k + 1}", t, rng.normal(size=(n, len(names))), names))
        folder = tmp_path / sensor
        save_demonstrations(DemonstrationSet(tuple(demonstrations)), folder, file_format="lab")
        folders.append(folder)
    return folders


def test_cgda_join_writes_a_folder_that_the_other_commands_read(sensors, tmp_path, capsys):
    before = {folder: digest(folder) for folder in sensors}
    out = tmp_path / "joined"
    assert main(["join", *map(str, sensors), "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "demo-1: clock offset " in said and "3 demonstrations of 3 features (Fz, X, Y)" in said
    joined = load_demonstrations(out)
    assert joined.feature_names == ("Fz", "X", "Y") and len(joined) == 3
    assert json.loads((out / "demonstrations.json").read_text())["clock_offsets"].keys() == {
        "demo-1",
        "demo-2",
        "demo-3",
    }
    assert {folder: digest(folder) for folder in sensors} == before
    # The same join inside generalize: the same goal, byte for byte.
    assert main(["generalize", str(out), "--out", str(tmp_path / "a.csv")]) == 0
    assert main(["generalize", str(sensors[0]), "--join", str(sensors[1]), "--out", str(tmp_path / "b.csv")]) == 0
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    assert main(["select", str(sensors[0]), "--join", str(sensors[1]), "--json", str(tmp_path / "s.json")]) == 0
    assert json.loads((tmp_path / "s.json").read_text())["features"]["names"] == ["Fz", "X", "Y"]
    # A folder cgda wrote may be replaced; one of other files may not.
    assert main(["join", *map(str, sensors), "--out", str(out)]) == 0


def _rename(folder, old, new):
    (folder / f"{old}.csv").rename(folder / f"{new}.csv")


def _backwards(folder):
    path = folder / "demo-2.csv"
    lines = path.read_text().splitlines()
    lines[4], lines[5] = lines[5], lines[4]
    path.write_text("\n".join(lines) + "\n")


def _unnamed(folder):
    (folder / "demonstrations.json").unlink()


@pytest.mark.parametrize(
    ("spoil", "argv", "fragment"),
    [
        (lambda f: _rename(f, "demo-3", "demo-9"), [], "3 demonstrations where"),
        (lambda f: (f / "demo-3.csv").unlink(), [], "2 demonstrations where"),
        (_backwards, [], "demo-2.csv:6: time goes backwards"),
        (None, ["--ofset", "3"], "unrecognized arguments: --ofset 3"),
        (None, ["--offset", "1", "--offset", "2"], "2 offset(s) for 1 folder(s)"),
        (None, ["--offset", "1e6"], "overlaps"),
        (None, ["--offset", "half"], "invalid number value: 'half'"),
    ],
)
def test_bad_joins_are_one_line_exit_2_and_nothing_written(sensors, tmp_path, capsys, spoil, argv, fragment):
    if spoil is not None:
        spoil(sensors[1])
    before = {folder: digest(folder) for folder in sensors}
    for command in (["join", *map(str, sensors)], ["select", str(sensors[0]), "--join", str(sensors[1])]):
        out = tmp_path / "out"
        try:
            status = main([*command, *argv, "--out", str(out)])
        except SystemExit as exit_info:
            status = exit_info.code
        error = capsys.readouterr().err
        assert status == 2 and error.count("\n") == 1 and fragment in error, error
        assert not out.exists() and {folder: digest(folder) for folder in sensors} == before


def test_features_of_one_name_in_two_folders_are_refused(sensors, tmp_path, capsys):
    for folder in sensors:
        _unnamed(folder)  # both then read as f1 ..: which is which?
    assert main(["join", *map(str, sensors), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert "feature 'f1' is also a feature of" in error and "demonstrations.json" in error
    assert not (tmp_path / "out").exists()


def test_an_experiment_joins_the_folders_its_from_lists(iron, tmp_path):
    config_file = tmp_path / "joined.toml"
    config_file.write_text(
        '[demonstrations]\nfrom = ["dataset:icra2018/iron/jr3", "dataset:icra2018/iron/teo/rightArm"]\n'
        '[teach]\ntask = "paint"\n'
    )
    settings = load_config(config_file)["demonstrations"]
    taught = recorded_set(settings)
    assert taught.demonstrations.feature_names == JR3 + ARM and len(taught.demonstrations) == 4
    # Each folder's content is in the key; a single folder keeps the key it had before joins.
    single = {**settings, "from": settings["from"][0], "offsets": None}
    assert recorded_key(settings) != recorded_key(single)
    assert recorded_key(single) == recorded_key({k: v for k, v in single.items() if k != "offsets"})
    for bad, fragment in (
        ('from = ["dataset:icra2018/iron/jr3"]', "a join needs 2 or more"),
        ('from = ["dataset:icra2018/iron/jr3", "nowhere"]', "'nowhere': no such file or folder"),
        ('from = "dataset:icra2018/iron/jr3"\noffsets = [608.6]', "an offset is for a join"),
    ):
        config_file.write_text(f'[demonstrations]\n{bad}\n[teach]\ntask = "paint"\n')
        with pytest.raises(InputError, match=fragment):
            load_config(config_file)


def test_a_run_or_a_sweep_may_not_write_into_a_folder_it_joins(sensors, tmp_path, capsys):
    """Every joined folder is an input: an output inside the second one is refused before any work."""
    (tmp_path / "joined.toml").write_text(
        f'[demonstrations]\nfrom = ["{sensors[0]}", "{sensors[1]}"]\n[teach]\ntask = "paint"\n'
    )
    before = digest(sensors[1])
    assert main(["run", str(tmp_path / "joined.toml"), "--out", str(sensors[1] / "run")]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and f"the recorded demonstrations {sensors[1]}" in error
    from cgda.runner.sweep import load_sweep

    (tmp_path / "sweep.toml").write_text('base = "joined.toml"\n[sweep]\nseeds = [0]\n')
    inputs = load_sweep(tmp_path / "sweep.toml").inputs()
    assert {str(path) for path in inputs.values()} >= {str(sensors[0]), str(sensors[1])}
    assert digest(sensors[1]) == before


def test_an_archive_of_a_set_joins_a_folder(sensors, tmp_path):
    from cgda.demonstrations import save_archive

    archive = save_archive(load_demonstrations(sensors[1]), tmp_path / "arm.npz")
    from_archive = load_joined([sensors[0], archive]).demonstrations
    from_folder = load_joined(sensors).demonstrations
    for a, b in zip(from_archive, from_folder):
        assert np.array_equal(a.values, b.values) and np.array_equal(a.times, b.times)


def test_a_recorded_join_keeps_its_warnings_for_the_run_to_say(sensors):
    t = np.linspace(0.0, 10.0, 51)
    for folder, scale in zip(sensors, (1.0, 1.2)):
        names = load_demonstrations(folder).feature_names
        demonstrations = [Demonstration(f"demo-{k}", t * scale, np.ones((51, len(names))), names) for k in (1, 2, 3)]
        save_demonstrations(DemonstrationSet(tuple(demonstrations)), folder, file_format="lab")
    settings = {"from": [str(f) for f in sensors], "offsets": None, "time_column": 1, "first_feature_column": 2}
    taught = recorded_set({**settings, "feature_names": None})
    warnings = taught.demonstrations.metadata["join_warnings"]
    assert len(warnings) == 3 and "differ by 16.7 %" in warnings[0]


def _give_offset(folder, offset):
    path = folder / "demonstrations.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), "clock_offset_s": offset}))


def test_a_folder_may_give_its_clocks_offset_in_its_demonstrations_json(sensors, tmp_path, capsys):
    by_start = load_joined(sensors)
    _give_offset(sensors[1], 608.6)
    given = load_joined(sensors)
    assert all(shifts == (608.6,) for shifts in given.offsets.values())
    # Per demonstration; the names left out are aligned by their starts.
    _give_offset(sensors[1], {"demo-1": 608.5})
    mixed = load_joined(sensors)
    assert mixed.offsets["demo-1"] == (608.5,) and mixed.offsets["demo-2"] == by_start.offsets["demo-2"]
    # An offset given on the command line wins over the file's.
    assert load_joined(sensors, offsets=[608.7]).offsets["demo-1"] == (608.7,)
    for bad, fragment in (
        ("soon", '"clock_offset_s" must be a number of seconds'),
        ({"demo-7": 1.0}, '"clock_offset_s" names demo-7, not demonstrations of this folder'),
        ({"demo-1": True}, '"clock_offset_s" must be a number'),
    ):
        _give_offset(sensors[1], bad)
        assert main(["join", *map(str, sensors), "--out", str(tmp_path / "out")]) == 2
        error = capsys.readouterr().err
        assert error.count("\n") == 1 and fragment in error and "demonstrations.json" in error
        assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("spoil", "frames", "fragment"),
    [
        (lambda f: _rename(f, "demo-3", "demo-9"), "", "arm: 3 demonstrations where"),
        (lambda f: (f / "demo-3.csv").unlink(), "", "arm: 2 demonstrations where"),
        (_backwards, "", "demo-2.csv:6: time goes backwards"),
        (None, 'frames = {axes = {Fz = "-Fw"}}', "[demonstrations] frames.axes: Fz = '-Fw': 'Fw' is not a recorded"),
        (None, 'frames = {axes = {W = "X"}}', "frames.axes: W = 'X': 'W' is not a recorded feature (recorded: Fz, X"),
    ],
)
def test_a_run_of_a_bad_join_or_axis_map_is_one_line_exit_2_and_writes_nothing(
    sensors, tmp_path, capsys, spoil, frames, fragment
):
    """Checked when the experiment file is read: before any folder is made, the run's or the cache's."""
    if spoil is not None:
        spoil(sensors[1])
    config = tmp_path / "joined.toml"
    config.write_text(f'[demonstrations]\nfrom = ["{sensors[0]}", "{sensors[1]}"]\n{frames}\n[teach]\ntask = "paint"\n')
    before = {folder: digest(folder) for folder in sensors}
    out, cache = tmp_path / "run", tmp_path / "cache"
    assert main(["run", str(config), "--out", str(out), "--cache", str(cache)]) == 2
    error = capsys.readouterr().err
    named = config if frames else sensors[1]  # the file (or folder) at fault
    assert error.count("\n") == 1 and fragment in error and str(named) in error, error
    assert not out.exists() and not cache.exists()
    assert {folder: digest(folder) for folder in sensors} == before
