"""The world disagrees with the prediction, and the verification says so: grasps that fail, a hand that meets the
table, a motion too fast for the motors, a block let go in the air.

Every test here is marked ``physics``: ``pytest --runslow --teleport -m physics`` runs it against the teleport
mutant (tests/mutants/teleport.py), where it must fail.
"""

from __future__ import annotations

import numpy as np
import pybullet
import pytest
from motions import handed, straight_line

from robots.kinematic import task_setup
from robots.sensed import SensedEnvironment
from robots.simulation import Simulation

pytestmark = [pytest.mark.slow, pytest.mark.physics]


def test_a_grasp_closed_beside_the_block_holds_nothing():
    setup = task_setup("block-moving", seed=0)
    with Simulation(setup.humanoid, renderer="tiny", acting=True) as simulation:
        setup.scene.build(simulation)
        simulation.set_arm(setup.arm_start)
        beside = setup.held_start + [0.0, -0.12, 0.0]
        grasp = handed(simulation, "green", beside)
        assert not grasp.held and grasp.limit_n == 0.0 and simulation.held is None
        simulation.step(120)
        # Nothing held it: it fell from where the person let go, to the table.
        assert simulation.position("green")[2] < beside[2] - 0.02


def test_a_block_of_twenty_times_the_mass_slips_out_of_the_grasp_and_the_report_says_when():
    setup = task_setup("block-moving", seed=0)
    up = setup.held_start + [0.0, -0.02, 0.06]
    trajectory = straight_line(setup, np.array([setup.held_start, up]), 20)
    with SensedEnvironment(setup, width=160, height=120) as sensed:
        simulation = sensed.simulation
        green = simulation.bodies["green"]
        mass = pybullet.getDynamicsInfo(green, -1, physicsClientId=simulation.client)[0]
        pybullet.changeDynamics(green, -1, mass=20.0 * mass, physicsClientId=simulation.client)
        verification = sensed.verify(trajectory)
    (grasp,) = verification.physics["grasps"]
    assert grasp["held"] and grasp["slipped_s"] is not None and grasp["dropped_s"] is not None
    # It went soon after the person let go, long before the motion ended; the hold had pulled its limit.
    assert 0.0 <= grasp["slipped_s"] <= grasp["dropped_s"] < 0.5
    assert grasp["max_load_n"] >= 0.95 * grasp["limit_n"] > 0.0
    # The prediction has it carried up; the world has it on the table, below.
    assert verification.predicted[-1, 5] - verification.truth[-1, 5] > 0.05


def test_a_hand_driven_into_the_table_lags_its_plan_and_touches_the_table():
    setup = task_setup("block-moving", seed=0)
    into = setup.held_start.copy()
    into[2] = setup.scene.table_top - 0.06  # the grasp point 6 cm below the table's top
    trajectory = straight_line(setup, np.array([setup.held_start, into]), 25)
    with SensedEnvironment(setup, width=160, height=120) as sensed:
        verification = sensed.verify(trajectory)
    physics = verification.physics
    assert physics["tracking_error_phases"]["motion"]["rad"] > 0.05
    assert 0.0 < physics["tracking_error_phases"]["motion"]["at_s"] <= 25 * 0.04 + 1e-6
    table = [
        contact for contact in physics["contacts"] if "table" in contact["bodies"] and "red" not in contact["bodies"]
    ]
    assert table and max(contact["max_normal_n"] for contact in table) > 1.0


def test_a_block_let_go_in_the_air_falls_where_the_motion_left_it_hanging():
    setup = task_setup("block-moving", seed=0)
    high = setup.held_start + [0.0, -0.03, 0.08]  # 11 cm above the table, away from the red block
    trajectory = straight_line(setup, np.array([setup.held_start, high]), 20)
    with SensedEnvironment(setup, width=160, height=120) as sensed:
        verification = sensed.verify(trajectory)
    rest = setup.scene.rest_height
    # The planned motion ends with it in the air; the world lets it fall to the table.
    assert verification.predicted[-1, 5] > rest + 0.09
    assert abs(verification.outcome["true_final_green"][2] - rest) < 0.005
    assert verification.physics["settled"] and verification.physics["grasps"][0]["released_s"] > 0.7
    landed = [c for c in verification.physics["contacts"] if set(c["bodies"]) == {"green", "table"}]
    assert landed and landed[0]["from_s"] > verification.physics["grasps"][0]["released_s"] + 0.1


def test_a_motion_too_fast_for_the_motors_lags_its_plan():
    setup = task_setup("block-moving", seed=0)
    # Back and forth across 8 cm every 80 ms: the commands turn each joint as fast as its limit allows, then
    # straight back; the motors, carrying the arm, cannot reverse that quickly.
    away = setup.held_start + [0.0, -0.04, 0.04]
    points = np.array([setup.held_start, away] * 4 + [setup.held_start])
    trajectory = straight_line(setup, points, 17)
    with SensedEnvironment(setup, width=160, height=120) as sensed:
        verification = sensed.verify(trajectory)
    assert verification.physics["tracking_error_phases"]["motion"]["rad"] > 0.02
