"""The wrist's force/torque sensor and the hand's pose from the encoders, against the simulator itself."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from robots.humanoid import Humanoid
from robots.simulation import GRAVITY, Simulation, pybullet
from robots.wrist import WristSensor, axis_angle, encoder_pose, encoder_pose_features, pose_features, reach_pointing

POSTURE = {"torso_2_joint": 0.3, "head_1_joint": 0.785, "head_2_joint": -0.3}
PAD_TOP = -0.08  # [m]
RADIUS = 0.035  # [m] the tool's head (a ball, 1.2 kg; a rubber grip, friction 2, holds it)
HANDLE = (0.11, 0.024, 0.016)  # [m] its handle, up from the head's centre through the closed fingers
REACH = 0.095  # [m] the head's centre beyond the grasp point: the closed fingertips stay 0.8 cm above the head


def test_axis_angle_round_trip_and_continuity():
    rotations = Rotation.from_rotvec([[0.0, 0.0, 3.1], [0.0, 0.0, 3.2], [0.3, -0.2, 0.5]]).as_matrix()
    out = axis_angle(rotations)
    np.testing.assert_allclose(out[0], [0.0, 0.0, 1.0, np.degrees(3.1)], atol=1e-9)
    # Past 180 degrees about +z the axis stays +z and the angle goes on, where scipy's rotation vector flips.
    np.testing.assert_allclose(out[1], [0.0, 0.0, 1.0, np.degrees(3.2)], atol=1e-9)
    back = Rotation.from_rotvec(out[:, :3] * np.radians(out[:, 3:])).as_matrix()
    np.testing.assert_allclose(back, rotations, atol=1e-9)


def _world(simulation):
    """A soft pad on a table, the tool held by its handle over it (the gripper pointing down, the tool handed over
    turned as the hand is), the sensor tared in the air."""
    pad = simulation.add_box("pad", (0.2, 0.2, 0.02), (0.5, -0.22, PAD_TOP - 0.02), (0.6, 0.5, 0.4, 1.0))
    # The ball touches it at one point: as stiff there as the iron task's board is over a soleplate's four.
    pybullet.changeDynamics(pad, -1, contactStiffness=1000.0, contactDamping=80.0, physicsClientId=simulation.client)
    simulation.add_tool("tool", RADIUS, HANDLE, (0.5, -0.22, 0.3), (0.3, 0.3, 0.3, 1.0), mass=1.2, grip_friction=2.0)
    humanoid = simulation.humanoid
    arm = reach_pointing(
        humanoid, np.array([0.5, -0.22, PAD_TOP + RADIUS + 0.03]), humanoid.arm_reference, np.arange(7)
    )
    simulation.set_arm(arm)
    simulation.set_pose("tool", simulation.hand_pose())
    simulation.carry("tool", simulation.hand_pose()[:3, 3])
    assert simulation.hold("tool").held
    simulation.put_down("tool")
    sensor = WristSensor(simulation)
    sensor.tare()
    return sensor, arm, pad


def _press(simulation, sensor, arm, depth, seconds=0.6):
    humanoid = simulation.humanoid
    target = reach_pointing(humanoid, np.array([0.5, -0.22, PAD_TOP + RADIUS - depth]), arm, np.arange(7))
    simulation.command_arm(target)
    for _ in range(int(seconds * 240)):
        simulation.step()
        sensor.update()
    return sensor.wrench()


@pytest.mark.slow
@pytest.mark.physics
def test_wrist_sensor_reads_the_press_and_zero_in_the_air():
    with Simulation(Humanoid("talos", posture=POSTURE, reach=REACH), renderer="tiny", acting=True) as simulation:
        sensor, arm, pad = _world(simulation)
        in_air = _press(simulation, sensor, arm, -0.03)
        light = _press(simulation, sensor, arm, 0.005)
        normal = sum(c[9] for c in pybullet.getContactPoints(bodyA=simulation.bodies["tool"], bodyB=pad))
        hard = _press(simulation, sensor, arm, 0.015)
    # Tared holding the 1.2 kg tool: its bias is the weight of what hangs below the sensor (the tool's 11.8 N and
    # the hand's own, 25.5 N in all on Talos), and in the air it reads about nothing from then on.
    assert 1.2 * GRAVITY < np.linalg.norm(sensor.bias[:3]) < 3.0 * 1.2 * GRAVITY
    assert np.linalg.norm(in_air[:3]) < 0.3
    assert np.abs(in_air[3:]).max() < 0.05
    # The gripper points down, the sensor's z up: pressing reads +Fz, harder more.
    assert light[2] > 2.0
    assert hard[2] > light[2] + 5.0
    # What the sensor reads is what the pad pushes back with (the contacts' normal forces).
    assert abs(light[2] - normal) < 0.1 * normal
    # The pad touched the tool alone; the tool touched the pad and the fingers.
    assert {pair for pair in simulation.contacts if "pad" in pair} == {("pad", "tool")}
    assert all("tool" in pair for pair in simulation.contacts)


@pytest.mark.slow
def test_hand_pose_from_encoders_matches_the_link_state():
    with Simulation(Humanoid("talos", posture=POSTURE, reach=REACH), renderer="tiny", acting=True) as simulation:
        sensor, arm, _ = _world(simulation)
        _press(simulation, sensor, arm, 0.01, seconds=0.2)
        from_encoders = encoder_pose(simulation.humanoid, simulation.arm())
        # Pressed on the pad: PyBullet's link state and its joint states agree to a few micrometres.
        np.testing.assert_allclose(from_encoders, simulation.hand_pose(), atol=2e-5)
        np.testing.assert_allclose(encoder_pose_features(simulation), pose_features(simulation.hand_pose()), atol=2e-3)
