"""The reproductions ``cgda reproduce`` knows: their parts, their figures and how ``results.md`` shows them.

Each ``analyse`` reads the parts' records generically: a cell's ``settings`` (the grid's), ``success`` (the
task's criterion, judged by the verify step), ``execution.evaluations``, the selectors' ``right`` flags, and
the numbers of its judged ``outcome`` (what the camera perceived, else the prediction: every numeric key, so
a task's own outcome keys need no naming here).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from cgda.runner.reproduction import Reproduction, register, seed_text
from cgda.runner.sweep_report import PAPER_TABLE_1, table_1, table_1_figure, table_1_markdown
from cgda.stats import bootstrap_median, median_text, rate_text, wilson

NORMALIZATIONS = ("none", "minmax", "standardize", "whole-experiment", "physical")
REDUCTIONS = ("columns", "rows", "none")
STRATEGY = "execute.strategy"
# The paper's own setting (Morante et al., Humanoids 2015: no normalization, DTW of the columns' sums).
PAPER_SETTING = ("none", "columns")


# ------------------------------------------------------------------------------------------------ helpers


def _rate(flags: Sequence[bool]) -> dict:
    return wilson(sum(bool(f) for f in flags), len(flags)).as_dict()


def _text(rate: Mapping) -> str:
    """A stored rate (:meth:`cgda.stats.Rate.as_dict`) as '19/20 = 95.0 % [76.4, 99.1]'."""
    from cgda.stats import Rate

    return rate_text(Rate(rate["successes"], rate["trials"], rate["low"], rate["high"]))


def _median_text(median: Mapping, digits: int = 0) -> str:
    from cgda.stats import Median

    return median_text(Median(**median), digits)


def _judged(record: Mapping) -> dict:
    """The numeric outcome the cell was judged on: as perceived where the camera looked, else as predicted."""
    outcome = record.get("outcome") or {}
    judged = outcome.get("perceived") or outcome.get("predicted") or {}
    return {k: v for k, v in judged.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}


def _by(records: Sequence[Mapping], key: str) -> dict[str, list[Mapping]]:
    groups: dict[str, list[Mapping]] = {}
    for record in records:
        groups.setdefault(str(record["settings"].get(key)), []).append(record)
    return groups


def _strategy_figures(records: Sequence[Mapping], seed: int) -> dict:
    """A strategy's cells: success rate; evaluations, all and to success (median, quartiles, bootstrap
    interval); every outcome number's median; the cells that failed to run count as unsuccessful."""
    evaluations = [r["execution"]["evaluations"] for r in records if "execution" in r]
    to_success = [r["execution"]["evaluations"] for r in records if r["success"] and "execution" in r]
    outcomes: dict[str, list[float]] = {}
    for record in records:
        for key, value in _judged(record).items():
            outcomes.setdefault(key, []).append(float(value))
    return {
        "success": _rate([r["success"] for r in records]),
        "failed": sum(r["error"] is not None for r in records),
        "evaluations": bootstrap_median(evaluations, seed=seed).as_dict(),
        "evaluations_to_success": bootstrap_median(to_success, seed=seed).as_dict(),
        "outcome": {key: bootstrap_median(values, seed=seed).as_dict() for key, values in outcomes.items()},
    }


def _strategies(parts: Mapping[str, list[dict]]) -> dict:
    """{part: {strategy: figures}} (the bootstrap seeded by the part's order, so the figures are repeatable)."""
    return {
        part: {strategy: _strategy_figures(group, seed=index) for strategy, group in _by(records, STRATEGY).items()}
        for index, (part, records) in enumerate(parts.items())
    }


