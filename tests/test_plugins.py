"""Stages of one's own: registered by name, loaded from a plugin module, chosen like the built-in ones."""

from __future__ import annotations

import json
import sys
import textwrap

import numpy as np
import pytest

from cgda import stages
from cgda.cli import main
from cgda.demonstrations import Demonstration, DemonstrationSet, save_demonstrations
from cgda.errors import SettingsError, UnknownChoiceError
from cgda.plugins import PluginError, load_plugins
from cgda.selection import dmf

# A filter that discards exactly the highest-scoring item, whatever alpha says.
PLUGIN = textwrap.dedent("""
    import numpy as np
    import cgda.stages

    @cgda.stages.register("filter", "drop-top")
    def drop_top(scores, embedding, alpha):
        z = cgda.stages.zscores(scores)
        return z, np.arange(len(scores)) == int(np.argmax(scores))
""")


def demonstration_set(outlier: int = 2):
    rng = np.random.default_rng(1)
    demonstrations = []
    for r in range(6):
        n = int(rng.integers(40, 80))
        t = np.linspace(0, 1, n)
        values = np.column_stack([t, np.cos(t), 0.1 * r + 0 * t]) + rng.normal(0, 0.01, (n, 3))
        if r == outlier:
            values[:, :2] += 2.0
        demonstrations.append(Demonstration(f"demo-{r + 1:02d}", t * 4, values, ("a", "b", "c")))
    return DemonstrationSet(tuple(demonstrations), {"task": "test"})


def test_a_registered_stage_is_chosen_by_name(registered):
    @stages.register("filter", "drop-top")
    def drop_top(scores, embedding, alpha):
        return stages.zscores(scores), np.arange(len(scores)) == int(np.argmax(scores))

    result = dmf(demonstration_set(), filter="drop-top", alpha=100.0)
    assert result.demonstrations.discarded == ("demo-03",)
    assert result.features.discarded == ("c",)
    assert stages.register("filter", "drop-top")(drop_top) is drop_top  # the same function again: harmless
    with pytest.raises(SettingsError, match="'zscore' is registered already"):
        stages.register("filter", "zscore")(drop_top)
    with pytest.raises(UnknownChoiceError, match="unknown stage kind 'filtre'; valid: dissimilarity, filter"):
        stages.register("filtre", "x")


def test_select_loads_a_plugin_module(registered, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "my_stages.py").write_text(PLUGIN)
    save_demonstrations(demonstration_set(), tmp_path / "demos")
    assert main(["select", "demos", "--plugin", "my_stages", "--filter", "drop-top", "--json", "out.json"]) == 0
    selected = json.loads((tmp_path / "out.json").read_text())
    assert selected["settings"]["filter"] == "drop-top"
    assert selected["demonstrations"]["discarded"] == ["demo-03"]
    capsys.readouterr()
    # Without the plugin, the name is not a valid choice.
    with pytest.raises(SystemExit) as exit_:
        main(["select", "demos", "--filter", "drop-top-2"])
    assert exit_.value.code == 2 and "invalid choice: 'drop-top-2'" in capsys.readouterr().err


def test_a_plugin_that_does_not_import(registered, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "broken_stages.py").write_text("import numpy\nraise RuntimeError('half written')\n")
    assert main(["select", "demos", "--plugin", "no_such_module"]) == 2
    assert main(["select", "demos", "--plugin", "broken_stages"]) == 2
    assert main(["select", "demos", "--plugin", "./broken_stages.py"]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert lines == [
        "cgda: error: plugin 'no_such_module' does not import: ModuleNotFoundError: No module named 'no_such_module'",
        # The working folder is not searched: a file there is named by its path.
        "cgda: error: plugin 'broken_stages' does not import: no installed module; the file here is named by its "
        "path: --plugin ./broken_stages.py",
        "cgda: error: plugin 'broken_stages.py' does not import: RuntimeError: half written",
    ]
    assert "broken_stages" not in sys.modules
    with pytest.raises(PluginError):
        load_plugins(["no_such_module"])
