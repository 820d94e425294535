"""Recorded demonstrations put into the executing robot's frames (`[demonstrations] frames`), and the search's
feature scales (`[execute] feature_scales`).

Checked against independent references: signs and swaps against the recorded columns themselves, positions
against their own differences, re-based rotations against rotation matrices composed by hand (numpy, not the
module's scipy path), and the lab's iron recordings against what a pressing force must read on the simulated
sensor (positive Fz where the JR3's reads its largest negative values).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cgda import datasets
from cgda.demonstrations import Demonstration, DemonstrationSet
from cgda.errors import SettingsError
from cgda.runner.config import load_config
from cgda.runner.frames import frames_problem, in_frames
from cgda.runner.steps.execute import Scaled, ScaledOnline, feature_weights
from cgda.runner.steps.teach import recorded_key, recorded_set

NAMES = ("Fx", "Fy", "Fz", "X", "Y", "Z", "ax", "ay", "az", "angle")


def _matrix(axis, degrees):
    """Rodrigues' formula, by hand: the rotation (3, 3) of ``degrees`` about the unit ``axis``."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    a = np.radians(degrees)
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k


def _recording(n=20, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 4.0, n)
    forces = rng.normal(size=(n, 3)) * 5
    positions = 0.3 + np.cumsum(rng.normal(size=(n, 3)) * 0.01, axis=0)
    rotvecs = np.array([0.4, 0.8, -0.2]) + np.cumsum(rng.normal(size=(n, 3)) * 0.02, axis=0)
    angles = np.linalg.norm(rotvecs, axis=1)
    orientation = np.column_stack([rotvecs / angles[:, None], np.degrees(angles)])
    values = np.column_stack([forces, positions, orientation])
    return DemonstrationSet((Demonstration("d1", t, values, NAMES),))


START = {"Fx": 0.0, "Fy": 0.0, "Fz": 0.0, "X": 0.5, "Y": -0.22, "Z": -0.015, "ax": 0.0, "ay": 0.0, "az": 1.0}
START["angle"] = 331.9


def test_axes_are_signed_copies_of_the_recorded_columns_read_before_any_is_changed():
    recorded = _recording()
    mapped = in_frames(recorded, {"axes": {"Fx": "Fy", "Fy": "-Fx", "Fz": "-Fz"}}, {})
    before, after = recorded[0].values, mapped[0].values
    assert np.array_equal(after[:, 0], before[:, 1]) and np.array_equal(after[:, 1], -before[:, 0])
    assert np.array_equal(after[:, 2], -before[:, 2]) and np.array_equal(after[:, 3:], before[:, 3:])
    assert mapped.metadata["frames"]["axes"]["Fz"] == "-Fz"


def test_rebased_features_start_at_the_tasks_start_and_keep_their_differences():
    recorded = _recording()
    mapped = in_frames(recorded, {"rebase": ["Fz", "X", "Y", "Z"]}, START)
    before, after = recorded[0].values, mapped[0].values
    assert np.allclose(after[0, 2:6], [0.0, 0.5, -0.22, -0.015])
    assert np.allclose(np.diff(after[:, 2:6], axis=0), np.diff(before[:, 2:6], axis=0), atol=1e-12)
    assert np.array_equal(after[:, :2], before[:, :2])


def test_a_rebased_rotation_turns_from_the_tasks_start_as_the_recorded_hand_turned():
    recorded = _recording()
    mapped = in_frames(recorded, {"rebase_rotation": ["ax", "ay", "az", "angle"]}, START)
    before, after = recorded[0].values, mapped[0].values
    assert np.allclose(after[0, 6:], [0.0, 0.0, 1.0, 331.9], atol=1e-9)
    start = _matrix(before[0, 6:9], before[0, 9])
    for row_before, row_after in zip(before, after):
        turn = _matrix(row_before[6:9], row_before[9]) @ start.T  # the recorded hand's turn, in the base frame
        assert np.allclose(_matrix(row_after[6:9], row_after[9]), turn @ _matrix([0, 0, 1], 331.9), atol=1e-9)
        assert row_after[8] > 0 and 0 <= row_after[9] < 360  # the axis on the start's side: no jump to -z
    assert np.allclose(np.linalg.norm(after[:, 6:9], axis=1), 1.0)


@pytest.mark.parametrize(
    ("frames", "fragment"),
    [
        ({"axes": {"Fw": "Fz"}}, "frames.axes: Fw = 'Fz': 'Fw' is not a recorded feature (recorded: Fx, Fy"),
        ({"axes": {"Fz": "-Fw"}}, "frames.axes: Fz = '-Fw': 'Fw' is not a recorded feature"),
        ({"rebase": ["W"]}, "frames.rebase: 'W' is not a recorded feature"),
        ({"rebase_rotation": ["ax", "ay", "az"]}, "an axis-angle is 4"),
        ({"rebase": ["ax"], "rebase_rotation": ["ax", "ay", "az", "angle"]}, "both in rebase and in rebase_rotation"),
    ],
)
def test_frames_that_name_what_is_not_recorded_are_refused(frames, fragment):
    assert fragment in frames_problem(frames, NAMES)
    with pytest.raises(SettingsError, match="frames"):
        in_frames(_recording(), frames, START)


def test_a_rebase_onto_a_task_that_gives_no_start_is_refused():
    with pytest.raises(SettingsError, match="the task gives no start value of X to re-base on"):
        in_frames(_recording(), {"rebase": ["X"]}, {})


