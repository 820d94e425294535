"""`cgda reproduce`: the reproductions' sweeps and seeds, their figures from the records, the documentation's
figures generated from the stored results (a figure edited by hand fails), and a small reproduction run,
resumed and published."""

from __future__ import annotations

import json
import shutil
import textwrap
from pathlib import Path

import pytest

from cgda.cli import main
from cgda.runner import publish, reproduce
from cgda.runner.reproduce import FOLDER, SEEDS, get_reproduction, run_reproduction, seeds_of, with_seeds
from cgda.runner.reproductions import LAB_PAINT
from cgda.runner.sweep import load_sweep

ROOT = Path(__file__).resolve().parents[1]
NAMES = ("dmf-2015", "paint", "oet-2018")  # the sweeps; recognition is trials


# ------------------------------------------------------------------------------------- what ships


@pytest.mark.parametrize("name", NAMES)
def test_every_part_is_a_sweep_over_the_reproduction_seeds(name):
    reproduction = get_reproduction(name)
    for part in reproduction.parts:
        sweep = load_sweep(reproduction.sweep_file(part))
        assert sweep.seeds == SEEDS
        assert with_seeds(sweep, seeds_of(2)).resolved() == sweep.resolved()  # so that --resume may add seeds
        assert {seed for _, seed, _ in with_seeds(sweep, seeds_of(2)).checked} == {1000, 1001}


def test_the_reproduction_seeds_are_unused_in_development():
    assert SEEDS == tuple(range(1000, 1020))
    # No test, experiment or documented command uses a seed of 1000 or more but the reproductions'.
    for path in [*ROOT.glob("tests/test_*.py"), *ROOT.glob("experiments/*.toml"), ROOT / "README.md"]:
        if path.name in ("test_reproduce.py",):
            continue
        text = path.read_text(encoding="utf-8")
        for seed in SEEDS:
            assert f"seed {seed}" not in text and f"--seed {seed}" not in text and f"[{seed}" not in text, path


def test_unknown_names_and_seed_counts_are_one_line_and_exit_2(capsys):
    assert main(["reproduce", "iron-2019"]) == 2
    assert "unknown reproduction 'iron-2019'; valid: dmf-2015, oet-2018, paint, recognition" in capsys.readouterr().err
    assert main(["reproduce", "dmf-2015", "--seeds", "21", "--out", "/nonexistent/x"]) == 2
    assert "--seeds 21: from 1 to 20" in capsys.readouterr().err


# ------------------------------------------------------------------------------ figures from records


def _record(seed, normalization, reduction, demonstrations, features, zscores=None):
    names = ["x1", "y1", "z1", "x2", "y2", "z2", "x1-x2", "y1-y2", "z1-z2", "|x1-x2|", "|y1-y2|", "|z1-z2|", "distance"]
    return {
        "settings": {"select.normalization": normalization, "select.reduction": reduction},
        "seed": seed,
        "error": None,
        "success": True,
        "select": {"normalization": normalization, "filter": "zscore", "dissimilarity": "dtw"},
        "demonstrations": {"right": demonstrations},
        "features": {"right": features, "names": names, "zscores": zscores or [0.0] * 13},
        "timing": {"teach": 60.0, "select": 1.0},
    }


def test_dmf_figures_are_the_rates_of_the_records():
    paper = [-0.1, -0.1, -0.1, 1.0, 1.0, -0.1, 1.0, 1.0, -0.1, -0.1, -0.1, -0.1, -0.1]  # minmax's discards but y1
    records = [_record(s, "minmax", "none", True, s != 3, paper) for s in range(20)]
    records += [_record(s, "none", "columns", s < 12, s < 19) for s in range(20)]
    figures = get_reproduction("dmf-2015").analyse({"dmf-2015": records})
    both = figures["cells"]["minmax/none"]["both"]
    assert (both["successes"], both["trials"], round(both["low"], 3), round(both["high"], 3)) == (19, 20, 0.764, 0.991)
    assert figures["cells"]["none/columns"]["both"]["successes"] == 12
    assert figures["cells"]["none/columns"]["features"]["successes"] == 19
    # The paper's minmax column discards y1 as well: no seed here discards exactly what it does.
    assert figures["table_1"]["minmax"]["same_discards_as_paper"]["successes"] == 0
    assert "y1" in figures["table_1"]["minmax"]["paper_discards"]


