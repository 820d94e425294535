"""The ironing task: its contact model against the simulator, its kinesthetic demonstrations, its prediction."""

import dataclasses
import json

import numpy as np
import pytest

from cgda.cli import main
from cgda.errors import InputError, SettingsError
from cgda.runner.config import load_config
from cgda.tasks import Ranking, get_task
from robots.humanoid import Humanoid
from robots.kinematic import reach
from robots.simulation import GRAVITY, Simulation
from robots.tasks.iron.prediction import ContactModel, hand_over, identify, predicted_features
from robots.tasks.iron.scene import BOARD_DAMPING, BOARD_STIFFNESS, IRON_MASS, IronScene
from robots.tasks.iron.world import IronWorld, world_scene


def _model(stiffness=1000.0, friction=0.3, damping=0.0) -> ContactModel:
    return ContactModel(stiffness, friction, 0.0, (), np.zeros(6), np.eye(4), np.eye(4), damping)


def _level_poses(points):
    poses = np.tile(np.eye(4), (len(points), 1, 1))
    poses[:, :3, 3] = points
    return poses


def test_the_iron_task_is_registered_with_force_kinesthetic_and_vision_features():
    task = get_task("iron")
    assert task.feature_names[:6] == ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
    assert task.feature_names[-1] == "ironed" and len(task.feature_names) == 14
    assert task.units["Fz"] == "N" and task.units["X"] == "m" and task.units["ironed"] == "%"
    assert set(task.irrelevant_features) < set(task.feature_names)


def test_the_iron_declares_its_board_rise_its_world_and_ranks_by_the_force(tmp_path):
    task = get_task("iron")
    assert task.ranking == Ranking("force_error_n", "lower") and "ironed_percent" in task.outcome_keys
    config = load_config("experiments/iron_perturbed.toml")
    assert config["perturb"]["board_rise"] == 0.02
    path = tmp_path / "experiment.toml"
    for text, said in (
        ("displacement = 0.02", "[perturb] unknown key 'displacement' (valid: enabled, at, board_rise)"),
        ("board_rise = 0.1", "[perturb] board_rise: 0.1 is too large (valid: a height from -0.04 to 0.04 [m]"),
    ):
        path.write_text(f'[teach]\ntask = "iron"\n[perturb]\n{text}\n', encoding="utf-8")
        with pytest.raises(InputError) as error:
            load_config(path)
        assert str(error.value).split(": ", 1)[1].startswith(said)
    assert task.world_scene(IronWorld().model_dump()) == IronScene() == task.world_scene(None)
    heavy = world_scene({"iron_mass": 1.3, "friction": 0.5})
    assert (heavy.iron_mass, heavy.board_friction, IronScene().iron_mass) == (1.3, 0.5, IRON_MASS)
    with pytest.raises(ValueError, match="iron_mass"):
        world_scene({"iron_mass": 2.0})
    # The prediction's weight is the world's iron's: held off the board, turned 30 degrees from the tared start,
    # the sensor reads the weight's change, which scales with the mass.
    turn = np.radians(30.0)
    hover = _level_poses([IronScene().hover] * 2)
    hover[1, 1:3, 1:3] = [[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]]
    change = [predicted_features(scene, hover, _model())[1, :3] for scene in (IronScene(), heavy)]
    assert np.linalg.norm(change[0]) > 1.0
    np.testing.assert_allclose(change[1], change[0] * 1.3 / IRON_MASS, atol=1e-9)


