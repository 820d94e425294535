"""A world you can vary: ``[world]`` as each task declares it, ``[world.randomize]`` drawn per seed, and one scene
for teaching, the kinematic prediction and the physical verification."""

from __future__ import annotations

import numpy as np
import pytest
import tomllib

from cgda.errors import InputError
from cgda.runner.config import check, config_text, load_config
from cgda.runner.steps import Cell
from cgda.runner.sweep import load_sweep
from cgda.runner.world import cell_world, drawn_world, world_report
from robots.tasks.block_moving.scene import BlockScene
from robots.tasks.block_moving.world import BlockWorld, world_scene
from robots.world import task_world

RANGES = {"masses.green": [0.05, 0.3], "friction": [0.4, 1.0]}


def block_config(tmp_path, text: str) -> dict:
    path = tmp_path / "experiment.toml"
    path.write_text('[teach]\ntask = "block-moving"\n' + text, encoding="utf-8")
    return load_config(path)


def test_draws_follow_the_seed_alone_and_stay_in_their_ranges():
    defaults = BlockWorld().model_dump()
    worlds = [drawn_world(defaults, RANGES, seed) for seed in range(20)]
    assert worlds[3] == drawn_world(defaults, RANGES, 3)
    greens = np.array([w["masses"]["green"] for w in worlds])
    frictions = np.array([w["friction"] for w in worlds])
    assert np.all((0.05 <= greens) & (greens <= 0.3)) and np.all((0.4 <= frictions) & (frictions <= 1.0))
    assert len(set(greens)) == 20 and np.std(frictions) > 0.1  # drawn, not one value
    assert all(w["masses"]["red"] == 0.1 and w["table_top"] == -0.12 for w in worlds)  # not randomized: as set


def test_a_default_world_is_no_world_and_a_randomized_one_is_reported(tmp_path):
    plain = Cell(block_config(tmp_path, ""))
    assert cell_world(plain.config) is None
    assert world_report(plain.config) == {"values": BlockWorld().model_dump(), "randomized": {}}
    text = "[world]\nfriction = 0.6\n[world.randomize]\nmasses.green = [0.05, 0.3]\nfriction = [0.4, 1.0]\n"
    randomized = Cell(block_config(tmp_path, text))
    values = cell_world(randomized.config)
    assert values is not None and values != BlockWorld().model_dump()
    assert randomized.config.world.randomize == RANGES
    assert world_report(randomized.config) == {"values": values, "randomized": RANGES}


def test_the_saved_configuration_reads_back_the_same_world(tmp_path):
    config = block_config(tmp_path, "[world]\nmasses = {green = 0.2}\n[world.randomize]\nfriction = [0.4, 1.0]\n")
    assert config["world"]["masses"] == {"red": 0.1, "green": 0.2}
    again = check(tomllib.loads(config_text(config)), "saved")
    assert again == config


@pytest.mark.parametrize(
    ("text", "said"),
    [
        ("[world]\nmasses = {blue = 0.2}\n", "[world] unknown key 'masses.blue' (valid: masses.red, masses.green)"),
        (
            "[world]\nfriction = -0.5\n",
            "[world] friction: -0.5 is too small (valid: a friction coefficient from 0 to 2)",
        ),
        ("[world]\nmasses = 0.1\n", "[world] masses: 0.1 is not a table"),
        ("[world]\ntable_top = 0.2\n", "[world] table_top: 0.2 is too large (valid: a height from -0.17 to -0.07 [m])"),
        ("[world.randomize]\nmasses.green = [0.3, 0.1]\n", "[world.randomize] masses.green: [0.3, 0.1] is not a range"),
        ("[perturb]\nsquares = 3\n", "[perturb] unknown key 'squares' (valid: enabled, at, displacement, direction)"),
        ("[perturb]\ndisplacement = 0\n", "[perturb] displacement: 0 is too small (valid: a finite number > 0 [m])"),
    ],
)
def test_a_bad_world_or_perturbation_is_one_line_naming_the_key(tmp_path, text, said):
    with pytest.raises(InputError) as error:
        block_config(tmp_path, text)
    message = str(error.value).split(": ", 1)[1]
    assert message.startswith(said) and "\n" not in message