def _paint_record(seed, strategy, success, evaluations, percent):
    return {
        "settings": {"execute.strategy": strategy},
        "seed": seed,
        "error": None,
        "success": success,
        "execution": {"evaluations": evaluations},
        "outcome": {"predicted": {"final_painted_percent": 100.0}, "perceived": {"final_painted_percent": percent}},
        "timing": {},
    }


def test_paint_figures_count_success_and_the_evaluations_it_took():
    records = [_paint_record(s, "iet", s != 0, 600 + 10 * s, 100.0 if s else 93.75) for s in range(20)]
    figures = get_reproduction("paint").analyse({"paint": records, "paint-from-lab": records[:4]})
    iet = figures["strategies"]["paint"]["iet"]
    assert iet["success"]["successes"] == 19
    assert iet["evaluations_to_success"]["n"] == 19 and iet["evaluations_to_success"]["median"] == 700.0
    assert iet["evaluations"]["median"] == 695.0
    assert iet["outcome"]["final_painted_percent"]["q1"] == 100.0  # the perceived outcome, not the predicted
    results = {"seeds": list(SEEDS), "figures": figures}
    snippets = get_reproduction("paint").snippets(results)
    assert snippets["success.paint.iet"] == "19/20 = 95.0 % [76.4, 99.1]"
    assert LAB_PAINT["iet"] in snippets["table.paint"]


# ----------------------------------------------------------------------------- the documentation


def test_the_documentation_states_its_generated_figures_as_generated():
    assert list(publish.stale()) == []


def _copy_of_the_documentation(folder: Path) -> Path:
    shutil.copytree(ROOT / "docs", folder / "docs")
    shutil.copyfile(ROOT / "README.md", folder / "README.md")
    return folder


def test_a_figure_edited_away_from_its_source_fails(tmp_path):
    root = _copy_of_the_documentation(tmp_path)
    pages = [p for p in publish.documentation_files(root) if publish.MARKER.search(p.read_text())]
    assert pages, "the documentation cites no generated figure"
    page = pages[0]
    text = page.read_text()
    match = publish.MARKER.search(text)
    edited = match.group(3).replace("%", "% ", 1) if "%" in match.group(3) else match.group(3) + " 1"
    page.write_text(text.replace(match.group(0), match.group(0).replace(match.group(3), edited), 1))
    assert list(publish.stale(root)) == [f"{page.relative_to(root)}: {match.group(1)} {match.group(2)}"]
    # And a published results.md edited by hand.
    data = next(p for p in (root / publish.DATA).iterdir() if p.is_dir())
    results_md = data / "results.md"
    results_md.write_text(results_md.read_text().replace("seeds", "seed", 1))
    assert f"{results_md.relative_to(root)}: not what results.json gives" in list(publish.stale(root))


def test_an_unknown_piece_is_refused_naming_the_page(tmp_path):
    root = _copy_of_the_documentation(tmp_path)
    (root / "README.md").write_text("<!-- generated: dmf-2015 no-such-piece -->x<!-- /generated -->\n")
    with pytest.raises(Exception, match="README.md: dmf-2015 has no generated piece 'no-such-piece'"):
        list(publish.stale(root))


# ------------------------------------------------------------------------- a small reproduction, run


SMALL = """
base = "{base}"
[teach]
demos = 5
incorrect = 1
width = 120
height = 90
[execute]
population = 8
max_evaluations = 160
[sweep]
seeds = [1000, 1001, 1002]
[sweep.grid]
"select.normalization" = ["none", "minmax"]
"select.reduction" = ["none"]
"""


