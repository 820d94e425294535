"""An example DMF stage of one's own, in one file: the ``center`` normalization subtracts from every feature its
mean over all samples of all demonstrations (a shift only, so DTW's distances are those of the raw data up to
the reduction). Import it (``--plugin center_normalization``) and ``[select] normalization = "center"``
chooses it."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

import cgda.stages


@cgda.stages.register("normalization", "center")
def center(values: Sequence[np.ndarray], limits: np.ndarray | None = None) -> list[np.ndarray]:
    """list of (n_steps_r, F) -> the same shapes, each feature's mean over every sample removed."""
    mean = np.concatenate(values, axis=0).mean(axis=0)
    return [v - mean for v in values]
