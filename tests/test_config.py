"""Experiment configurations: one schema of defaults, strict keys, types, ranges, names and cross-field rules."""

from __future__ import annotations

import inspect
from pathlib import Path

import pytest
import tomllib

from cgda.cli import main
from cgda.errors import InputError, SettingsError
from cgda.runner.config import DEFAULTS, check_options, config_text, load_config, override

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


@pytest.mark.parametrize("name", ["block_moving.toml", "paint.toml"])
def test_shipped_configs_load_and_round_trip(name, tmp_path):
    config = load_config(EXPERIMENTS / name)
    saved = tmp_path / "config.toml"
    saved.write_text(config_text(config))
    assert load_config(saved) == config


def test_defaults_fill_missing_keys(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('[teach]\ntask = "paint"\n')
    config = load_config(path)
    assert config["teach"]["task"] == "paint" and config["select"] == DEFAULTS["select"]


def test_a_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "c.toml"
    path.write_bytes(b"\xef\xbb\xbf[teach]\ndemos = 4\n")
    assert load_config(path)["teach"]["demos"] == 4


def test_override_does_not_touch_the_original(tmp_path):
    config = load_config(EXPERIMENTS / "block_moving.toml")
    changed = override(config, "experiment", "seed", 7)
    assert changed["experiment"]["seed"] == 7 and config["experiment"]["seed"] == 0
    assert override(config, "experiment", "seed", None) is config


def test_command_line_overrides_are_checked_as_the_file_is():
    assert load_config(EXPERIMENTS / "paint.toml", {"experiment": {"seed": 3}})["experiment"]["seed"] == 3
    with pytest.raises(InputError, match=r"paint.toml: \[experiment\] seed: -1 is too small .*command line"):
        load_config(EXPERIMENTS / "paint.toml", {"experiment": {"seed": -1}})


def test_the_schema_defaults_agree_with_the_library_defaults():
    """Functions keep keyword defaults for library users; they must be the schema's, not others."""
    from cgda.execution import SearchSettings
    from cgda.generalization import generalize_lab
    from cgda.selection import dmf
    from robots.teach import teach

    def keywords(function):
        # A settings class's defaults are its constructor's (a frozen dataclass: its fields').
        return {
            name: p.default
            for name, p in inspect.signature(function).parameters.items()
            if p.default is not inspect.Parameter.empty
        }

    for function, section in (
        (teach, "teach"),
        (dmf, "select"),
        (generalize_lab, "generalize"),
        (SearchSettings, "execute"),
    ):
        shared = keywords(function).keys() & DEFAULTS[section].keys() - {"task", "population"}
        assert shared, section
        assert {k: keywords(function)[k] for k in shared} == {k: DEFAULTS[section][k] for k in shared}, section


# One bad value per line of this table: (file text, what the one-line error must say).
BAD_CONFIGS = [
    ("[teech]\n", "unknown section [teech] (valid: experiment, teach"),
    ("teach = 3\n", "[teach]: not a table"),
    ("[teach]\ndemo = 3\n", "[teach] unknown key 'demo' (valid: task, demos"),
    ('[teach]\ndemos = "ten"\n', "[teach] demos: 'ten' is not an integer (valid: an integer >= 1)"),
    ("[teach]\ndemos = true\n", "[teach] demos: True is not an integer"),
    ("[teach]\ndemos = 0\n", "[teach] demos: 0 is too small (valid: an integer >= 1)"),
    ("[teach]\nincorrect = 12\n", "[teach] incorrect: 12 is more than demos = 10 (valid: 0 to 10)"),
    ('[teach]\ntask = "pant"\n', "[teach] task: unknown task 'pant' (valid: block-moving, iron, paint)"),
    ("[teach]\nwidth = 100000\n", "[teach] width: 100000 is too large (valid: an integer from 64 to 4096)"),
    ("[teach]\ndemos = 1\nincorrect = 0\n", "demonstration selection compares at least 2"),
    ("[experiment]\nseed = -1\n", "[experiment] seed: -1 is too small (valid: an integer from 0 to"),
    ('[experiment]\nname = "../elsewhere"\n', "[experiment] name: '../elsewhere' cannot name a folder inside runs/"),
    ('[experiment]\nname = "/tmp/x"\n', "cannot name a folder inside runs/"),
    ('[select]\nband = "x"\n', "[select] band: 'x' is not an integer (valid: an integer >= 0; leave the key out"),
    ("[select]\nband = -1\n", "[select] band: -1 is too small"),
    ("[select]\nalpha = inf\n", "[select] alpha: inf is not a finite number (valid: a finite number > 0)"),
    ("[select]\nalpha = nan\n", "[select] alpha: nan is not a finite number"),
    ("[select]\nalpha = 0\n", "[select] alpha: 0 is too small"),
    (
        '[select]\nnormalization = "maxmin"\n',
        "[select] normalization: unknown normalization 'maxmin' (valid: "
        "minmax, none, physical, standardize, whole-experiment)",
    ),
    (
        '[select]\nnormalization = "physical"\nlimits = "no-such-limits.json"\n',
        "[select] limits: 'no-such-limits.json': no such file or folder",
    ),
    ('[select]\nfilter = "median"\n', "[select] filter: unknown filter 'median' (valid: dbscan, robust-zscore"),
    ('[select]\nmapping = "mds"\n', "[select] mapping: 'mds' applies to demonstration selection only"),
    ("[select]\ndemonstration_selection = false\nfeature_selection = false\n", "nothing to select"),
    ("[select]\nfeature_selection = 1\n", "[select] feature_selection: 1 is not true or false"),
    ('[generalize]\nmethod = "average"\n', "[generalize] method: unknown method 'average' (valid: dba, lab)"),
    ("[generalize]\nn_intervals = 1\n", "[generalize] n_intervals: 1 is too small (valid: an integer >= 2"),
    ("[generalize]\ninterval_seconds = -3.0\n", "[generalize] interval_seconds: -3.0 is too small"),
    ("[generalize]\nn_points = 0\n", "[generalize] n_points: 0 is too small"),
    (
        "[generalize]\nlab_compatible = true\ndemonstrated_ends = true\n",
        "[generalize] demonstrated_ends: true adds points that the lab's script does not make",
    ),
    ('[execute]\nstrategy = "random"\n', "[execute] strategy: unknown strategy 'random' (valid: fte, iet"),
    ("[execute]\nsigma0 = 0.0\n", "[execute] sigma0: 0.0 is too small (valid: a finite number > 0)"),
    ("[execute]\npopulation = 1\n", "[execute] population: 1 is too small (valid: an integer >= 2)"),
    ("[execute]\nmax_evaluations = 0\n", "[execute] max_evaluations: 0 is too small"),
    ("[execute]\nmax_evaluations = 10\n", "[execute] max_evaluations: 10 is less than 16"),
    (
        '[execute]\nstrategy = "iet"\nmax_evaluations = 40\n',
        "[execute] max_evaluations: 40 is less than 80, 5 stages of one generation of 16 (valid: >= 80",
    ),
    ("[execute]\ntarget_fitness = -1.0\n", "[execute] target_fitness: -1.0 is too small"),
    ("[execute]\nrestart_after = 0\n", "[execute] restart_after: 0 is too small (valid: an integer >= 1"),
    (
        '[execute]\nstrategy = "oet"\nfinal_evaluations = 1000\n',
        "[execute] final_evaluations: 1000 must leave a generation of 16 to every waypoint (valid: from 16 to 936)",
    ),
    ('[execute]\ngoal_points = "all"\n', "[execute] goal_points: 'all' is not an integer"),
    ("[verify]\nheight = 8\n", "[verify] height: 8 is too small (valid: an integer from 48 to 4096)"),
    ("[teach\n", "not valid TOML"),
    (b"\xff\xfe[teach]\n", "not valid TOML"),
]


@pytest.mark.parametrize("text, fragment", BAD_CONFIGS)
def test_bad_configs_name_the_file_section_and_key(tmp_path, text, fragment):
    path = tmp_path / "c.toml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(InputError) as error:
        load_config(path)
    assert fragment in str(error.value) and str(error.value).startswith(f"{path}: ")


def test_bad_configs_are_refused_by_cgda_run_before_any_step_with_nothing_written(tmp_path, capsys, monkeypatch):
    def no_step(*args, **kwargs):
        raise AssertionError("a step ran before the experiment file was refused")

    # Refused before the first step starts (teaching takes minutes), not by a timing this busy machine cannot keep.
    monkeypatch.setattr("cgda.runner.experiment.run_cell", no_step)
    for k, (text, fragment) in enumerate(BAD_CONFIGS):
        path = tmp_path / f"bad-{k}.toml"
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        out = tmp_path / f"out-{k}"
        status = main(["run", str(path), "--out", str(out), "--quiet"])
        error = capsys.readouterr().err
        assert status == 2 and error.count("\n") == 1 and fragment in error, (text, error)
        assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"bad-{j}.toml" for j in range(k + 1))


