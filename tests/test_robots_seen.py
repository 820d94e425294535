"""Perception that admits not seeing: a block on the floor is not seen, and its outcome is unknown, not the last
sighting; a board moved back is seen where it is, and nothing on it painted.

Each physical test runs with the camera, and with mutants under which it must fail: :class:`TruthSensor`
(perception replaced by the simulator's truth, which always "sees" everything: a test that passed there would not
be testing perception) and, for the block, :class:`HoldingSensor` (the camera, with what it missed filled by the
last sighting: the tracker as it was).
"""

from __future__ import annotations

import numpy as np
import pytest
from motions import straight_line

from cgda.runner.steps.verify import judged_success, seen_report
from cgda.tasks import get_task
from robots.kinematic import task_setup
from robots.perception import Seen, hold_last_seen, unknown_outcome
from robots.sensed import SensedEnvironment
from robots.tasks.block_moving.perception import block_seen
from robots.tasks.paint.perception import wall_seen
from robots.tasks.paint.scene import PaintScene
from robots.teach import _seen as teach_seen

SCENE = PaintScene()


def test_a_block_missing_from_the_last_frames_is_held_but_not_seen():
    red, green = [0.53, -0.19, -0.095], [0.60, -0.30, -0.06]
    located = np.array([[*red, *green], [*red, *green], [*red, np.nan, np.nan, np.nan]])
    seen = block_seen(located)
    assert seen.objects["red"].tolist() == [True, True, True]
    assert seen.objects["green"].tolist() == [True, True, False]
    # x1 rests on the red block only; x2, the differences and the distance on the green one too.
    assert seen.features[-1].tolist() == [True] * 3 + [False] * 10
    assert seen.fractions() == {"red": 1.0, "green": pytest.approx(2 / 3)}
    assert seen.unseen_at_last() == "green not seen at the last look"
    assert np.isfinite(hold_last_seen(located, "test")).all()  # the tracker fills the gap: values, not sightings
    assert seen[:-1].unseen_at_last() is None


def test_an_outcome_not_seen_is_unknown_and_one_seen_is_kept():
    outcome = {"green_on_red_error_m": 0.21, "final_green": [0.6, -0.3, -0.06], "true_green_on_red_error_m": 1.18}
    unknown = unknown_outcome(outcome, "green not seen at the last look")
    assert unknown == {
        "green_on_red_error_m": None,
        "final_green": None,
        "true_green_on_red_error_m": 1.18,
        "perceived_unknown": "green not seen at the last look",
    }
    assert unknown_outcome(outcome, None) == {**outcome, "perceived_unknown": None}


def test_an_unknown_outcome_is_no_success_and_the_report_says_why():
    task = get_task("block-moving")
    outcome = {"green_on_red_error_m": 0.004, "true_green_on_red_error_m": 0.003}
    assert judged_success(task, outcome) and judged_success(task, unknown_outcome(outcome, None))
    unknown = unknown_outcome({**outcome, "true_green_on_red_error_m": 0.004}, "green not seen at the last look")
    assert not judged_success(task, unknown)  # the truth succeeded: perception cannot say so
    report = seen_report({**unknown, "seen": {"red": 1.0, "green": 0.5}})
    assert report == {"seen": {"red": 1.0, "green": 0.5}, "perceived_unknown": "green not seen at the last look"}


def test_a_wall_is_seen_only_where_every_square_is():
    squares = len(SCENE.wall.centres)
    all_seen = np.concatenate([[25.0], np.r_[np.ones(4), np.zeros(squares - 4)], np.ones(squares)])
    one_hidden = all_seen.copy()
    one_hidden[1 + squares + 7] = 0.0
    seen = wall_seen(np.array([all_seen, one_hidden]))
    assert isinstance(seen, Seen) and seen.objects["wall"].tolist() == [True, False]
    assert seen.features[:, 0].tolist() == [True, False]
    assert seen.unseen_at_last() == "wall not seen at the last look"


def test_teaching_records_what_was_seen_also_at_the_end():
    task = get_task("block-moving")
    red, green = [0.53, -0.19, -0.095], [0.60, -0.30, -0.06]
    times = np.array([0.0, 0.04, 0.08])
    hidden_a_moment = np.array([[*red, *green], [*red, np.nan, np.nan, np.nan], [*red, *green]])
    seen = teach_seen(task, hidden_a_moment, "demo-01", times)
    assert seen.values[:, 3].tolist() == [1.0, 0.0, 1.0] and seen.values[:, 0].tolist() == [1.0, 1.0, 1.0]
    gone_at_the_end = hidden_a_moment[[0, 2, 1]]
    assert teach_seen(task, gone_at_the_end, "demo-02", times).values[:, 3].tolist() == [1.0, 1.0, 0.0]


# ---------------------------------------------------------------------------------------- in the physical world


class TruthSensor:
    """The mutant: perception replaced by the simulator's truth, in the sensor's raw layout (block moving: both
    centres; paint: the percentage, each square, each square seen)."""

    def __init__(self, sensed: SensedEnvironment):
        self.sensed = sensed

    def sense(self, frame) -> np.ndarray:
        sensed, task = self.sensed, self.sensed.setup.task
        truth = task.truth(sensed.simulation, sensed.setup.scene, sensed._task_state)
        if task.name != "paint":
            return truth
        painted = sensed._task_state.get("painted", np.zeros(len(sensed.setup.scene.wall.centres), dtype=bool))
        return np.concatenate([[truth[3]], painted, np.ones(len(painted))])


