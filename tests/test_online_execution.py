"""OET on a planar arm reaching for a marker that can be moved while the arm goes: the answer is known.

The features are the hand's position relative to the marker, as a camera would see them, so the goal (a known
motion's features) ends with the hand on the marker. Open-loop plans (FTE) go where the marker was; OET senses
the moved marker, plans in a model re-based on it, and ends on it.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from cgda.dtw import dtw_cost
from cgda.errors import SettingsError
from cgda.execution import (
    Environment,
    OnlineEnvironment,
    SearchSettings,
    execute,
    execute_online,
    waypoints_to_trajectory,
)
from cgda.runner.checkpoint import FileCheckpoint

STEPS = 8  # samples per segment
KNOWN_WAYPOINTS = np.array([[-0.5, 0.4, 0.2], [0.1, 0.5, 0.4], [0.5, 0.3, 0.3]])  # [rad]
LOWER, UPPER = np.array([-1.5, -2.0, -2.0]), np.array([1.5, 2.0, 2.0])  # [rad]
START = np.array([0.0, 0.3, 0.3])  # [rad]
LENGTHS = np.array([0.4, 0.3, 0.2])  # [m]


def hand(joints: np.ndarray) -> np.ndarray:
    """Hand positions (..., 2) [m] of joint positions (..., 3) [rad]."""
    angles = np.cumsum(joints, axis=-1)
    return np.stack([(LENGTHS * np.cos(angles)).sum(-1), (LENGTHS * np.sin(angles)).sum(-1)], -1)


class ReachModel:
    """The kinematic model: the hand relative to a marker standing where it was last seen."""

    feature_names = ("dx", "dy")

    def __init__(self, start: np.ndarray, marker: np.ndarray):
        self.joint_lower, self.joint_upper, self.start = LOWER, UPPER, np.asarray(start, dtype=float)
        self.marker = np.asarray(marker, dtype=float)  # (2,) [m]

    def rollout(self, trajectories: np.ndarray) -> np.ndarray:
        return hand(trajectories) - self.marker


class ReachWorld:
    """The arm in its world: the marker is pushed by ``push`` [m] when the arm reaches sample ``push_at``."""

    feature_names = ReachModel.feature_names

    def __init__(self, marker: np.ndarray, push: np.ndarray | None = None, push_at: int = 0):
        self.joint_lower, self.joint_upper = LOWER, UPPER
        self.push, self.push_at = push, push_at
        self.world = {"joints": START.copy(), "marker": np.asarray(marker, dtype=float), "samples": 0}
        self.drives = 0

    def joint_positions(self) -> np.ndarray:
        return self.world["joints"].copy()

    def perceive(self) -> np.ndarray:
        return hand(self.world["joints"]) - self.world["marker"]

    def model(self) -> ReachModel:
        return ReachModel(self.world["joints"], self.world["marker"])

    def drive(self, segment: np.ndarray) -> np.ndarray:
        self.drives += 1
        sensed = []
        for joints in segment:
            self.world["joints"] = np.array(joints)
            self.world["samples"] += 1
            if self.push is not None and self.world["samples"] == self.push_at:
                self.world["marker"] = self.world["marker"] + self.push
            sensed.append(self.perceive())
        return np.array(sensed)

    def save_state(self) -> dict:
        return copy.deepcopy(self.world)

    def restore_state(self, state: dict) -> None:
        self.world = copy.deepcopy(state)


class KilledWorld(ReachWorld):
    """The world whose controlling process is killed as it starts its ``after``-th segment."""

    def __init__(self, marker: np.ndarray, after: int, **push):
        super().__init__(marker, **push)
        self.after = after

    def drive(self, segment: np.ndarray) -> np.ndarray:
        if self.drives + 1 == self.after:
            raise KeyboardInterrupt
        return super().drive(segment)


MARKER = hand(KNOWN_WAYPOINTS[-1])  # the known motion ends on the marker
PUSH = np.array([0.06, -0.05])  # [m]
PUSH_AT = 10  # of 24 samples: during the second segment
SETTINGS = {
    "n_waypoints": 3,
    "steps_per_segment": STEPS,
    "population": 10,
    "max_evaluations": 900,
    "seed": 1,
}


def _online(world, goal, names, checkpoint=None, resume=False, **settings):
    """OET with these settings, its checkpoint (if any) kept in a file as ``cgda run`` keeps it."""
    kept = None if checkpoint is None else FileCheckpoint(checkpoint, resume)
    return execute_online(world, goal, names, SearchSettings(**settings), checkpoint=kept)


def _planned(model, goal, names, **settings):
    return execute(model, goal, names, SearchSettings(**settings))


@pytest.fixture(scope="module")
def goal() -> np.ndarray:
    """The known motion's features, shape (25, 2), ending at (0, 0): the hand on the marker."""
    return ReachModel(START, MARKER).rollout(waypoints_to_trajectory(START, KNOWN_WAYPOINTS, STEPS))


