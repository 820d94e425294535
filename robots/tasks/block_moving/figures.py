"""The block-moving task's figures: each block's centroid over a taught set (the DMF paper's Figs. 5 and 6)."""

from __future__ import annotations

from collections.abc import Sequence

from cgda.demonstrations import DemonstrationSet
from cgda.report import plot_trajectories

# Each block's colour and the features of its centroid [m].
CENTROIDS = (("red", ("x1", "y1", "z1")), ("green", ("x2", "y2", "z2")))


def trajectory_figures(demonstrations: DemonstrationSet, incorrect: Sequence[str] = ()) -> dict[str, bytes]:
    """``trajectories-red.png`` and ``trajectories-green.png``: a block's centroid (x, y, z) over time, one line
    per demonstration (each (n_steps, F)), those named in ``incorrect`` thick and labelled.

    A block's figure is drawn only where the set holds its centroid's three features (a recorded set may hold
    others).
    """
    figures = {}
    for colour, names in CENTROIDS:
        if set(names) <= set(demonstrations.feature_names):
            title = f"{colour.capitalize()} block centroid [m]"
            figures[f"trajectories-{colour}.png"] = plot_trajectories(demonstrations, names, title, highlight=incorrect)
    return figures
