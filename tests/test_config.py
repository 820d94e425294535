"""Experiment configurations: defaults, strict keys and types, saving and reading back."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from cgda.config import DEFAULTS, config_text, load_config, override
from cgda.errors import InputError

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


def test_override_does_not_touch_the_original(tmp_path):
    config = load_config(EXPERIMENTS / "block_moving.toml")
    changed = override(config, "experiment", "seed", 7)
    assert changed["experiment"]["seed"] == 7 and config["experiment"]["seed"] == 0
    assert override(config, "experiment", "seed", None) is config


@pytest.mark.parametrize("text, fragment", [
    ("[teech]\n", "unknown section [teech]; valid: experiment, teach"),
    ("[teach]\ndemo = 3\n", "unknown key 'demo' in [teach]; valid: task, demos"),
    ("[teach]\ndemos = \"ten\"\n", "demos = 'ten': expected int"),
    ("[teach]\ndemos = true\n", "demos = True: expected int"),
    ("[select]\nalpha = 1\n", None),
    ("[teach\n", "not valid TOML"),
])
def test_bad_configs(tmp_path, text, fragment):
    path = tmp_path / "c.toml"
    path.write_text(text)
    if fragment is None:
        assert load_config(path)["select"]["alpha"] == 1
        return
    with pytest.raises(InputError) as error:
        load_config(path)
    assert fragment in str(error.value) and str(path) in str(error.value)


def test_text_is_valid_toml_without_empty_values():
    parsed = tomllib.loads(config_text(DEFAULTS))
    assert "band" not in parsed["select"] and parsed["teach"]["demos"] == 10