class HoldingSensor:
    """The mutant: the camera, with what a frame missed filled by the last sighting before it reaches the task."""

    def __init__(self, sensor):
        self.sensor, self.last = sensor, None

    def sense(self, frame) -> np.ndarray:
        sensed = self.sensor.sense(frame)
        self.last = sensed if self.last is None else np.where(np.isfinite(sensed), sensed, self.last)
        return self.last


def verified(setup, trajectory: np.ndarray, perception: str, move=None):
    """The verification of ``trajectory``, and the simulated times [s] at which each settling ended (came to rest
    or gave up), with what it returned; ``move(simulation)`` changes the world first."""
    with SensedEnvironment(setup, width=160, height=120) as sensed:
        simulation = sensed.simulation
        if perception == "truth":
            sensed._sensor = TruthSensor(sensed)
        elif perception == "holding":
            sensed._sensor = HoldingSensor(sensed._sensor)
        if move is not None:
            move(simulation)
        settlings = []
        settle = simulation.settle

        def timed_settle(*args, **kwargs):
            settlings.append((settle(*args, **kwargs), simulation.time))
            return settlings[-1][0]

        simulation.settle = timed_settle  # type: ignore[method-assign]
        return sensed.verify(trajectory), settlings


def expect(perception: str, check) -> None:
    """Run ``check()``: it must pass with the camera, and fail with a mutant."""
    if perception != "camera":
        with pytest.raises(AssertionError):
            check()
    else:
        check()


@pytest.mark.slow
@pytest.mark.parametrize("perception", ["camera", "truth", "holding"])
def test_a_block_let_go_off_the_table_is_not_seen_and_its_outcome_unknown(perception):
    setup = task_setup("block-moving", seed=0)
    up = setup.held_start + [0.0, 0.0, 0.05]
    beyond = np.array([0.50, -0.75, up[2]])  # 10 cm past the table's right edge (y = -0.65)
    verification, settlings = verified(
        setup, straight_line(setup, np.array([setup.held_start, up, beyond]), 30), perception
    )
    floor = [
        (c["from_s"], c["to_s"]) for c in verification.physics["contacts"] if set(c["bodies"]) == {"floor", "green"}
    ]
    released = verification.physics["grasps"][-1]["released_s"]

    def check():
        # The simulator has it on the floor, at rest: it landed after the hand let go (it may bounce: each bounce is
        # an interval of its own), it was still on the floor at the end, and settling ended after its last landing,
        # not in the air.
        assert verification.outcome["true_final_green"][2] < -0.98
        assert verification.physics["settled"] is True and floor and floor[0][0] > released
        assert all(end < start for (_, end), (start, _) in zip(floor, floor[1:]))
        assert floor[-1][1] == verification.physics["simulated_s"]
        assert settlings[0][0] and settlings[0][1] > floor[-1][0]
        # The camera lost it on the way out and did not see it at the last look: the outcome is unknown.
        seen = verification.seen
        assert seen.objects["green"][0] and not seen.objects["green"][-1]
        assert 0.3 < seen.fractions()["green"] < 1.0
        assert verification.outcome["green_on_red_error_m"] is None and verification.outcome["final_green"] is None
        assert verification.outcome["perceived_unknown"] == "green not seen at the last look"
        # The red block stayed in view: seen at every sample, and where it is.
        assert seen.fractions()["red"] == 1.0 and seen.features[-1, :3].all()
        assert seen.features.shape == (len(verification.perceived) + 1, len(setup.feature_names))

    expect(perception, check)


@pytest.mark.slow
@pytest.mark.parametrize("perception", ["camera", "truth"])
def test_a_board_moved_back_is_seen_with_nothing_painted(perception):
    setup = task_setup("paint")
    wall = setup.scene.wall
    # Along the second row, pressed 2 cm into the wall where the robot takes it to be: it is 3 cm farther.
    pressed = np.array([setup.held_start[0] + 0.02, setup.held_start[1], wall.z[1]])
    points = np.array([setup.held_start, pressed, pressed + [0.0, 0.12, 0.0], pressed - [0.0, 0.12, 0.0]])
    names = ["board", *(setup.scene.square_name(k) for k in range(len(wall.centres)))]

    def move_back(simulation):
        for name in names:
            simulation.set_position(name, simulation.position(name) + [0.03, 0.0, 0.0])

    verification, _ = verified(setup, straight_line(setup, points, 40), perception, move_back)

    def check():
        assert verification.outcome["predicted_final_painted_percent"] > 0.0  # the plan paints
        assert verification.outcome["true_final_painted_percent"] == 0.0  # the world does not
        # Seen at the last look, the whole wall found where it is, and nothing painted on it.
        assert verification.outcome["perceived_unknown"] is None and verification.seen.objects["wall"][-1]
        assert verification.outcome["final_painted_percent"] == 0.0
        # While the arm swept in front of it, it hid squares: those samples are not measurements.
        assert 0.0 < verification.seen.fractions()["wall"] < 1.0

    expect(perception, check)