def _miss(world: ReachWorld) -> float:
    """How far the hand ends from the marker, as sensed [m]."""
    return float(np.linalg.norm(world.perceive()))


def test_the_worlds_meet_the_protocols(goal):
    assert isinstance(ReachModel(START, MARKER), Environment)
    assert isinstance(ReachWorld(MARKER), OnlineEnvironment)
    np.testing.assert_allclose(goal[-1], 0.0, atol=1e-12)
    world = ReachWorld(MARKER, PUSH, PUSH_AT)
    world.drive(np.tile(START, (PUSH_AT, 1)))
    np.testing.assert_allclose(world.world["marker"], MARKER + PUSH)


def test_in_a_still_world_oet_reaches_the_marker_as_fte_does(goal):
    world = ReachWorld(MARKER)
    result = _online(world, goal, ("dx", "dy"), **SETTINGS)
    assert result.strategy == "oet" and result.evaluations <= 900
    assert _miss(world) < 0.01
    planned = _planned(ReachModel(START, MARKER), goal, ("dx", "dy"), **SETTINGS)
    assert _miss(world) <= np.linalg.norm(planned.best_features[-1]) + 0.002
    # The result is what was driven and sensed: the trajectory commanded, the features perceived along it.
    assert result.best_trajectory.shape == (25, 3) and result.best_features.shape == (25, 2)
    np.testing.assert_allclose(result.best_features, ReachModel(START, MARKER).rollout(result.best_trajectory))
    assert result.best_fitness == pytest.approx(dtw_cost(result.best_features, goal))
    assert [record.goal_points for record in result.waypoint_log] == [9, 17, 25]
    assert sum(record.evaluations for record in result.waypoint_log) == result.evaluations


def test_when_the_marker_is_pushed_oet_follows_it_and_an_open_loop_plan_misses(goal):
    world = ReachWorld(MARKER, PUSH, PUSH_AT)
    result = _online(world, goal, ("dx", "dy"), **SETTINGS)
    assert _miss(world) < 0.01
    # The third waypoint was planned from the marker as sensed after the push.
    np.testing.assert_allclose(
        result.waypoint_log[2].sensed_features, hand(result.waypoint_log[2].sensed_joints) - (MARKER + PUSH)
    )
    open_loop = ReachWorld(MARKER, PUSH, PUSH_AT)
    plan = _planned(ReachModel(START, MARKER), goal, ("dx", "dy"), **SETTINGS)
    open_loop.drive(plan.best_trajectory[1:])
    assert _miss(open_loop) > 0.06


def test_a_run_killed_between_waypoints_resumes_to_the_uninterrupted_result(goal, tmp_path):
    push = {"push": PUSH, "push_at": PUSH_AT}
    straight = _online(ReachWorld(MARKER, **push), goal, ("dx", "dy"), **SETTINGS)
    path = tmp_path / "oet.checkpoint"
    with pytest.raises(KeyboardInterrupt):
        _online(KilledWorld(MARKER, after=3, **push), goal, ("dx", "dy"), checkpoint=path, **SETTINGS)
    # A new process: a world at its start, put back from the checkpoint before the third waypoint.
    resumed_world = ReachWorld(MARKER, **push)
    resumed = _online(resumed_world, goal, ("dx", "dy"), checkpoint=path, resume=True, **SETTINGS)
    assert resumed_world.drives == 1
    for name in ("best_waypoints", "best_trajectory", "best_features", "history", "stages"):
        np.testing.assert_array_equal(getattr(straight, name), getattr(resumed, name), err_msg=name)
    assert (straight.best_fitness, straight.evaluations) == (resumed.best_fitness, resumed.evaluations)
    assert [r.to_dict() for r in straight.waypoint_log] == [r.to_dict() for r in resumed.waypoint_log]