def test_a_missing_config_is_one_line(tmp_path, capsys):
    assert main(["run", str(tmp_path / "absent.toml"), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "absent.toml: no such file, nor the name of one that ships with cgda" in error


def test_teach_options_are_checked_by_the_same_schema():
    assert check_options("teach", {"task": "paint", "demos": None})["demos"] == DEFAULTS["teach"]["demos"]
    with pytest.raises(SettingsError, match=r"^--demos: 0 is too small \(valid: an integer >= 1\)$"):
        check_options("teach", {"task": "paint", "demos": 0})
    with pytest.raises(SettingsError, match=r"^--seed: -2 is too small"):
        check_options("experiment", {"seed": -2})
    with pytest.raises(SettingsError, match=r"--task: unknown task 'pant' \(valid: block-moving, iron, paint\)"):
        check_options("teach", {"task": "pant"})


def test_text_is_valid_toml_without_empty_values():
    parsed = tomllib.loads(config_text(DEFAULTS))
    assert "band" not in parsed["select"] and parsed["teach"]["demos"] == 10


def test_the_select_options_default_to_the_schema():
    from cgda.cli import build_parser

    options = vars(build_parser().parse_args(["select", "somewhere"]))
    shared = {key for key in DEFAULTS["select"] if key in options}
    assert len(shared) >= 6 and {k: options[k] for k in shared} == {k: DEFAULTS["select"][k] for k in shared}