@pytest.mark.slow
def test_a_small_reproduction_runs_resumes_and_publishes(tmp_path):
    folder = tmp_path / "sweeps"
    folder.mkdir()
    (folder / "dmf-2015.toml").write_text(textwrap.dedent(SMALL.format(base=(FOLDER.parent / "block_moving.toml"))))
    out = tmp_path / "out"
    results = run_reproduction("dmf-2015", out, seeds=2, workers=2, progress=False, folder=folder)
    assert results["seeds"] == [1000, 1001] and results["parts"]["dmf-2015"]["cells"] == 4
    cells = results["figures"]["cells"]
    assert set(cells) == {"none/none", "minmax/none"} and all(c["both"]["trials"] == 2 for c in cells.values())
    assert (out / "results.md").read_text().count("1000-1001") >= 1
    assert results["provenance"]["commit"] and len(results["provenance"]["runs"]) == 1
    # Resumed: nothing computed again, the same figures, one more run's wall time.
    again = run_reproduction("dmf-2015", out, seeds=2, workers=1, progress=False, folder=folder, resume=True)
    assert again["figures"] == results["figures"] and len(again["provenance"]["runs"]) == 2
    assert again["provenance"]["runs"][1]["cells_run"] == 0
    # Grown by a seed: only its cells are computed.
    grown = run_reproduction("dmf-2015", out, seeds=3, workers=2, progress=False, folder=folder, resume=True)
    assert grown["seeds"] == [1000, 1001, 1002] and grown["provenance"]["runs"][2]["cells_run"] == 2
    assert all(c["both"]["trials"] == 3 for c in grown["figures"]["cells"].values())
    again = run_reproduction("dmf-2015", out, seeds=2, workers=1, progress=False, folder=folder, resume=True)
    assert again["figures"] == results["figures"]
    with pytest.raises(Exception, match="--resume continues it"):
        run_reproduction("dmf-2015", out, seeds=2, progress=False, folder=folder)
    # Published into a documentation of one page: the page then holds these figures, and nothing is stale.
    root = tmp_path / "site"
    (root / "docs").mkdir(parents=True)
    (root / "README.md").write_text(
        "Both right on <!-- generated: dmf-2015 seeds --><!-- /generated -->:\n\n"
        "<!-- generated: dmf-2015 both --><!-- /generated -->\n"
    )
    written = publish.publish("dmf-2015", out, root)
    assert root / "README.md" in written and "| none | - | - | 2/2" in (root / "README.md").read_text()
    assert root / publish.DATA / "dmf-2015" / "results.json" in written
    assert json.loads((root / publish.DATA / "dmf-2015" / "results.json").read_text()) == again
    assert list(publish.stale(root)) == []


def test_an_interrupted_reproduction_records_the_time_it_ran_and_the_cells_it_recorded(tmp_path, monkeypatch):
    out = tmp_path / "out"

    def interrupted(reproduction, sweeps, seeds, where, *args):
        (where / "dmf-2015").mkdir(parents=True)
        (where / "dmf-2015" / "results.jsonl").write_text('{"settings": {}, "seed": 1000}\n')
        raise KeyboardInterrupt

    monkeypatch.setattr(reproduce, "_run_parts", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_reproduction("dmf-2015", out, seeds=1, progress=False)
    (run,) = json.loads((out / reproduce.WALL).read_text())["runs"]
    assert run["interrupted"] is True and run["cells_run"] == 1 and run["wall_s"] >= 0.0
    assert ", interrupted" in reproduce._run_text(run)


# ------------------------------------------------------------------------------------- recognition


def test_recognition_is_registered_by_robots_and_its_trials_are_seeded():
    from robots.tasks.block_moving.recognition import demonstration_seeds, recognition_trial

    reproduction = get_reproduction("recognition")
    assert reproduction.parts == () and set(reproduction.trials) == {"recognition", "recognition-camera"}
    assert reproduction.trials["recognition-camera"].seeds_of(SEEDS) == SEEDS[:10]  # the camera's costly trials
    assert reproduction.trials["recognition"].seeds_of(SEEDS) == SEEDS
    seeds = demonstration_seeds(1000)
    assert seeds == demonstration_seeds(1000) and len(set(seeds)) == len(seeds) and min(seeds) >= 10_000
    trial = recognition_trial(1000, {"starts": "default", "sensing": "true"})
    assert trial["queries"] == 60 and trial["wrong"] == len(trial["misrecognized"])
    assert "x2" not in trial["features"]  # where the green block starts varies: DMF drops it for every action
    records = [{"settings": {"starts": "default", "sensing": "true"}, "seed": 1000, "error": None, **trial}]
    figures = reproduction.analyse({"recognition": records})
    assert figures["settings"]["default, true"]["error"]["trials"] == 60
    snippets = reproduction.snippets({"seeds": [1000], "figures": figures})
    assert snippets["error.default.true"].startswith(f"{trial['wrong']}/60 = ")