def test_the_contact_model_presses_by_depth_and_irons_what_the_soleplate_covers():
    scene = IronScene()
    centre = np.array([*scene.board_centre, scene.board_top + scene.iron_half[2]])
    # Held still 1 cm into the cover, then 2 cm: K x depth, straight up; a sensor frame = the world's.
    points = np.array([centre - [0.0, 0.0, 0.01]] * 3 + [centre - [0.0, 0.0, 0.02]] * 3)
    features = predicted_features(scene, _level_poses(points), _model())
    np.testing.assert_allclose(features[:3, 2], 10.0, atol=1e-9)
    np.testing.assert_allclose(features[3:, 2], 20.0, atol=1e-9)
    np.testing.assert_allclose(features[:, [0, 1]], 0.0, atol=1e-9)
    # The soleplate (16 x 9 cm) over the centre covers the middle two columns of cells (of four along y).
    assert features[-1, -1] == pytest.approx(50.0)
    # Stroking along +y, pressed: friction pushes the iron back (-y), mu x the normal force, and the sweep irons
    # the whole cloth; in the air nothing is ironed.
    y = np.linspace(-0.06, 0.06, 31)
    stroke = centre + np.c_[np.zeros_like(y), y, np.full_like(y, -0.015)]
    pressed = predicted_features(scene, _level_poses(stroke), _model())
    assert pressed[15, 1] == pytest.approx(-0.3 * 15.0, rel=1e-6)
    assert pressed[-1, -1] == 100.0
    air = predicted_features(scene, _level_poses(stroke + [0.0, 0.0, 0.03]), _model())
    assert np.all(air[:, :6] == 0.0) and air[-1, -1] == 0.0


def test_a_tilted_iron_irons_only_under_the_corners_in_the_cover_as_the_simulators_contacts_make_it():
    from scipy.spatial.transform import Rotation

    from robots.tasks.iron.prediction import soleplate_corners

    scene = IronScene()
    hx, hy, _ = scene.iron_half
    # Over the cloth's centre, turned about the diagonal through corners 1 and 3 so that corner 0 comes up 1.5 cm and
    # corner 2 goes down as much; corners 1 and 3 1 cm into the cover.
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_rotvec(
        np.arcsin(0.015 * np.hypot(hx, hy) / (2 * hx * hy)) * np.array([-hx, hy, 0.0]) / np.hypot(hx, hy)
    ).as_matrix()
    pose[:3, 3] = [*scene.board_centre, 0.0]
    corners = soleplate_corners(scene, pose)
    pose[2, 3] = scene.board_top - 0.01 - 0.5 * (corners[1, 2] + corners[3, 2])
    depth = scene.board_top - soleplate_corners(scene, pose)[:, 2]
    np.testing.assert_allclose(depth, [-0.005, 0.01, 0.025, 0.01], atol=1e-9)
    features = predicted_features(scene, np.stack([pose] * 3), _model())
    assert features[-1, 2] == pytest.approx(11.25, rel=0.03)  # the mean depth x K, read by the tilted sensor
    # Three corners in the cover make a triangle of contacts: of the six cells under the soleplate (level: 50 %),
    # the two whose centres are 1 cm inside the diagonal between corners 1 and 3, towards corner 2.
    assert features[-1, -1] == pytest.approx(100.0 * 2 / 12)


def _press_motion(setup, depth, steps=40):
    """Evolved-joint trajectory (steps, J): from the start down to ``depth`` [m] into the cover, then held."""
    target = setup.held_start - [0.0, 0.0, 0.03 + depth]
    down = reach(setup.humanoid, target, setup.arm_start, setup.evolved)[setup.evolved]
    s = np.clip(np.linspace(0.0, 1.6, steps), 0.0, 1.0)[:, None]
    return setup.start + (down - setup.start) * (s**3 * (10.0 - 15.0 * s + 6.0 * s * s))


