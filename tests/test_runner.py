"""The runner's parts without a simulator: the cache, the steps' keys, the scores, the sweep's reports."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cgda.runner.cache import Cache, step_key
from cgda.runner.config import load_config
from cgda.runner.scores import discard_scores
from cgda.runner.steps import Cell
from cgda.runner.steps.select import limits_used, select_key
from cgda.runner.steps.teach import teach_key
from cgda.runner.sweep import read_results
from cgda.runner.sweep_report import PAPER_TABLE_1, ranking, table_1, table_1_markdown
from cgda.tasks import get_task

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


def test_the_cache_keeps_a_result_whole_under_its_key(tmp_path):
    cache = Cache(tmp_path)
    key = step_key("select", 1, teach="abc", settings={"alpha": 0.5, "filter": "zscore"})
    assert key == step_key("select", 1, settings={"filter": "zscore", "alpha": 0.5}, teach="abc")  # any order
    assert key != step_key("select", 2, teach="abc", settings={"alpha": 0.5, "filter": "zscore"})
    assert key != step_key("select", 1, teach="abc", settings={"alpha": 0.50000001, "filter": "zscore"})
    assert not cache.has("select", key)
    folder = cache.put("select", key, {"selection.json": b"{}", "plots/a.png": b"png"})
    assert cache.has("select", key) and folder == cache.path("select", key)
    assert cache.files("select", key) == {"plots/a.png": b"png", "selection.json": b"{}"}
    # Stored once: another put of the same key keeps the first (the same work gives the same files).
    cache.put("select", key, {"selection.json": b"other"})
    assert cache.read("select", key, "selection.json") == b"{}"
    assert [p.name for p in folder.parent.iterdir()] == [key]  # no scratch folder left beside it


def test_cells_share_what_their_settings_share():
    base = load_config(EXPERIMENTS / "block_moving.toml")
    other = json.loads(json.dumps(base))
    other["select"]["alpha"] = 1.0
    reseeded = json.loads(json.dumps(base))
    reseeded["experiment"]["seed"] = 1
    a, b, c = Cell(base), Cell(other), Cell(reseeded)
    assert teach_key(a) == teach_key(b) != teach_key(c)
    assert select_key(a, teach_key(a)) != select_key(b, teach_key(b))
    # The limits are in the selection's key only where the normalization uses them.
    assert limits_used(a) is None


def test_physical_limits_from_the_task_or_a_file(tmp_path):
    config = load_config(EXPERIMENTS / "block_moving.toml")
    config["select"]["normalization"] = "physical"
    limits = limits_used(Cell(config))
    task = get_task("block-moving")
    assert set(limits) == set(task.feature_names)
    assert all(lo < hi for lo, hi in limits.values())
    path = tmp_path / "limits.json"
    path.write_text(json.dumps({name: [-2.0, 2.0] for name in task.feature_names}))
    config["select"]["limits"] = str(path)
    assert limits_used(Cell(config)) == {name: [-2.0, 2.0] for name in task.feature_names}


def test_discard_scores():
    assert discard_scores(["d9", "d3"], ["d3", "d10"]) == {
        "discarded": ["d9", "d3"],
        "expected": ["d3", "d10"],
        "precision": 0.5,
        "recall": 0.5,
        "right": False,
    }
    nothing = discard_scores([], ["d3"])
    assert nothing["precision"] is None and nothing["recall"] == 0.0 and not nothing["right"]
    assert discard_scores([], [])["right"] and discard_scores([], [])["recall"] is None


def test_a_line_cut_short_by_a_kill_is_dropped(tmp_path):
    path = tmp_path / "results.jsonl"
    first, second = '{"settings": {}, "seed": 0}\n', '{"settings": {}, "seed": 1}\n'
    path.write_text(first + second + '{"se')
    assert read_results(path) == [{"settings": {}, "seed": 0}, {"settings": {}, "seed": 1}]
    assert path.read_text() == first + second
    path.write_text(first + "not json\n" + second)
    with pytest.raises(Exception, match="results.jsonl:2: not a line of JSON"):
        read_results(path)


def record(normalization: str, seed: int, success: bool, fitness: float, right: bool = True) -> dict:
    names = list(PAPER_TABLE_1["minmax"])
    return {
        "settings": {"select.normalization": normalization},
        "seed": seed,
        "error": None,
        "success": success,
        "select": {"normalization": normalization, "filter": "zscore", "dissimilarity": "dtw"},
        "demonstrations": {"right": right, "degenerate": False},
        "features": {
            "right": True,
            "degenerate": False,
            "names": names,
            "zscores": [float(seed + k) for k in range(len(names))],
        },
        "execution": {"best_fitness": fitness},
        "outcome": {"predicted": {"green_on_red_error_m": 0.01}},
    }


def test_the_summary_ranks_by_success_then_fitness_and_table_1_takes_one_set_per_seed():
    records = [
        record("none", 0, True, 0.2),
        record("none", 1, False, 0.2),
        record("minmax", 0, True, 0.3),
        record("minmax", 1, True, 0.3),
        record("standardize", 0, True, 0.1),
        record("standardize", 1, True, 0.1, right=False),
    ]
    rows = ranking(records, ["select.normalization"])
    assert [row["settings"] for row in rows] == [
        "normalization=standardize",
        "normalization=minmax",
        "normalization=none",
    ]
    assert rows[0]["success"] == 2 and rows[2]["success"] == 1 and rows[0]["demonstrations_right"] == 1
    table = table_1(records)
    assert list(table) == ["none", "minmax", "standardize"]
    assert table["minmax"]["seeds"] == [0, 1] and table["standardize"]["seeds"] == [0]  # seed 1: a wrong selection
    text = table_1_markdown(table)
    assert "| x1 | 0.500 ± 0.500 | 0.500 ± 0.500 | -0.004 | 0.000 ± 0.000 | 0.301 |" in text
