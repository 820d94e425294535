"""DMF against the paper's worked example, DMF.md's semantics and the lab's saved outputs."""

from __future__ import annotations

import numpy as np
import pytest

from cgda.demonstrations import Demonstration, DemonstrationSet, load_demonstrations
from cgda.errors import SettingsError, UnknownChoiceError
from cgda.selection import dmf, select_demonstrations, select_features
from cgda.stages import NORMALIZATIONS, REDUCTIONS, classical_mds, dbscan_labels, robust_zscores, zscores

FIG2 = np.array([[56, 65, 9], [55, 65, 3], [57, 62, 2], [53, 60, 0], [54, 59, 1], [52, 59, 1]], float)


def make_set(arrays, names=None):
    names = names or [f"f{k + 1}" for k in range(arrays[0].shape[1])]
    return DemonstrationSet(
        tuple(
            Demonstration(f"demo-{r + 1:02d}", np.arange(len(a)) * 0.04, a, tuple(names)) for r, a in enumerate(arrays)
        )
    )


def test_paper_fig2_row_and_column_sums():
    assert REDUCTIONS["rows"](FIG2).ravel().tolist() == [327, 370, 16]
    assert REDUCTIONS["columns"](FIG2).ravel().tolist() == [130, 123, 121, 113, 114, 112]
    assert REDUCTIONS["none"](FIG2) is FIG2


def test_normalizations_follow_dmf_md():
    a = np.array([[1.0, 5.0, 2.0], [3.0, 5.0, 4.0], [2.0, 5.0, 8.0]])
    b = np.array([[4.0, 5.0, -1.0], [0.0, 5.0, 1.0]])
    minmax = NORMALIZATIONS["minmax"]([a, b])
    np.testing.assert_allclose(minmax[0][:, 0], [0.0, 1.0, 0.5])
    np.testing.assert_allclose(minmax[0][:, 1], 0.0)  # constant: scale 1, becomes 0
    standardized = NORMALIZATIONS["standardize"]([a, b])
    np.testing.assert_allclose(standardized[0][:, 2], (a[:, 2] - a[:, 2].mean()) / a[:, 2].std(ddof=0))
    np.testing.assert_allclose(standardized[0][:, 1], 0.0)
    whole = NORMALIZATIONS["whole-experiment"]([a, b])
    np.testing.assert_allclose(whole[1], b / np.array([4.0, 5.0, 8.0]))
    zero_max = NORMALIZATIONS["whole-experiment"]([np.array([[0.0], [-1.0]])])
    np.testing.assert_allclose(zero_max[0], [[0.0], [-1.0]])
    physical = NORMALIZATIONS["physical"]([a], np.array([[0.0, 0.0, 0.0], [10.0, 10.0, 4.0]]))
    np.testing.assert_allclose(physical[0], a / np.array([10.0, 10.0, 4.0]))


def test_zscore_filter_semantics():
    scores = np.array([1.0, 2.0, 3.0, 10.0])
    np.testing.assert_allclose(zscores(scores), (scores - scores.mean()) / scores.std(ddof=0))
    assert zscores(np.full(5, 0.1)).tolist() == [0.0] * 5
    assert robust_zscores(np.array([1.0, 1.0, 1.0, 5.0]))[-1] > 0.5


def test_no_spread_discards_nothing():
    same = np.column_stack([np.linspace(0, 1, 20), np.linspace(1, 0, 20)])
    result = dmf(make_set([same, same.copy(), same.copy()]))
    assert result.demonstrations.discarded == () and result.features.discarded == ()


def test_outlier_demonstration_and_inconsistent_feature():
    rng = np.random.default_rng(0)
    arrays = []
    for _ in range(8):
        n = int(rng.integers(60, 120))
        t = np.linspace(0, 1, n)
        arrays.append(np.column_stack([t, np.sin(3 * t), rng.uniform(-5, 5) + 0 * t]) + rng.normal(0, 0.01, (n, 3)))
    arrays[5] = arrays[5] + np.array([3.0, -4.0, 0.0])
    for reduction in ("columns", "rows", "none"):
        result = dmf(make_set(arrays), reduction=reduction)
        assert "demo-06" in result.demonstrations.discarded
        assert result.features.discarded == ("f3",)
        assert result.kept.feature_names == ("f1", "f2")
        assert "demo-06" not in result.kept.names


def test_results_are_immutable_and_complete():
    rng = np.random.default_rng(3)
    selection = select_demonstrations(make_set([rng.normal(size=(30, 2)) for _ in range(5)]))
    assert selection.distance_matrices.shape == (5, 5)
    with pytest.raises(ValueError):
        selection.scores[0] = 1.0
    assert set(selection.kept) | set(selection.discarded) == set(selection.names)
    features = select_features(make_set([rng.normal(size=(30, 2)) for _ in range(5)]))
    assert features.distance_matrices.shape == (2, 5, 5)
    np.testing.assert_allclose(features.scores, features.distance_matrices.sum(axis=(1, 2)))