@pytest.mark.slow
@pytest.mark.physics
def test_the_contact_model_is_identified_from_the_simulator_and_predicts_its_force():
    task = get_task("iron")
    kinematic, sensed = task.environments(seed=0, width=64, height=48)
    model = kinematic.setup.scene.derived["contact"]
    # The board's cover as built (four contact points of a box pressed flat), measured through the arm and grip.
    assert model.stiffness == pytest.approx(4.0 * BOARD_STIFFNESS, rel=0.05)
    assert model.damping == pytest.approx(4.0 * BOARD_DAMPING, rel=0.1)  # from the presses' transients
    assert 0.2 < model.friction < 0.4
    motion = _press_motion(kinematic.setup, 0.015)
    predicted = kinematic.rollout(motion[None])[0]
    with sensed:
        verification = sensed.verify(motion)
    fz = list(task.feature_names).index("Fz")
    # Held at the depth: predicted, simulated (the contacts) and sensed (the wrist) agree within a newton or two.
    assert predicted[-1, fz] > 10.0
    assert abs(verification.truth[-1, fz] - predicted[-1, fz]) < 2.0
    assert abs(verification.perceived[-1, fz] - verification.truth[-1, fz]) < 2.0
    # The fingers held the iron by its handle throughout, pressed at 15 N: no slip, no drop.
    (grasp,) = verification.physics["grasps"]
    assert grasp["held"] and grasp["slipped_s"] is None and grasp["dropped_s"] is None


@pytest.mark.slow
def test_the_fingers_hold_the_iron_by_its_handle_and_a_heavier_one_slips():
    task, scene = get_task("iron"), IronScene()
    humanoid = Humanoid("talos", posture=scene.posture, reach=task.reach)
    arm = scene.start_pose(humanoid)
    with Simulation(humanoid, renderer="tiny", acting=True) as simulation:
        scene.build(simulation)
        simulation.set_arm(arm)
        grasp = hand_over(simulation, humanoid.hand_positions(arm), task.grip_force)
        taken = simulation.pose("iron")
        for _ in range(240):
            simulation.step()
        # Handed over square to the board (the handle turned as the hand is), held where it was taken.
        np.testing.assert_allclose(taken[:3, :3], np.eye(3), atol=1e-3)
        assert np.linalg.norm(simulation.position("iron") - taken[:3, 3]) < 1e-3
    assert grasp.held and grasp.limit_n > IRON_MASS * GRAVITY and grasp.slipped_s is None
    # The grip's friction holds about 19 N: a 1.4 kg iron pressed and slid with friction 1 slips in the fingers.
    heavy = dataclasses.replace(scene, iron_mass=1.4, board_friction=1.0)
    with pytest.raises(SettingsError, match="does not hold a 1.4 kg iron"):
        identify(humanoid, heavy, arm, task.grip_force)


@pytest.mark.slow
@pytest.mark.physics
def test_a_board_raised_under_the_iron_reads_more_than_the_prediction_expects():
    task = get_task("iron")
    kinematic, sensed = task.environments(seed=0, width=64, height=48)
    motion = _press_motion(kinematic.setup, 0.01)
    predicted = kinematic.rollout(motion[None])[0]
    fz = list(task.feature_names).index("Fz")
    with sensed:
        sensed.reset()
        simulation = sensed.simulation
        board = simulation.bodies["board"]
        simulation.set_position(board, simulation.position(board) + [0.0, 0.0, 0.01])
        for row in motion[1:]:
            sensed.drive(row[None])
        raised = sensed.perceive()[fz]
    assert raised > predicted[-1, fz] + 5.0
    # [perturb] board_rise does the same at the motion's first sample, and says what it did.
    perturbation = {"frame": 1, "seed": 0, "board_rise": 0.01}
    perturbed = task.environments(seed=0, width=64, height=48, perturbation=perturbation)[1]
    with perturbed:
        perturbed.reset()
        for row in motion[1:]:
            perturbed.drive(row[None])
        assert perturbed.perceive()[fz] > predicted[-1, fz] + 5.0
        assert perturbed.perturbed["kind"] == "raise" and perturbed.perturbed["board_rise_m"] == 0.01