class OnesModel:
    """A model of one joint whose two features a and b are 1 wherever the arm goes."""

    feature_names = ("a", "b")
    joint_lower, joint_upper, start = np.zeros(1), np.ones(1), np.zeros(1)

    def rollout(self, trajectories):
        return np.ones(trajectories.shape[:2] + (2,))


def test_feature_scales_weigh_the_search_and_nothing_else():
    weights = feature_weights({"b": 0.01, "c": 5.0}, OnesModel.feature_names)
    assert np.array_equal(weights, [1.0, 100.0])
    scaled = Scaled(OnesModel(), weights)
    assert np.array_equal(scaled.rollout(np.zeros((2, 3, 1)))[1, 2], [1.0, 100.0])
    assert scaled.start is OnesModel.start and scaled.feature_names == ("a", "b")


def test_feature_scales_weigh_what_oet_senses_and_predicts_and_its_goal():
    class World:
        feature_names = ("a", "b")
        joint_lower, joint_upper = np.zeros(1), np.ones(1)
        state = None

        def joint_positions(self):
            return np.array([0.5])

        def perceive(self):
            return np.array([2.0, 3.0])

        def drive(self, segment):
            return np.tile([2.0, 3.0], (len(segment), 1))

        def model(self):
            return OnesModel()

        def rebased_goal(self, goal, names):  # the world's own re-basing: b moved up by 1 (its own unit)
            return goal + [0.0, 1.0] if list(names) == ["a", "b"] else goal

        def save_state(self):
            return "saved"

        def restore_state(self, state):
            self.state = state

    world = World()
    scaled = ScaledOnline(world, np.array([1.0, 100.0]))
    assert np.array_equal(scaled.perceive(), [2.0, 300.0])
    assert np.array_equal(scaled.drive(np.zeros((3, 1)))[2], [2.0, 300.0])
    assert np.array_equal(scaled.model().rollout(np.zeros((1, 2, 1)))[0, 1], [1.0, 100.0])
    # The goal goes in weighted, is re-based in its own units and comes out weighted: b up by 100.
    assert np.array_equal(scaled.rebased_goal(np.array([[1.0, 200.0]]), ("a", "b")), [[1.0, 300.0]])
    assert not hasattr(scaled, "seen") and scaled.joint_positions()[0] == 0.5
    scaled.restore_state(scaled.save_state())
    assert world.state == "saved"


def _write(tmp_path, demonstrations, execute=""):
    config = tmp_path / "frames.toml"
    config.write_text(
        '[demonstrations]\nfrom = ["dataset:icra2018/iron/jr3", "dataset:icra2018/iron/teo/rightArm"]\n'
        f'{demonstrations}\n[teach]\ntask = "paint"\n[execute]\n{execute}\n'
    )
    return config


@pytest.mark.parametrize(
    ("demonstrations", "execute", "fragment"),
    [
        ('frames = {axes = {Fz = "-"}}', "", "'-' is no feature name"),
        ('frames = {axes = {Fz = "-Fw"}}', "", "[demonstrations] frames.axes: Fz = '-Fw': 'Fw' is not a recorded"),
        ("frames = {rebase = ['Q']}", "", "frames.rebase: 'Q' is not a recorded feature"),
        ("", "feature_scales = {X = 0.01}", "[execute] feature_scales: 'X' is not a feature of task 'paint'"),
        ("", "feature_scales = {painted = 0.0}", "0.0 is not > 0"),
    ],
)
def test_bad_frames_and_scales_are_refused_when_the_file_is_read(tmp_path, demonstrations, execute, fragment):
    from cgda.errors import InputError

    with pytest.raises(InputError) as error:
        load_config(_write(tmp_path, demonstrations, execute))
    assert fragment in str(error.value) and "\n" not in str(error.value)


def test_the_labs_iron_in_talos_frames_presses_with_a_positive_fz_from_the_tasks_start(tmp_path):
    """The experiment's own mapping on the lab's recordings: every demonstration starts at the start given, the
    JR3's largest readings at contact (negative: the soleplate pushes the tool back into the sensor) read as a
    press (positive Fz, as the simulated sensor's z points up), the key follows the start."""
    settings = load_config(datasets.experiment_file(Path("iron_from_lab")))["demonstrations"]
    start = {name: 0.0 for name in ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")} | START | {"axis_z": 1.0}
    start |= {"axis_x": 0.0, "axis_y": 0.0}
    taught = recorded_set(settings, start).demonstrations
    raw = recorded_set({**settings, "frames": None}).demonstrations
    for mapped, recorded in zip(taught, raw):
        names = mapped.feature_names
        assert np.allclose(mapped.values[0, : names.index("Z") + 1], [0.0] * 6 + [0.5, -0.22, -0.015])
        fz, raw_fz = mapped.values[:, names.index("Fz")], recorded.values[:, names.index("Fz")]
        assert np.argmax(fz) == np.argmin(raw_fz) and fz.max() > 40.0
    moved = {**start, "X": 0.6}
    assert recorded_key(settings, start) != recorded_key(settings, moved)


def test_oet_takes_feature_scales(tmp_path):
    config = load_config(_write(tmp_path, "", 'strategy = "oet"\nfeature_scales = {painted = 2.0}'))
    assert config["execute"]["feature_scales"] == {"painted": 2.0}
