"""Task features from positions: the 13 block features and the painted percentage, against hand-made cases."""

from __future__ import annotations

import numpy as np

from robots.tasks.block_moving.features import BLOCK_FEATURES, block_features
from robots.tasks.paint.prediction import CLEARANCE, painted_percentage, painted_squares, stuck_against


def test_block_features_of_one_pair_by_hand():
    red, green = np.array([0.5, -0.2, 0.1]), np.array([0.2, 0.2, 0.1])
    expected = [0.5, -0.2, 0.1, 0.2, 0.2, 0.1, 0.3, -0.4, 0.0, 0.3, 0.4, 0.0, 0.5]
    np.testing.assert_allclose(block_features(red, green), expected, atol=1e-12)
    assert len(BLOCK_FEATURES) == 13 and BLOCK_FEATURES[-1] == "distance"


def test_block_features_keep_leading_batch_dimensions():
    rng = np.random.default_rng(0)
    red, green = rng.normal(size=(4, 7, 3)), rng.normal(size=(4, 7, 3))
    features = block_features(red, green)
    assert features.shape == (4, 7, 13)
    np.testing.assert_allclose(features[2, 3], block_features(red[2, 3], green[2, 3]))


def test_painted_squares_are_painted_once_and_stay_painted():
    centres = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    path = np.array([[0.0, -0.5, 0.0], [0.0, 0.05, 0.0], [0.0, 0.5, 0.0], [0.0, 1.09, 0.0], [0.0, 2.0, 0.0]])
    painted = painted_squares(path, centres, radius=0.1)
    np.testing.assert_array_equal(painted, [[0, 0], [1, 0], [1, 0], [1, 1], [1, 1]])
    np.testing.assert_allclose(painted_percentage(path, centres, 0.1), [0, 50, 50, 100, 100])


def test_painted_percentage_of_a_batch_matches_each_path():
    rng = np.random.default_rng(1)
    centres = rng.uniform(size=(16, 3))
    paths = rng.uniform(size=(3, 20, 3))
    batch = painted_percentage(paths, centres, 0.2)
    for k in range(3):
        np.testing.assert_allclose(batch[k], painted_percentage(paths[k], centres, 0.2))


def test_a_hand_that_meets_the_wall_stops_there_for_the_rest_of_the_motion():
    # The wall's plane is x = 1; the hand's front meets it (within CLEARANCE) at the third step, then the planned
    # path comes back off it: the brush stays where the hand was last clear (it was knocked about, it paints no more).
    path = np.array([[0.0, 0.0, 0.0], [0.1, 0.1, 0.0], [0.2, 0.2, 0.0], [0.1, 0.3, 0.0], [0.0, 0.4, 0.0]])
    front = np.array([0.5, 1.0 - 2.0 * CLEARANCE, 1.0 - 0.5 * CLEARANCE, 0.5, 0.5])
    stuck = stuck_against(path, (-1.0, 1.0), (-1.0, 1.0), front, 1.0)
    np.testing.assert_array_equal(stuck, path[[0, 1, 1, 1, 1]])