def rates_figure(rates: Mapping[str, Mapping], title: str) -> bytes:
    """Each rate (label: a stored :class:`~cgda.stats.Rate`) as a bar with its 95 % Wilson interval."""
    from cgda.report import figure_bytes, pyplot

    plt = pyplot()
    labels = list(rates)
    values = [100 * (r["rate"] or 0.0) for r in rates.values()]
    below = [v - 100 * r["low"] for v, r in zip(values, rates.values())]
    above = [100 * r["high"] - v for v, r in zip(values, rates.values())]
    figure, axes = plt.subplots(figsize=(1.5 + 0.45 * len(labels), 3.2))
    axes.bar(range(len(labels)), values, yerr=[below, above], color="#1f77b4", capsize=3)
    axes.set_xticks(range(len(labels)), labels, rotation=45, ha="right", fontsize=7)
    axes.set_ylim(0, 105)
    axes.set_ylabel("rate [%] (95 % Wilson interval)")
    axes.set_title(title, fontsize=9)
    figure.tight_layout()
    return figure_bytes(figure)


def _strategy_files(parts: Mapping[str, list[dict]]) -> dict[str, bytes]:
    rates = {
        f"{part}: {strategy.upper()}": figures["success"]
        for part, rows in _strategies(parts).items()
        for strategy, figures in rows.items()
    }
    return {"success.png": rates_figure(rates, "success")} if rates else {}


def _seeds(seeds: Sequence[int]) -> str:
    return f"{len(seeds)} seed{'s' if len(seeds) > 1 else ''} ({seed_text(seeds)})"


def _snippet_key(*names: str) -> str:
    return ".".join(names)


# ------------------------------------------------------------------------------------------------ dmf-2015


def _dmf_analyse(parts: Mapping[str, list[dict]]) -> dict:
    records = parts["dmf-2015"]
    cells = {}
    for normalization in NORMALIZATIONS:
        for reduction in REDUCTIONS:
            group = [
                r
                for r in records
                if r["settings"]["select.normalization"] == normalization
                and r["settings"]["select.reduction"] == reduction
            ]
            if not group:
                continue
            right = [(r.get("demonstrations", {}).get("right"), r.get("features", {}).get("right")) for r in group]
            cells[f"{normalization}/{reduction}"] = {
                "both": _rate([bool(d and f) for d, f in right]),
                "demonstrations": _rate([bool(d) for d, _ in right]),
                "features": _rate([bool(f) for _, f in right]),
                "failed": sum(r["error"] is not None for r in group),
            }
    return {"cells": cells, "table_1": _table_1(records)}


def _table_1(records: Sequence[Mapping]) -> dict:
    """Table I's z-scores per normalization (one set per seed, :func:`cgda.runner.sweep_report.table_1`) and,
    per normalization the paper gives, how often a seed discards (z > 0.5) exactly the features the paper does."""
    table = table_1(records)
    for normalization, entry in table.items():
        if normalization in PAPER_TABLE_1:
            theirs = {name for name, z in PAPER_TABLE_1[normalization].items() if z > 0.5}
            same = [{n for n, z in zip(entry["features"], row) if z > 0.5} == theirs for row in entry["zscores"]]
            entry["paper_discards"] = sorted(theirs)
            entry["same_discards_as_paper"] = _rate(same)
    return table


def _dmf_rates_table(figures: Mapping, kind: str) -> str:
    lines = ["| normalization | " + " | ".join(REDUCTIONS) + " |", "|---|" + "---|" * len(REDUCTIONS)]
    for normalization in NORMALIZATIONS:
        row = [figures["cells"].get(f"{normalization}/{reduction}") for reduction in REDUCTIONS]
        if any(row):
            lines.append(f"| {normalization} | " + " | ".join(_text(c[kind]) if c else "-" for c in row) + " |")
    return "\n".join(lines)


def _dmf_snippets(results: Mapping) -> dict[str, str]:
    figures = results["figures"]
    snippets = {
        "both": _dmf_rates_table(figures, "both"),
        "demonstrations": _dmf_rates_table(figures, "demonstrations"),
        "features": _dmf_rates_table(figures, "features"),
        "seeds": _seeds(results["seeds"]),
    }
    for cell, rates in figures["cells"].items():
        for kind, rate in rates.items():
            if kind != "failed":
                snippets[_snippet_key("rate", kind, *cell.split("/"))] = _text(rate)
    if figures["table_1"]:
        table = table_1_markdown(figures["table_1"]).split("\n", 2)[2].strip()
        names = next(iter(figures["table_1"].values()))["features"]
        for name in (n for n in names if "|" in n):  # a bar inside a table's cell is escaped
            table = table.replace(f"| {name} |", "| " + name.replace("|", "\\|") + " |")
        snippets["table-1"] = table
        for normalization, entry in figures["table_1"].items():
            if "same_discards_as_paper" in entry:
                snippets[_snippet_key("paper-discards", normalization)] = _text(entry["same_discards_as_paper"])
    return snippets


