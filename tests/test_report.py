"""Report figures: PNG bytes written from results, with no figure left open behind them."""

from __future__ import annotations

import numpy as np

from cgda.demonstrations import Demonstration, DemonstrationSet
from cgda.report import plot_fitness, plot_goal_comparison, plot_trajectories, png_image, pyplot


def test_plots_are_png_and_close_their_figures():
    rng = np.random.default_rng(0)
    demonstrations = DemonstrationSet(
        tuple(Demonstration(f"demo-{k}", np.arange(6.0), rng.normal(size=(6, 3)), ("x", "y", "z")) for k in range(3))
    )
    images = [
        plot_trajectories(demonstrations, ("x", "z"), "blocks", highlight=("demo-1",)),
        plot_goal_comparison(
            ("x", "y", "z"),
            rng.normal(size=(4, 3)),
            {"perceived": rng.normal(size=(9, 3))},
            marks={"perturbation": 0.4},
        ),
        plot_fitness(np.array([[16.0, 3.0], [32.0, 1.0]])),
        png_image(np.zeros((4, 5, 3), dtype=np.uint8)),
    ]
    assert all(image[:8] == b"\x89PNG\r\n\x1a\n" for image in images)
    assert pyplot().get_fignums() == []