def test_the_budget_is_shared_across_waypoints_and_never_exceeded(goal):
    result = _online(ReachWorld(MARKER), goal, ("dx", "dy"), **{**SETTINGS, "max_evaluations": 300})
    assert result.evaluations <= 300
    assert [record.stop_reason for record in result.waypoint_log[:2]] == ["stage budget", "stage budget"]
    assert all(record.evaluations <= 100 for record in result.waypoint_log[:2])
    with pytest.raises(SettingsError, match="max_evaluations: 10 is less than 30, 3 stages of one generation of 10"):
        _online(ReachWorld(MARKER), goal, ("dx", "dy"), **{**SETTINGS, "max_evaluations": 10})


class RebasingWorld(ReachWorld):
    """A world that says its goal reads ``shift`` [m] further along dx than demonstrated, wherever it is sensed."""

    def __init__(self, marker: np.ndarray, shift: float):
        super().__init__(marker)
        self.shift = shift

    def rebased_goal(self, goal_values: np.ndarray, names) -> np.ndarray:
        return goal_values + np.array([self.shift, 0.0]) if names == ("dx", "dy") else goal_values[:1]


def test_oet_plans_against_the_goal_as_the_world_rebases_it(goal):
    world = RebasingWorld(MARKER, shift=0.08)
    result = _online(world, goal, ("dx", "dy"), **SETTINGS)
    assert world.perceive()[0] > 0.03  # in the same world without it, within 0.01 of the marker (above)
    # Each waypoint's record is against the re-based prefix; the result's fitness is against the goal as given.
    last = result.waypoint_log[-1]
    assert last.perceived_fitness == pytest.approx(dtw_cost(result.best_features, goal + [0.08, 0.0]))
    assert result.best_fitness == pytest.approx(dtw_cost(result.best_features, goal))
    with pytest.raises(ValueError, match="rebased_goal returned"):
        _online(world, goal[:, :1], ("dx",), **SETTINGS)


def test_holding_the_last_waypoints_end_against_the_goals_end_lands_on_the_marker(goal):
    # Without the held end the DTW weighs where the motion stops as one cell of some fifty: some seeds stop
    # centimetres from the pushed marker; with it, every one ends on it.
    held, plain = [], []
    for seed in range(6):
        for rest, misses in ((None, held), (0, plain)):
            world = ReachWorld(MARKER, PUSH, PUSH_AT)
            result = _online(world, goal, ReachModel.feature_names, final_rest=rest, **dict(SETTINGS, seed=seed))
            misses.append(_miss(world))
            assert result.settings["final_rest"] == (STEPS if rest is None else 0)
    assert max(held) < 0.003
    assert max(plain) > 0.01
    with pytest.raises(SettingsError, match="final_rest"):
        _online(ReachWorld(MARKER), goal, ReachModel.feature_names, final_rest=-1, **SETTINGS)
    with pytest.raises(SettingsError, match="lookahead, refine_sigma0: for a search in the model"):
        _online(ReachWorld(MARKER), goal, ReachModel.feature_names, lookahead=2, refine_sigma0=0.1, **SETTINGS)


PATCH, PATCH_RADIUS = hand(np.array([0.2, -0.3, 0.2])), 0.03  # [m] the hand there, near the box's middle
CORNER = np.array([-1.4, 1.9, 1.9])  # [rad] the arm's start, near a corner of its box


class PatchModel:
    """A world of plateaus: the feature is 100 once the hand has come within PATCH_RADIUS of PATCH, else 0 (as a
    painted square: no candidate that misses it scores better than another)."""

    feature_names = ("lit",)

    def __init__(self, start: np.ndarray, lit: bool, radius: float = PATCH_RADIUS):
        self.joint_lower, self.joint_upper, self.start = LOWER, UPPER, np.asarray(start, dtype=float)
        self.lit, self.radius = lit, radius  # [m]

    def rollout(self, trajectories: np.ndarray) -> np.ndarray:
        near = np.linalg.norm(hand(trajectories) - PATCH, axis=-1) <= self.radius
        return 100.0 * (np.logical_or.accumulate(near, axis=-1) | self.lit)[..., None]


class PatchWorld(ReachWorld):
    """The arm from CORNER in the patch's world; the patch, once reached, stays lit."""

    feature_names = PatchModel.feature_names

    def __init__(self, radius: float = PATCH_RADIUS):
        super().__init__(MARKER)
        self.world["joints"], self.lit, self.radius = CORNER.copy(), False, radius

    def perceive(self) -> np.ndarray:
        self.lit |= bool(np.linalg.norm(hand(self.world["joints"]) - PATCH) <= self.radius)
        return np.array([100.0 * self.lit])

    def model(self) -> PatchModel:
        return PatchModel(self.world["joints"], self.lit, self.radius)