def _dmf_render(results: Mapping) -> str:
    snippets = _dmf_snippets(results)
    paper = "/".join(PAPER_SETTING)
    lines = [
        "The DMF paper's block moving: 10 taught demonstrations, 2 of them wrong, 13 features of which 4 (x2, y2, "
        "x1-x2, y1-y2) record where the green block starts. The paper's choices: discard the 2 incorrect "
        "demonstrations, then those 4 features. The paper made them on its one taught set, with no normalization "
        f"and DTW of the columns' sums ({paper} below); here each rate is over the seeds' taught sets, with its "
        "95 % Wilson interval in brackets.",
        "",
        "## Both selectors make the paper's choices",
        "",
        snippets["both"],
        "",
        "## The demonstration selector discards exactly the 2 incorrect demonstrations",
        "",
        snippets["demonstrations"],
        "",
        "## The feature selector discards exactly x2, y2, x1-x2, y1-y2",
        "",
        snippets["features"],
        "",
        "![both selectors right, per normalization/reduction](both.png)",
        "",
    ]
    if "table-1" in snippets:
        lines += ["## Table I of the paper, ours beside it", "", snippets["table-1"], ""]
        agreement = [
            f"- {normalization}: {snippets[_snippet_key('paper-discards', normalization)]} of the seeds discard "
            f"exactly the paper's {', '.join(entry['paper_discards'])}"
            for normalization, entry in results["figures"]["table_1"].items()
            if "same_discards_as_paper" in entry
        ]
        lines += [
            "Per seed, the features discarded at 0.5 against the paper's:",
            "",
            *agreement,
            "",
            "![Table I](table-1.png)",
        ]
    return "\n".join(lines) + "\n"


def _dmf_files(parts: Mapping[str, list[dict]]) -> dict[str, bytes]:
    cells = _dmf_analyse(parts)["cells"]
    files = (
        {"both.png": rates_figure({c: r["both"] for c, r in cells.items()}, "both selectors right")} if cells else {}
    )
    table = table_1(parts["dmf-2015"])
    return {**files, "table-1.png": table_1_figure(table)} if table else files


register(
    Reproduction(
        name="dmf-2015",
        title="Block moving: DMF's selections (Morante et al., Humanoids 2015)",
        source="Morante, Victores, Balaguer, 'Automatic demonstration and feature selection for robot learning', "
        "IEEE-RAS Humanoids 2015, Table I",
        parts=("dmf-2015",),
        analyse=_dmf_analyse,
        render=_dmf_render,
        snippets=_dmf_snippets,
        files=_dmf_files,
    )
)


# ------------------------------------------------------------------------------------- paint and oet-2018

# The lab's logs (xgnitive, Advanced Robotics 2015): one run each, the evaluations and the wall painted.
LAB_PAINT = {"fte": "3010 evaluations for 90 %", "iet": "1426 evaluations for 83.9 %"}


def _strategy_table(results: Mapping, part: str, beside: Mapping[str, str], label: str) -> str:
    rows = results["figures"]["strategies"][part]
    lines = [
        f"| strategy | success | evaluations to success | evaluations, all | {label} |",
        "|---|---|---|---|---|",
    ]
    for strategy, figures in rows.items():
        lines.append(
            f"| {strategy.upper()} | {_text(figures['success'])} | "
            f"{_median_text(figures['evaluations_to_success'])} | {_median_text(figures['evaluations'])} | "
            f"{beside.get(strategy, '-')} |"
        )
    return "\n".join(lines)


