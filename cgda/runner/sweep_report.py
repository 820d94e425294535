"""A sweep's tables and figures, made from its ``results.jsonl`` alone (never recomputed).

- ``results.csv``: one row per cell, the JSON flattened;
- ``summary.md``: the settings ranked by success rate, then by mean best fitness; what the cache saved;
- ``success.png``: a heat map of success, settings x seeds;
- ``table-1.md``, ``table-1.png``: the feature z-scores per normalization (mean and spread over seeds), as
  the DMF paper's Table I, beside the paper's published values.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cgda._io import atomic_write
from cgda.report import figure_bytes, pyplot
from cgda.runner.sweep import RESULTS, read_results

# The DMF paper's Table I (Morante et al., Humanoids 2015): feature selection's z-scores on the block-moving
# experiment once the two incorrect demonstrations are discarded, per normalization.
PAPER_TABLE_1: dict[str, dict[str, float]] = {
    "minmax": {
        "x1": -0.004,
        "y1": 0.743,
        "z1": -0.657,
        "x2": 1.223,
        "y2": 1.439,
        "z2": -1.080,
        "x1-x2": 1.166,
        "y1-y2": 1.435,
        "z1-z2": -1.088,
        "|x1-x2|": -0.782,
        "|y1-y2|": -0.917,
        "|z1-z2|": -0.484,
        "distance": -0.992,
    },
    "standardize": {
        "x1": 0.301,
        "y1": 0.650,
        "z1": -1.080,
        "x2": 1.209,
        "y2": 1.334,
        "z2": -1.010,
        "x1-x2": 1.201,
        "y1-y2": 1.334,
        "z1-z2": -1.032,
        "|x1-x2|": -0.891,
        "|y1-y2|": -0.977,
        "|z1-z2|": -0.034,
        "distance": -0.996,
    },
    "whole-experiment": {
        "x1": -0.956,
        "y1": -0.889,
        "z1": -0.929,
        "x2": -0.37,
        "y2": 1.874,
        "z2": -0.728,
        "x1-x2": 1.670,
        "y1-y2": 1.679,
        "z1-z2": -0.257,
        "|x1-x2|": 0.004,
        "|y1-y2|": -0.041,
        "|z1-z2|": -0.440,
        "distance": -0.609,
    },
    "physical": {
        "x1": -1.030,
        "y1": -1.077,
        "z1": -0.985,
        "x2": 2.396,
        "y2": 1.570,
        "z2": -0.226,
        "x1-x2": 0.662,
        "y1-y2": 0.246,
        "z1-z2": -0.637,
        "|x1-x2|": 0.204,
        "|y1-y2|": -0.152,
        "|z1-z2|": -0.258,
        "distance": -0.711,
    },
}
NORMALIZATION_ORDER = ("none", "minmax", "standardize", "whole-experiment", "physical")


def write_reports(out: str | Path, counts: Mapping | None = None) -> None:
    """Write every report of the sweep in ``out`` from its ``results.jsonl`` (``counts``: the last run's)."""
    out = Path(out)
    records = read_results(out / RESULTS)
    keys = _setting_keys(records)
    atomic_write(out / "results.csv", results_csv(records, keys))
    atomic_write(out / "summary.md", summary_markdown(records, keys, counts))
    if records:
        atomic_write(out / "success.png", success_heatmap(records, keys))
    table = table_1(records)
    if table:
        atomic_write(out / "table-1.md", table_1_markdown(table))
        atomic_write(out / "table-1.png", table_1_figure(table))


def _setting_keys(records: Sequence[Mapping]) -> list[str]:
    keys: list[str] = []
    for record in records:
        keys.extend(k for k in record["settings"] if k not in keys)
    return keys


def _label(settings: Mapping, keys: Sequence[str]) -> str:
    return ", ".join(f"{key.split('.', 1)[1]}={settings.get(key)}" for key in keys) or "(base)"


def _flat(record: Mapping, prefix: str = "") -> dict:
    """Scalars of a nested record as {dotted.name: value} (lists joined with spaces)."""
    flat: dict = {}
    for key, value in record.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(_flat(value, name + "."))
        elif isinstance(value, list):
            if all(not isinstance(v, (list, Mapping)) for v in value) and key not in ("names", "zscores"):
                flat[name] = " ".join(map(str, value))
        else:
            flat[name] = value
    return flat


def results_csv(records: Sequence[Mapping], keys: Sequence[str]) -> str:
    """One row per cell; the columns: the settings, the seed, then every scalar of the record."""
    rows = [
        {
            **{key: r["settings"].get(key) for key in keys},
            **{k: v for k, v in _flat(r).items() if not k.startswith("settings.")},
        }
        for r in records
    ]
    columns: list[str] = []
    for row in rows:
        columns.extend(c for c in row if c not in columns)
    text = io.StringIO()
    writer = csv.DictWriter(text, columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return text.getvalue()


def _groups(records: Sequence[Mapping], keys: Sequence[str]) -> dict[str, list[Mapping]]:
    groups: dict[str, list[Mapping]] = {}
    for record in records:
        groups.setdefault(_label(record["settings"], keys), []).append(record)
    return groups


def _score(record: Mapping) -> float | None:
    """The task's number to rank by (the record's ``score``: the perceived one where there is one, else the
    prediction's; :func:`cgda.runner.sweep.task_score`), or None."""
    score = record.get("score")
    return None if not isinstance(score, Mapping) else score.get("value")


def score_name(records: Sequence[Mapping]) -> tuple[str, str] | None:
    """(key, "lower" or "higher") of the number the records' task ranks by, or None (no record has one)."""
    for record in records:
        score = record.get("score")
        if isinstance(score, Mapping):
            return str(score["key"]), str(score["better"])
    return None


def ranking(records: Sequence[Mapping], keys: Sequence[str]) -> list[dict]:
    """Per setting: success rate, right demonstrations and features, mean fitness and the task's mean score;
    ranked by success rate (high first), then the task's mean score (the better first, by its ranking), then
    mean best fitness (low first)."""
    named = score_name(records)
    sign = -1.0 if named is not None and named[1] == "higher" else 1.0
    rows: list[dict[str, Any]] = []
    for label, group in _groups(records, keys).items():
        fitness = [r["execution"]["best_fitness"] for r in group if "execution" in r]
        outcome = [e for e in (_score(r) for r in group) if e is not None]
        rows.append(
            {
                "settings": label,
                "cells": len(group),
                "success": sum(bool(r["success"]) for r in group),
                "demonstrations_right": sum(bool(r.get("demonstrations", {}).get("right")) for r in group),
                "features_right": sum(bool(r.get("features", {}).get("right")) for r in group),
                "degenerate": sum(
                    bool(r.get("demonstrations", {}).get("degenerate") or r.get("features", {}).get("degenerate"))
                    for r in group
                ),
                "failed": sum(r["error"] is not None for r in group),
                "mean_fitness": float(np.mean(fitness)) if fitness else None,
                "mean_outcome": float(np.mean(outcome)) if outcome else None,
            }
        )
    rows.sort(
        key=lambda row: (
            -row["success"] / row["cells"],
            sign * row["mean_outcome"] if row["mean_outcome"] is not None else np.inf,
            row["mean_fitness"] if row["mean_fitness"] is not None else np.inf,
        )
    )
    return rows


def _number(value: float | None, digits: int = 4) -> str:
    return "-" if value is None else f"{value:.{digits}g}"


def summary_markdown(records: Sequence[Mapping], keys: Sequence[str], counts: Mapping | None = None) -> str:
    rows = ranking(records, keys)
    named = score_name(records)
    by_score = "" if named is None else f"the task's mean {named[0]} ({named[1]} is better), then by "
    succeeded = sum(bool(r["success"]) for r in records)
    lines = [
        "# Sweep summary",
        "",
        f"{len(records)} cells, {len(rows)} settings; ranked by success rate, then by {by_score}"
        "mean best fitness (the execution's DTW to the goal; lower is better).",
        "",
        f"Success rate over every cell: {succeeded}/{len(records)}"
        + (f" ({100.0 * succeeded / len(records):.0f} %)" if records else "")
        + ".",
        "",
        "| rank | settings | success | demonstrations right | features right | degenerate | failed | "
        f"mean best fitness | mean {'outcome' if named is None else named[0]} |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for rank, row in enumerate(rows, 1):
        n = row["cells"]
        lines.append(
            f"| {rank} | {row['settings']} | {row['success']}/{n} | {row['demonstrations_right']}/{n} | "
            f"{row['features_right']}/{n} | {row['degenerate']} | {row['failed']} | "
            f"{_number(row['mean_fitness'])} | {_number(row['mean_outcome'])} |"
        )
    lines += _randomized_worlds(records, keys)
    failed = [r for r in records if r["error"] is not None]
    if failed:
        lines += ["", "## Failed cells", ""]
        lines += [f"- {_label(r['settings'], keys)}, seed {r['seed']}: {r['error']}" for r in failed[:50]]
        if len(failed) > 50:
            lines.append(f"- ... and {len(failed) - 50} more (results.jsonl has them all)")
    if counts:
        lines += [
            "",
            "## The cache at work (this run)",
            "",
            f"{counts['cells']} cells, {counts['resumed']} of them finished by an earlier run.",
            "",
            "| step | requested by the cells | computed | found in the cache |",
            "|---|---|---|---|",
        ]
        lines += [
            f"| {step} | {counts['requested'][step]} | {counts['computed'][step]} | {counts['cached'][step]} |"
            for step in counts["requested"]
        ]
    return "\n".join(lines) + "\n"


def _randomized_worlds(records: Sequence[Mapping], keys: Sequence[str]) -> list[str]:
    """The summary's table of the worlds drawn per cell (``[world.randomize]``), if any were: each cell's drawn
    values, its success and score."""
    from cgda.runner.world import flat_keys

    drawn = [r for r in records if isinstance(r.get("world"), Mapping) and r["world"].get("randomized")]
    if not drawn:
        return []
    names = sorted({key for r in drawn for key in r["world"]["randomized"]})
    lines = [
        "",
        "## The worlds drawn per cell",
        "",
        "Ranges: " + ", ".join(f"{name} in {drawn[0]['world']['randomized'].get(name)}" for name in names) + ".",
        "",
        "| settings | seed | " + " | ".join(names) + " | success | score |",
        "|---|---|" + "---|" * len(names) + "---|---|",
    ]
    for record in sorted(drawn, key=lambda r: (_label(r["settings"], keys), r["seed"])):
        values = flat_keys(record["world"]["values"])
        cells = [_number(values.get(name)) for name in names]
        lines.append(
            f"| {_label(record['settings'], keys)} | {record['seed']} | "
            + " | ".join(cells)
            + f" | {'yes' if record['success'] else 'no'} | {_number(_score(record))} |"
        )
    return lines


def success_heatmap(records: Sequence[Mapping], keys: Sequence[str]) -> bytes:
    """Settings (rows, in the summary's order) x seeds (columns): green success, red not, grey failed."""
    from matplotlib.colors import ListedColormap

    plt = pyplot()

    order = [row["settings"] for row in ranking(records, keys)]
    seeds = sorted({r["seed"] for r in records})
    grid = np.full((len(order), len(seeds)), np.nan)
    for record in records:
        value = -1.0 if record["error"] is not None else float(bool(record["success"]))
        grid[order.index(_label(record["settings"], keys)), seeds.index(record["seed"])] = value
    figure, axes = plt.subplots(figsize=(2.5 + 0.45 * len(seeds), 1.0 + 0.17 * len(order)))
    axes.imshow(
        grid,
        cmap=ListedColormap(["#aaaaaa", "#d62728", "#2ca02c"]),
        vmin=-1,
        vmax=1,
        aspect="auto",
        interpolation="nearest",
    )
    axes.set_xticks(range(len(seeds)), [str(s) for s in seeds])
    axes.set_yticks(range(len(order)), order, fontsize=max(4, min(8, 600 // max(len(order), 1))))
    axes.set_xlabel("seed")
    axes.set_title("success (green), not (red), failed (grey)", fontsize=9)
    return figure_bytes(figure)


def table_1(records: Sequence[Mapping]) -> dict[str, dict]:
    """Feature z-scores per normalization, one set per seed, from the cells whose demonstration selection
    discarded exactly the incorrect demonstrations (as the paper's Table I was made), with the z-score filter
    and DTW.

    Returns {normalization: {"features": names, "zscores": (n_seeds, n_features) list, "seeds": [...]}}.
    Feature z-scores depend on the normalization and the kept demonstrations only (not on the filter or
    alpha), so one cell per (normalization, seed) gives them.
    """
    table: dict[str, dict] = {}
    for record in records:
        # The paper's z-scores: the standard ones (a robust filter's are on another scale), DTW as its measure.
        if not (
            record.get("demonstrations", {}).get("right")
            and "features" in record
            and record["select"]["filter"] == "zscore"
            and record["select"]["dissimilarity"] == "dtw"
        ):
            continue
        normalization = record["select"]["normalization"]
        entry = table.setdefault(normalization, {"features": record["features"]["names"], "zscores": [], "seeds": []})
        if record["seed"] not in entry["seeds"]:
            entry["seeds"].append(record["seed"])
            entry["zscores"].append(record["features"]["zscores"])
    return dict(
        sorted(
            table.items(),
            key=lambda item: (
                NORMALIZATION_ORDER.index(item[0]) if item[0] in NORMALIZATION_ORDER else len(NORMALIZATION_ORDER)
            ),
        )
    )


def table_1_markdown(table: Mapping[str, Mapping]) -> str:
    names = next(iter(table.values()))["features"]
    header = ["feature"]
    for normalization, entry in table.items():
        header.append(f"{normalization} (n={len(entry['seeds'])})")
        if normalization in PAPER_TABLE_1:
            header.append("paper")
    lines = [
        "# Table I: feature selection's z-scores per normalization",
        "",
        "Ours: mean ± standard deviation over the seeds whose demonstration selection discarded exactly "
        "the incorrect demonstrations (n of them); **bold**: discarded at alpha 0.5 (z > 0.5). Paper: "
        "Morante et al., Humanoids 2015, Table I.",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for k, name in enumerate(names):
        cells = [name]
        for normalization, entry in table.items():
            z = np.array(entry["zscores"])[:, k]
            text = f"{z.mean():.3f} ± {z.std():.3f}"
            cells.append(f"**{text}**" if z.mean() > 0.5 else text)
            if normalization in PAPER_TABLE_1:
                paper = PAPER_TABLE_1[normalization].get(name)
                cells.append("-" if paper is None else (f"**{paper:.3f}**" if paper > 0.5 else f"{paper:.3f}"))
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Agreement (features discarded at 0.5, ours by the mean z-score, against the paper's):", ""]
    for normalization, entry in table.items():
        if normalization not in PAPER_TABLE_1:
            continue
        ours = {n for n, z in zip(names, np.mean(entry["zscores"], axis=0)) if z > 0.5}
        theirs = {n for n, z in PAPER_TABLE_1[normalization].items() if z > 0.5}
        correlation = np.corrcoef(
            np.mean(entry["zscores"], axis=0), [PAPER_TABLE_1[normalization].get(n, np.nan) for n in names]
        )[0, 1]
        lines.append(
            f"- {normalization}: both {sorted(ours & theirs) or 'none'}; only ours "
            f"{sorted(ours - theirs) or 'none'}; only the paper {sorted(theirs - ours) or 'none'}; "
            f"correlation of the z-scores {correlation:.2f}"
        )
    return "\n".join(lines) + "\n"


def table_1_figure(table: Mapping[str, Mapping]) -> bytes:
    """One panel per normalization: our mean z-score per feature (bars, spread as error bars), the paper's
    (black marks), the threshold alpha = 0.5 (dashed)."""
    plt = pyplot()

    names = next(iter(table.values()))["features"]
    figure, axes = plt.subplots(len(table), 1, figsize=(8, 2.2 * len(table)), sharex=True, squeeze=False)
    positions = np.arange(len(names))
    for axis, (normalization, entry) in zip(axes[:, 0], table.items()):
        z = np.array(entry["zscores"])
        axis.bar(
            positions,
            z.mean(axis=0),
            yerr=z.std(axis=0),
            color="#1f77b4",
            alpha=0.8,
            capsize=2,
            label=f"ours (n={len(entry['seeds'])})",
        )
        if normalization in PAPER_TABLE_1:
            axis.plot(
                positions,
                [PAPER_TABLE_1[normalization].get(n, np.nan) for n in names],
                "k_",
                markersize=14,
                markeredgewidth=2,
                label="paper",
            )
        axis.axhline(0.5, color="grey", linestyle="--", linewidth=0.8)
        axis.set_ylabel("z-score")
        axis.set_title(normalization, fontsize=9)
        axis.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xticks(positions, names, rotation=45, ha="right")
    figure.tight_layout()
    return figure_bytes(figure)