@pytest.mark.slow
def test_kinesthetic_demonstrations_iron_the_cloth_pressing_as_a_person_does(tmp_path):
    task = get_task("iron")
    recorded = [task.record_demonstration(k, demos=3, incorrect=2, seed=1, width=160, height=120) for k in range(3)]
    by_kind = {}
    for item in recorded:
        values = item.demonstration.values
        by_kind.setdefault(item.incorrect, []).append((values[:, 2].max(), values[-1, -1], item.truth.values[-1, -1]))
    ((peak, perceived, true),) = by_kind[False]
    assert 10.0 <= peak <= 25.0 and perceived == true == 100.0
    # Wrong: one irons the air (no force, nothing ironed), one half the cloth.
    wrong = sorted(by_kind[True], key=lambda found: found[0])
    assert wrong[0][0] < 2.0 and wrong[0][2] == 0.0
    assert wrong[1][0] > 10.0 and wrong[1][2] == 50.0


def _frames(scene, sole_above, n=11):
    """A run's frames (n, 25) holding the iron level over the cloth's centre, its soleplate ``sole_above`` [m] above
    the cover as built, no force sensed."""
    frames = np.zeros((n, 13 + 12))
    frames[:, 6:13] = [0.5, -0.22, scene.built_top + scene.iron_half[2] + sole_above, 0.0, 0.0, 1.0, 330.0]
    return frames


def test_the_model_is_rebased_on_the_board_where_the_wrist_felt_it():
    task = get_task("iron")
    scene = IronScene()
    scene.derived["contact"] = _model()
    assert task.rebased(scene, np.zeros((3, 13 + 12)), None) is scene  # no sample yet: as built
    assert task.rebased(scene, _frames(scene, 0.03), None) is scene  # in the air over the cover: as built
    # The sensor's sample of frames 6-10 (published at frame 10) presses 10 N (1 cm into the cover) with the
    # soleplate 1 cm above where the cover was built: raised 2 cm.
    frames = _frames(scene, 0.01)
    frames[10, 2] = 10.0
    rebased = task.rebased(scene, frames, None)
    assert rebased.board_shift == pytest.approx(0.02)
    assert rebased.derived is scene.derived
    # A frame holds the last sample, taken over its own frames: one frame on, the same estimate.
    assert task.rebased(scene, np.vstack([frames, frames[-1:]]), None).board_shift == pytest.approx(0.02)
    # The sample is the mean of the sensor's readings over its frames: it pairs with the soleplate's mean depth over
    # them, here 4 mm higher than the last frame's (the arm went down 1.6 cm over the sample's frames).
    frames[-5:, 8] += np.linspace(0.012, -0.004, 5)
    frames[-6, 8] = frames[-5, 8]
    assert task.rebased(scene, frames, None).board_shift == pytest.approx(0.024)
    # Tilted 10 degrees about y, the soleplate presses with its lower end only (two corners of four, each 2 cm
    # deep for the 10 N): the cover is 2 cm above that end, not 1 cm above the soleplate's centre.
    tilt = np.radians(10.0)
    frames[:, 8] = scene.built_top + scene.iron_half[2]
    frames[:, 9:13] = [0.0, 1.0, 0.0, 10.0]
    lower = frames[-1, 8] - scene.iron_half[0] * np.sin(tilt) - scene.iron_half[2] * np.cos(tilt)
    assert task.rebased(scene, frames, None).board_shift == pytest.approx(lower + 0.02 - scene.built_top, abs=1e-6)