def _outcome_lines(results: Mapping, part: str) -> list[str]:
    lines = []
    for strategy, figures in results["figures"]["strategies"][part].items():
        for key, median in figures["outcome"].items():
            lines.append(f"- {strategy.upper()}, {key}: median {_median_text(median, 4)}")
    return lines


def _strategy_snippets(results: Mapping, beside: Mapping[str, Mapping[str, str]], label: str) -> dict[str, str]:
    snippets = {"seeds": _seeds(results["seeds"])}
    for part, rows in results["figures"]["strategies"].items():
        snippets[_snippet_key("table", part)] = _strategy_table(results, part, beside.get(part, {}), label)
        for strategy, figures in rows.items():
            snippets[_snippet_key("success", part, strategy)] = _text(figures["success"])
            snippets[_snippet_key("evaluations", part, strategy)] = _median_text(figures["evaluations_to_success"])
    return snippets


def _paint_snippets(results: Mapping) -> dict[str, str]:
    return _strategy_snippets(results, {"paint": LAB_PAINT, "paint-from-lab": LAB_PAINT}, "the lab's logs")


def _strategies_render(results: Mapping, snippets: Mapping[str, str], intro: str, titles: Mapping[str, str]) -> str:
    """A strategies reproduction's results.md: ``intro``, then per part, in the order of ``titles`` (the reader's,
    whatever order the parts run in), its title, its table and its outcomes."""
    lines = [intro]
    for part, title in titles.items():
        lines += ["", f"## {title}", "", snippets[_snippet_key("table", part)], ""]
        lines += _outcome_lines(results, part)
    return "\n".join([*lines, "", "![success per strategy](success.png)"]) + "\n"


def _paint_render(results: Mapping) -> str:
    return _strategies_render(
        results,
        _paint_snippets(results),
        "The lab's paint task: the 4 x 4 wall, the percentage painted as the one feature. Success: the camera sees "
        "the whole wall painted after the arm withdrew. Evaluations: median (interquartile range; 95 % bootstrap "
        "interval of the median), over the seeds whose run succeeded (to success) and over all.",
        {"paint": "Taught in simulation (experiments/paint.toml)", "paint-from-lab": "From the lab's recordings"},
    )


def _strategies_analyse(parts: Mapping[str, list[dict]]) -> dict:
    return {"strategies": _strategies(parts)}


register(
    Reproduction(
        name="paint",
        title="Paint: FTE and IET, taught and from the lab's recordings",
        source="the lab's logs (xgnitive; Morante et al., Advanced Robotics 2015): FTE 3010 evaluations for 90 %, "
        "IET 1426 for 83.9 %",
        # The recordings' part first: it teaches nothing, so its figures come within the hour.
        parts=("paint-from-lab", "paint"),
        analyse=_strategies_analyse,
        render=_paint_render,
        snippets=_paint_snippets,
        files=_strategy_files,
    )
)


def _oet_snippets(results: Mapping) -> dict[str, str]:
    return _strategy_snippets(results, {}, "paper")


def _oet_render(results: Mapping) -> str:
    return _strategies_render(
        results,
        _oet_snippets(results),
        "The world changes under the robot, unknown to the executor: the red block pushed 6 cm 40 % of the way "
        "through the motion, or 3 painted squares wiped. OET (online) against the open-loop FTE and IET; success as "
        "the head camera judges it after the motion. The paper (Fernandez-Fernandez et al., IROS 2018) reports no "
        "rates to set beside these.",
        {"block-perturbed": "Block moving, the red block pushed", "paint-perturbed": "Paint, 3 squares wiped"},
    )


register(
    Reproduction(
        name="oet-2018",
        title="OET in a changing world (Fernandez-Fernandez et al., IROS 2018)",
        source="Fernandez-Fernandez, Victores, Balaguer et al., IROS 2018 (xgnitive's cgdaExecutionOET)",
        parts=("block-perturbed", "paint-perturbed"),
        analyse=_strategies_analyse,
        render=_oet_render,
        snippets=_oet_snippets,
        files=_strategy_files,
    )
)
