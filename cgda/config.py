"""Experiment configurations: TOML files read, checked against the known sections and keys, and saved back.

A run saves the configuration it used (after command-line overrides) beside its results, so that it can
be repeated exactly with ``cgda run OUT/config.toml``.
"""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Mapping
from pathlib import Path

from cgda.errors import InputError

# Every section and key an experiment understands, with its default; None marks "no default: optional".
DEFAULTS: dict[str, dict] = {
    "experiment": {"name": "experiment", "seed": 0},
    "teach": {"task": "block-moving", "demos": 10, "incorrect": 2, "width": 640, "height": 480},
    "select": {"demonstration_selection": True, "feature_selection": True, "normalization": "none",
               "reduction": "columns", "dissimilarity": "dtw", "mapping": "sum", "filter": "zscore",
               "alpha": 0.5, "band": None, "limits": None},
    "generalize": {"method": "lab", "n_intervals": None, "interval_seconds": 1.0, "n_points": None},
    "execute": {"strategy": "fte", "n_waypoints": 5, "steps_per_segment": 10, "population": 16,
                "sigma0": 0.3, "max_evaluations": 1000, "target_fitness": None, "goal_points": None},
    "verify": {"width": 640, "height": 480},
}
_TYPES = {bool: (bool,), int: (int,), float: (int, float), str: (str,)}


def _merge(path: Path, loaded: Mapping) -> dict:
    config = copy.deepcopy(DEFAULTS)
    for section, values in loaded.items():
        if section not in DEFAULTS:
            raise InputError(path, f"unknown section [{section}]; valid: {', '.join(DEFAULTS)}")
        if not isinstance(values, Mapping):
            raise InputError(path, f"[{section}] must be a table")
        for key, value in values.items():
            if key not in DEFAULTS[section]:
                raise InputError(path, f"unknown key {key!r} in [{section}]; valid: "
                                       f"{', '.join(DEFAULTS[section])}")
            default = DEFAULTS[section][key]
            if default is not None and not (isinstance(value, _TYPES[type(default)])
                                            and not (type(default) is not bool and isinstance(value, bool))):
                raise InputError(path, f"[{section}] {key} = {value!r}: expected {type(default).__name__}")
            config[section][key] = value
    return config


def load_config(path: str | Path) -> dict:
    """Read an experiment TOML file; missing keys take their defaults.

    Raises
    ------
    InputError
        For a missing or unparsable file, an unknown section or key, or a value of the wrong type.
    """
    path = Path(path)
    try:
        loaded = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise InputError(path, error.strerror or str(error)) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise InputError(path, f"not valid TOML ({error})") from None
    return _merge(path, loaded)


def override(config: dict, section: str, key: str, value: object) -> dict:
    """A copy of ``config`` with one value replaced (command-line options win over the file)."""
    if value is None:
        return config
    changed = copy.deepcopy(config)
    changed[section][key] = value
    return changed


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(value)


def config_text(config: Mapping[str, Mapping]) -> str:
    """The configuration as TOML; keys without a value (None) are left out, so they keep their defaults."""
    parts = []
    for section, values in config.items():
        lines = [f"{key} = {_toml_value(value)}" for key, value in values.items() if value is not None]
        parts.append(f"[{section}]\n" + "".join(line + "\n" for line in lines))
    return "\n".join(parts)