def test_on_a_plateau_a_stalled_waypoint_search_restarts_elsewhere_in_the_box():
    goal = np.repeat([[0.0], [100.0]], [9, 8], axis=0)  # nothing, then the patch reached by the second waypoint
    settings = {**SETTINGS, "n_waypoints": 2, "max_evaluations": 200, "sigma0": 0.05}
    found = {}
    for restart_after in (None, 2):
        world = PatchWorld()
        result = _online(world, goal, ("lit",), restart_after=restart_after, **settings)
        assert result.evaluations <= 200
        found[restart_after] = world.perceive()[0]
    # From the corner, the search's small steps never leave the plateau; restarted from points drawn over the box, it finds it.
    assert found == {None: 0.0, 2: 100.0}


def test_the_last_waypoint_keeps_final_evaluations_to_find_what_is_left():
    # Nothing to do until the last segment, which must reach the patch: only the last waypoint's search can.
    goal = np.repeat([[0.0], [100.0]], [2 * STEPS + 1, STEPS], axis=0)
    settings = {**SETTINGS, "population": 6, "max_evaluations": 300, "sigma0": 0.05, "restart_after": 2}
    found = {None: [], 240: []}
    for final, lit in found.items():
        for seed in range(8):
            world = PatchWorld(radius=0.05)
            result = _online(world, goal, ("lit",), final_evaluations=final, **{**settings, "seed": seed})
            lit.append(world.perceive()[0] == 100.0)
            spent = [record.evaluations for record in result.waypoint_log]
            assert result.evaluations == sum(spent) <= 300
        # The others share what is not kept (30 each, cumulative); the last has the rest.
        assert spent == ([96, 102, 102] if final is None else [30, 30, 240]), final
    # With an equal share (some 100) the last waypoint's restarts miss the patch on 3 seeds of 8; with 240, on none.
    assert sum(found[None]) == 5 and all(found[240])
    for bad in (5, 289, 300):
        with pytest.raises(SettingsError, match="final_evaluations"):
            _online(PatchWorld(), goal, ("lit",), final_evaluations=bad, **settings)
    with pytest.raises(SettingsError, match="not both"):
        _online(PatchWorld(), goal, ("lit",), final_evaluations=240, stage_evaluations=30, **settings)


class BlindWorld(ReachWorld):
    """A camera that does not see dy at samples ``blind`` (a range): there it reports dy as last seen (a tracker
    holding its last sighting), and says so (``seen``)."""

    def __init__(self, marker: np.ndarray, blind: range):
        super().__init__(marker)
        self.blind, self.mask = blind, [np.ones(2, dtype=bool)]
        self.last_seen = self.perceive()
        self.reported = [self.last_seen]  # what drive gave, sample by sample (the start included)

    def drive(self, segment: np.ndarray) -> np.ndarray:
        sensed = super().drive(segment)
        for row, sample in zip(sensed, range(self.world["samples"] - len(segment) + 1, self.world["samples"] + 1)):
            seen = np.array([True, sample not in self.blind])
            row[~seen] = self.last_seen[~seen]
            self.last_seen, self.mask, self.reported = row.copy(), [*self.mask, seen], [*self.reported, row.copy()]
        return sensed

    def seen(self, n: int) -> np.ndarray:
        return np.array(self.mask[len(self.mask) - n :])


def test_oet_takes_a_feature_it_did_not_see_from_the_model_not_the_trackers_stale_value(goal):
    blind = range(5, 14)  # of 24 samples: across the first two segments
    world = BlindWorld(MARKER, blind)
    result = _online(world, goal, ("dx", "dy"), **SETTINGS)
    true = hand(result.best_trajectory) - MARKER  # (25, 2): what a camera that saw would have perceived
    # The marker stays put, so the model's prediction of the unseen samples is what they were.
    np.testing.assert_allclose(result.best_features, true, atol=1e-12)
    assert sum(record.unseen for record in result.waypoint_log) == len(blind)
    # What the tracker held there is not it: the arm moved while dy was not seen.
    stale = ~np.array(world.mask)[:, 1]
    assert stale.sum() == len(blind) and np.abs(np.array(world.reported)[stale, 1] - true[stale, 1]).min() > 0.005


def test_a_seen_mask_of_the_wrong_shape_is_refused(goal):
    world = BlindWorld(MARKER, range(0))
    world.seen = lambda n: np.ones((n, 1), dtype=bool)  # type: ignore[method-assign]
    with pytest.raises(ValueError, match="env.seen returned"):
        _online(world, goal, ("dx", "dy"), **SETTINGS)