def test_a_sweep_grid_takes_the_tasks_keys_and_checks_them(tmp_path):
    (tmp_path / "base.toml").write_text('[teach]\ntask = "block-moving"\n', encoding="utf-8")
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        'base = "base.toml"\n[sweep]\nseeds = [0, 1]\n[sweep.grid]\n"world.masses.green" = [0.1, 0.4]\n'
        '"perturb.displacement" = [0.03]\n',
        encoding="utf-8",
    )
    cells = load_sweep(sweep).cells()
    assert [cell.config.world.task_values()["masses"]["green"] for _, _, cell in cells] == [0.1, 0.1, 0.4, 0.4]
    assert {cell.config.perturb.task_values()["displacement"] for _, _, cell in cells} == {0.03}
    sweep.write_text(
        'base = "base.toml"\n[sweep]\nseeds = [0]\n[sweep.grid]\n"world.masses.green" = [-1.0]\n', encoding="utf-8"
    )
    with pytest.raises(InputError, match=r'"world.masses.green": -1.0: \[world\] masses.green: -1.0 is too small'):
        load_sweep(sweep)


def test_the_block_scene_of_the_default_world_is_todays_and_moves_with_the_table():
    assert world_scene(BlockWorld().model_dump()) == BlockScene()
    raised = world_scene({**BlockWorld().model_dump(), "table_top": -0.1, "block_size": 0.04})
    assert raised.table_top == -0.1 and raised.rest_height == pytest.approx(-0.08)
    assert raised.workspace[0][2] == -0.1 and raised.workspace[1][2] == pytest.approx(0.12)


def test_the_prediction_and_the_physical_scene_are_one_scene():
    task = task_world("block-moving")
    world = {**BlockWorld().model_dump(), "table_top": -0.1, "masses": {"red": 0.3, "green": 0.2}}
    kinematic, sensed = task.environments(seed=0, width=64, height=48, world=world)
    assert kinematic.setup is sensed.setup and kinematic.setup.scene.table_top == -0.1
    assert kinematic.setup.scene.green_mass == 0.2 and kinematic.setup.world == world
    # The held block starts 3 cm above the raised table; carried down to 1 cm above the default table's resting
    # height (below the raised table's), it is free in the default world's prediction, stopped in the raised one's.
    assert kinematic.setup.held_start[2] == pytest.approx(-0.1 + 0.025 + 0.03)
    low = np.r_[kinematic.setup.held_start[:2], -0.085][None]
    free = task.kinematic_features(task.scene(), low)[0, 5]
    stopped = task.kinematic_features(kinematic.setup.scene, low)[0, 5]
    assert free == pytest.approx(-0.085) and stopped != pytest.approx(-0.085)
    outcome = task.world_outcome(*[np.r_[0.5, -0.2, -0.075, 0.5, -0.2, -0.025, np.zeros(7)]] * 3, world)
    assert outcome["green_on_red_error_m"] == pytest.approx(0.0)


def test_the_paint_board_moves_where_its_world_says_and_the_default_is_todays():
    paint = task_world("paint")
    schema = paint.world_schema
    assert schema is not None
    defaults = schema().model_dump()
    assert paint.world_scene(defaults) == paint.scene()
    moved = paint.world_scene({**defaults, "board_distance": defaults["board_distance"] + 0.03, "friction": 0.5})
    assert moved.wall.x == pytest.approx(paint.scene().wall.x + 0.03) and moved.brush_friction == 0.5
    np.testing.assert_allclose(moved.wall.centres[:, 1:], paint.scene().wall.centres[:, 1:])