def test_the_rebased_board_counts_the_covers_damping_and_comes_down_where_the_iron_does_not_press():
    task = get_task("iron")
    scene = IronScene()
    scene.derived["contact"] = _model(damping=80.0)
    # Going down at 5 cm/s (2 mm a frame) the cover's damping pushes 4 N of the 10 N sensed: the spring's 6 N put
    # the cover 6 mm above the soleplate's mean height over the sample (1 cm above the cover as built, say).
    frames = _frames(scene, 0.01)
    frames[4:, 8] += 0.002 * (8.0 - np.arange(4, 11))  # frames 6-10 from 4 mm above 1 cm to 4 mm below
    frames[10, 2] = 10.0
    assert task.rebased(scene, frames, None).board_shift == pytest.approx(0.016, abs=1e-6)
    # Lowered: the soleplate 1 cm into where the cover was built, and nothing sensed: the cover is at most there.
    lowered = _frames(scene, -0.01, n=16)
    assert task.rebased(scene, lowered, None).board_shift == pytest.approx(-0.01, abs=1e-6)
    # A press measured (frames 1-5, the soleplate 2 cm above the cover as built: raised 3 cm), a sample in the air
    # above it (frames 6-10), then one that presses nothing lower: the estimate comes down from the press's.
    lowered[5, 2] = 10.0
    lowered[:6, 8] += 0.03
    lowered[6:11, 8] += 0.06
    assert task.rebased(scene, lowered[:11], None).board_shift == pytest.approx(0.03, abs=1e-6)
    assert task.rebased(scene, lowered, None).board_shift == pytest.approx(-0.01, abs=1e-6)


def test_a_motions_force_and_path_are_measured_along_the_dtw_path_to_the_goal():
    task = get_task("iron")
    names = task.feature_names
    rng = np.random.default_rng(0)
    run = rng.normal(size=(30, len(names)))
    goal_names = ("Fz", "X", "Y", "Z", "ironed")
    goal = run[:, [names.index(n) for n in goal_names]]
    shifted = run.copy()
    shifted[:, names.index("Fz")] += 3.0
    out = task.motion_outcome(names, goal_names, goal, shifted, run, run)
    assert out["true_force_error_n"] == pytest.approx(0.0, abs=1e-12)
    assert out["pose_error_m"] == pytest.approx(0.0, abs=1e-12)
    assert 0.5 < out["force_error_n"] <= 3.0
    assert out["force_profiles_n"]["goal_features"] == ["Fz"]
    assert out["force_gaps_n"]["simulated_vs_sensed"] == pytest.approx(3.0)


SMALL_RUN = """
[experiment]
name = "iron-small"
seed = 0

[teach]
task = "iron"
demos = 2
incorrect = 0
width = 64
height = 48

[select]
feature_selection = false
alpha = 5.0

[generalize]
method = "lab"
n_intervals = 8

[execute]
strategy = "fte"
n_waypoints = 2
steps_per_segment = 8
population = 6
max_evaluations = 24

[verify]
width = 64
height = 48
"""
FIGURES = (
    "force_error_n",
    "predicted_force_error_n",
    "pose_error_m",
    "ironed_percent",
    "true_ironed_percent",
    "predicted_ironed_percent",
)


@pytest.mark.slow
def test_the_report_and_a_sweeps_results_name_the_force_pose_and_ironed_figures(tmp_path):
    experiment = tmp_path / "iron-small.toml"
    experiment.write_text(SMALL_RUN, encoding="utf-8")
    common = ["--quiet", "--workers", "1", "--cache", str(tmp_path / "cache")]
    assert main(["run", str(experiment), "--out", str(tmp_path / "run"), *common]) == 0
    execution = json.loads((tmp_path / "run" / "report.json").read_text())["execution"]
    assert all(isinstance(execution[key], float) for key in FIGURES)
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        'base = "iron-small.toml"\n\n[sweep]\nseeds = [0]\nverify = "camera"\n\n[sweep.grid]\n"world.friction" = [0.3]\n',
        encoding="utf-8",
    )
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "swept"), *common]) == 0
    (record,) = [json.loads(line) for line in (tmp_path / "swept" / "results.jsonl").read_text().splitlines()]
    assert record["error"] is None
    # The cell is the run (the same settings and seed, through the shared cache): the same figures, as perceived.
    assert {key: record["outcome"]["perceived"][key] for key in FIGURES} == {key: execution[key] for key in FIGURES}
    assert record["score"] == {"key": "force_error_n", "better": "lower", "value": execution["force_error_n"]}
