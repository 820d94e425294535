"""Reports written from results, never recomputed: the selection JSON, z-score bar charts, copies of the kept data."""

from __future__ import annotations

import io
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from cgda._io import atomic_write
from cgda.demonstrations import DemonstrationSet, save_demonstrations
from cgda.selection import DMFResult, Selection


def json_text(data: dict) -> str:
    """Strict JSON: a NaN or infinity (which JSON has no words for) is a bug upstream, never written."""
    return json.dumps(data, indent=2, allow_nan=False) + "\n"


def figure_bytes(figure) -> bytes:
    """A matplotlib figure as PNG bytes (so it can be written atomically), and the figure closed."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    pyplot().close(figure)
    return buffer.getvalue()


def png_image(rgb: np.ndarray) -> bytes:
    """An RGB image (height, width, 3) of uint8 as PNG bytes."""
    import matplotlib.image

    buffer = io.BytesIO()
    matplotlib.image.imsave(buffer, rgb, format="png")
    return buffer.getvalue()


def pyplot():
    """matplotlib's pyplot on the Agg backend (files only, no screen needed), imported when first plotting."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def new_figure(width: float = 7.0, height: float = 3.6):
    return pyplot().subplots(figsize=(width, height))


def plot_zscores(selection: Selection, title: str | None = None) -> bytes:
    """Bar chart of the z-scores with the alpha line, discarded bars in red (the paper's Figs. 7 to 9)."""
    return _zscore_chart(
        selection.kind, selection.names, selection.zscores, selection.discard, selection.settings, title
    )


def plot_selection_block(kind: str, block: Mapping, settings: Mapping) -> bytes:
    """:func:`plot_zscores` of one block of the ``cgda select`` JSON (``kind``: its key) and its settings."""
    discarded = set(block["discarded"])
    return _zscore_chart(
        kind,
        block["names"],
        np.array(block["zscores"]),
        np.array([name in discarded for name in block["names"]]),
        settings,
    )


def _zscore_chart(
    kind: str,
    names: Sequence[str],
    zscores: np.ndarray,
    discard: np.ndarray,
    settings: Mapping,
    title: str | None = None,
) -> bytes:
    figure, axes = new_figure(max(5.0, 0.55 * len(names) + 2.0))
    colours = np.where(discard, "tab:red", "tab:blue")
    axes.bar(range(len(names)), zscores, color=colours)
    axes.set_xticks(range(len(names)), names, rotation=45, ha="right")
    if settings["filter"] != "dbscan":
        axes.axhline(
            settings["alpha"], color="black", linestyle="--", linewidth=1, label=f"alpha = {settings['alpha']:g}"
        )
        axes.legend(loc="upper left")
    axes.axhline(0.0, color="grey", linewidth=0.5)
    axes.set_ylabel("z-score")
    heading = {"demonstrations": "Demonstration", "features": "Feature"}[kind]
    axes.set_title(
        title
        or f"{heading} selection ({settings['normalization']}"
        + (f", {settings['reduction']}" if kind == "demonstrations" and "reduction" in settings else "")
        + ")"
    )
    return figure_bytes(figure)


def write_selection(result: DMFResult, out: str | os.PathLike) -> list[Path]:
    """Write the kept demonstrations (kept features only), ``selection.json`` and the z-score plots.

    Returns the paths written.
    """
    out = Path(out)
    written = save_demonstrations(result.kept, out)
    path = out / "selection.json"
    atomic_write(path, json_text(result.to_dict()))
    written.append(path)
    for selection in (result.demonstrations, result.features):
        if selection is not None:
            path = out / f"zscores-{selection.kind}.png"
            atomic_write(path, plot_zscores(selection))
            written.append(path)
    return written


def plot_trajectories(
    demonstrations: DemonstrationSet, feature_names: Sequence[str], title: str, highlight: Sequence[str] = ()
) -> bytes:
    """One panel per feature, one line per demonstration over its own time (the paper's Figs. 5 and 6).

    Demonstrations named in ``highlight`` (for example the incorrect ones) are drawn thick and labelled.
    """
    figure, panels = pyplot().subplots(len(feature_names), 1, figsize=(7.0, 2.0 * len(feature_names)), sharex=True)
    panels = np.atleast_1d(panels)
    columns = [demonstrations.feature_names.index(name) for name in feature_names]
    for demonstration in demonstrations:
        marked = demonstration.name in highlight
        times = demonstration.times - demonstration.times[0]
        for panel, column in zip(panels, columns):
            panel.plot(
                times,
                demonstration.values[:, column],
                linewidth=2.2 if marked else 0.9,
                label=demonstration.name if marked else None,
                alpha=1.0 if marked else 0.7,
            )
    for panel, name in zip(panels, feature_names):
        panel.set_ylabel(name)
    if highlight:
        panels[0].legend(loc="best", fontsize=8)
    panels[0].set_title(title)
    panels[-1].set_xlabel("time [s]")
    return figure_bytes(figure)


def plot_goal_comparison(
    feature_names: Sequence[str],
    goal: np.ndarray,
    curves: Mapping[str, np.ndarray],
    marks: Mapping[str, float] | None = None,
) -> bytes:
    """Each goal feature against other trajectories of it over normalized time.

    Parameters
    ----------
    goal : array, shape (K, n_features)
    curves : name -> array (n_steps, n_features), for example the kinematic prediction and the perceived replay.
    marks : name -> normalized time, optional
        Moments drawn as vertical lines in every panel (for example when the world was perturbed).
    """
    n = len(feature_names)
    n_columns = 3 if n > 4 else n
    n_rows = -(-n // n_columns)
    figure, panels = pyplot().subplots(n_rows, n_columns, figsize=(3.4 * n_columns, 2.4 * n_rows), squeeze=False)
    for k, name in enumerate(feature_names):
        panel = panels.flat[k]
        panel.plot(np.linspace(0, 1, len(goal)), goal[:, k], "k-o", markersize=3, linewidth=2, label="goal")
        for label, curve in curves.items():
            panel.plot(np.linspace(0, 1, len(curve)), curve[:, k], linewidth=1.2, label=label)
        for (label, moment), colour in zip((marks or {}).items(), ("tab:red", "tab:purple", "tab:brown")):
            panel.axvline(moment, color=colour, linestyle="--", linewidth=1, label=label)
        panel.set_title(name, fontsize=9)
    for panel in panels.flat[n:]:
        panel.set_visible(False)
    panels.flat[0].legend(fontsize=7)
    figure.supxlabel("normalized time")
    figure.tight_layout()
    return figure_bytes(figure)


def plot_fitness(history: np.ndarray, title: str = "CMA-ES fitness") -> bytes:
    """Best fitness so far against evaluations; ``history`` has shape (n_generations, 2)."""
    figure, axes = new_figure(6.0, 3.4)
    axes.plot(history[:, 0], history[:, 1], linewidth=1.5)
    axes.set_yscale("log")
    axes.set_xlabel("evaluations")
    axes.set_ylabel("best fitness (DTW)")
    axes.set_title(title)
    axes.grid(True, which="both", alpha=0.3)
    return figure_bytes(figure)
