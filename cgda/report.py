"""Reports written from results, never recomputed: the selection JSON, z-score bar charts, copies of the kept data."""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

import numpy as np

from cgda.demonstrations import atomic_write, save_demonstrations
from cgda.selection import DMFResult, Selection


def json_text(data: dict) -> str:
    return json.dumps(data, indent=2) + "\n"


def figure_bytes(figure) -> bytes:
    """A matplotlib figure as PNG bytes (so it can be written atomically), and the figure closed."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    plt.close(figure)
    return buffer.getvalue()


def new_figure(width: float = 7.0, height: float = 3.6):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=(width, height))


def plot_zscores(selection: Selection, title: str | None = None) -> bytes:
    """Bar chart of the z-scores with the alpha line, discarded bars in red (the paper's Figs. 7 to 9)."""
    figure, axes = new_figure(max(5.0, 0.55 * len(selection.names) + 2.0))
    colours = np.where(selection.discard, "tab:red", "tab:blue")
    axes.bar(range(len(selection.names)), selection.zscores, color=colours)
    axes.set_xticks(range(len(selection.names)), selection.names, rotation=45, ha="right")
    settings = selection.settings
    if settings["filter"] != "dbscan":
        axes.axhline(settings["alpha"], color="black", linestyle="--", linewidth=1,
                     label=f"alpha = {settings['alpha']:g}")
        axes.legend(loc="upper left")
    axes.axhline(0.0, color="grey", linewidth=0.5)
    axes.set_ylabel("z-score")
    axes.set_title(title or f"{selection.kind.capitalize()} selection ({settings['normalization']}"
                   + (f", {settings['reduction']}" if "reduction" in settings else "") + ")")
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