def test_mds_and_dbscan_options():
    points = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [5.0, 5.0]])
    matrix = np.linalg.norm(points[:, None] - points[None], axis=2)
    embedding = classical_mds(matrix)
    np.testing.assert_allclose(np.linalg.norm(embedding[:, None] - embedding[None], axis=2), matrix, atol=1e-9)
    assert dbscan_labels(np.array([[0.0], [0.1], [0.2], [9.0]]), eps=0.5).tolist() == [0, 0, 0, -1]
    rng = np.random.default_rng(4)
    arrays = [rng.normal(0, 0.05, (40, 2)) for _ in range(7)] + [rng.normal(3, 0.05, (40, 2))]
    for mapping, filter in (("mds", "zscore"), ("mds", "dbscan"), ("sum", "robust-zscore"), ("sum", "dbscan")):
        result = select_demonstrations(make_set(arrays), mapping=mapping, filter=filter)
        assert "demo-08" in result.discarded, (mapping, filter)
    euclidean = select_demonstrations(make_set(arrays), dissimilarity="euclidean")
    assert "demo-08" in euclidean.discarded


def test_bad_settings():
    arrays = [np.random.default_rng(k).normal(size=(10, 2)) for k in range(3)]
    with pytest.raises(UnknownChoiceError, match="valid: minmax, none, physical, standardize, whole-experiment"):
        dmf(make_set(arrays), normalization="maxmin")
    with pytest.raises(SettingsError, match="hi"):
        dmf(make_set(arrays), normalization="physical", limits={"f1": [1, 0], "f2": [0, 1]})
    with pytest.raises(SettingsError, match="f2"):
        dmf(make_set(arrays), normalization="physical", limits={"f1": [0, 1]})
    with pytest.raises(SettingsError, match="at least 2"):
        select_demonstrations(make_set(arrays[:1]))
    with pytest.raises(SettingsError, match="demonstration selection only"):
        select_features(make_set(arrays), mapping="mds")


FOLDERS = ["jr3", "teo/leftArm", "teo/rightArm"]
SAVED = {"none": "NONE", "minmax": "MINMAX", "standardize": "STANDARDIZED", "whole-experiment": "WHOLE-EXPERIMENT"}


@pytest.mark.parametrize("folder", FOLDERS)
@pytest.mark.parametrize("normalization", list(SAVED))
def test_conformance_with_the_labs_saved_outputs(icra2018, folder, normalization):
    path = icra2018 / "paint" / folder
    saved = np.loadtxt(path / f"{SAVED[normalization]}.txt")
    result = select_features(load_demonstrations(path), normalization=normalization)
    np.testing.assert_array_equal(np.round(result.scores, 6), saved[0])
    np.testing.assert_array_equal(result.discard, saved[1].astype(bool))
    np.testing.assert_array_equal(np.round(result.zscores, 6), saved[2])


def test_degenerate_scores_discard_nothing():
    # Standardizing each demonstration and summing its rows leaves every demonstration's series ~1e-13.
    rng = np.random.default_rng(5)
    arrays = [rng.normal(size=(int(rng.integers(30, 60)), 3)) + 4 * (r == 2) for r in range(6)]
    degenerate = select_demonstrations(make_set(arrays), normalization="standardize", reduction="rows")
    assert degenerate.degenerate and degenerate.discarded == () and degenerate.zscores.tolist() == [0.0] * 6
    assert np.ptp(degenerate.scores) > 0  # they differ, by rounding only
    assert "nothing discarded" in degenerate.warning and degenerate.to_dict()["degenerate"] is True
    informative = select_demonstrations(make_set(arrays), normalization="standardize", reduction="columns")
    assert not informative.degenerate and informative.warning is None
    assert informative.to_dict()["degenerate"] is False
    assert dmf(make_set(arrays), normalization="standardize", reduction="rows").warnings == (degenerate.warning,)


def test_degenerate_on_the_labs_left_arm(icra2018):
    # Without the check DMF discards reduced-data-2 here, on scores of about 1e-13 that rank rounding errors.
    result = select_demonstrations(
        load_demonstrations(icra2018 / "paint" / "teo" / "leftArm"), normalization="standardize", reduction="rows"
    )
    assert result.scores.max() < 1e-12 and result.degenerate and result.discarded == ()


@pytest.mark.parametrize(
    ("normalization", "reduction"),
    [("none", "columns"), ("minmax", "none"), ("whole-experiment", "columns"), ("none", "rows")],
)
def test_one_feature_reuses_the_demonstration_matrix_exactly(normalization, reduction):
    rng = np.random.default_rng(3)
    demonstrations = DemonstrationSet(
        tuple(
            Demonstration(f"d{k}", np.arange(n) * 0.1, rng.normal(size=(n, 1)).cumsum(axis=0) + 5 * (k == 2), ("a",))
            for k, n in enumerate((40, 55, 47, 60, 38))
        )
    )
    result = dmf(demonstrations, normalization=normalization, reduction=reduction)
    alone = select_features(demonstrations.subset(result.demonstrations.kept_indices), normalization=normalization)
    np.testing.assert_array_equal(result.features.distance_matrices, alone.distance_matrices)
    np.testing.assert_array_equal(result.features.scores, alone.scores)
