"""The ironing task's world: a padded ironing board on the table, a cloth of cells on it, and an iron.

A table top at z = -0.16 m (0.86 m above the floor) carries a padded board 8 cm thick (its cover at -0.08 m; thick
enough that a soleplate's corner, the hand tilted by the search's motion, never sinks through to the table) whose
cover gives like an ironing board's: its contacts are soft (:data:`BOARD_STIFFNESS` per contact point, which the
task identifies from the simulator rather than trusting, :mod:`.prediction`). The cloth is a grid of cells drawn
on the board's cover (visual only: the iron presses the board through it); an ironed cell turns blue. The iron is
a dynamic box of a household iron's size and mass, its soleplate its bottom face, with a handle on top for the
robot's fingers to close on (:meth:`IronScene.add_iron`): the handle is turned about the vertical as the hand is
when it holds the iron level over the cloth (:meth:`IronScene.start_pose`), so that the iron is handed over square
to the board with its handle between the fingers. The scene is laid out for Talos's right arm and head camera:
every cell is within the hand's reach and inside the camera's view.

:class:`ArmReadout` is where the robot's own sensors (the wrist's force/torque sensor and the arm's encoders)
publish their latest sample as the physics runs, for the perceiver to record with each camera frame, as the lab's
recordings put the JR3's and the arm's streams beside the camera's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from cgda.errors import SettingsError
from robots.humanoid import Humanoid
from robots.scenes import add_floor
from robots.simulation import Simulation, pybullet
from robots.wrist import WristSensor, encoder_pose_features, reach_pointing

TABLE_GREY = (0.80, 0.80, 0.76, 1.0)
BOARD_BROWN = (0.55, 0.40, 0.25, 1.0)  # neither the cloth's white nor the ironed blue, for the camera
CLOTH_WHITE = (0.92, 0.92, 0.90, 1.0)
IRONED_BLUE = (0.15, 0.30, 0.85, 1.0)
IRON_RED = (0.60, 0.08, 0.08, 1.0)
HANDLE_BLACK = (0.08, 0.08, 0.08, 1.0)
IRON_MASS = 1.2  # [kg] a household steam iron
# [m] the iron's handle in the hand's frame at the start: its length (along x: as long as the fingertips are
# apart, Talos's double jaw's two are 6.4 cm), width (along y, which the fingers close along: a closed grip) and
# height above the iron's top (up through the fingers, which close 0.8 cm above the top with the task's reach).
HANDLE = (0.08, 0.024, 0.07)
HANDLE_MASS = 0.05  # the handle's share of the iron's mass
HANDLE_FRICTION = 2.0  # a rubber grip (PyBullet multiplies it by the fingers', 0.5 on Talos)
BOARD_STIFFNESS = 250.0  # [N/m] per contact point of the board's padded cover (a box pressed flat: 4 points)
BOARD_DAMPING = 20.0  # [N s/m] per contact point
BOARD_FRICTION = 0.3  # iron on cotton; PyBullet multiplies the two bodies' coefficients, the iron's is 1
CELL_GAP = 0.004  # [m] between two cells' drawn squares, so that a cell's vote never samples its neighbour
_STARTS: dict[tuple, np.ndarray] = {}  # IronScene.start_pose's, per robot, arm, grasp offset, posture and hover


@dataclass
class ArmReadout:
    """The robot's own sensors (see the module's description): ``wrench`` (6,) [N, N m], the wrist sensor's latest
    sample, tared, in its frame; ``sensor``, the :class:`robots.wrist.WristSensor` of the simulation it reads."""

    wrench: np.ndarray = field(default_factory=lambda: np.zeros(6))
    sensor: WristSensor | None = None

    def pose(self) -> np.ndarray:
        """The hand's X Y Z [m], axis and angle [deg] from the arm's encoders now, shape (7,)."""
        if self.sensor is None:
            return np.full(7, np.nan)
        return encoder_pose_features(self.sensor.simulation)


@dataclass(frozen=True)
class IronScene:
    """A table, a padded board with a cloth of cells on it, and an iron (see the module's description).

    Attributes
    ----------
    posture : dict of joint name to angle [rad]
        Torso leaned forward and head pitched down and turned right, towards the board.
    table_top : float
        [m]
    board_centre : tuple of 2 float
        (x, y) [m], also the cloth's centre.
    board_half : tuple of 3 float
        Half extents of the board [m]: wider than the iron can go over the cloth in the search's box, so that it
        always presses on the padded cover.
    cells : tuple of 2 int
        (along x, along y).
    cell : float
        Side of a cell [m].
    iron_half : tuple of 3 float
        Half extents of the iron [m] (length along x, width along y, height).
    readout : ArmReadout
        The robot's sensors' latest sample (mutable, shared by whoever holds this scene).
    board_shift : float
        How far the board's cover stands above where it was built [m]: a model's estimate, when re-based on what
        the robot sensed (:meth:`robots.tasks.iron.task.Iron.rebased`); the world is built with it at 0.
    derived : dict
        What the task derives from the physical world when its setup is made (the identified contact model):
        filled by :meth:`robots.tasks.iron.task.Iron.start`.
    iron_mass : float
        [kg]
    board_friction : float
        The board cover's lateral friction coefficient.
    """

    name: str = "iron"
    posture: dict = field(default_factory=lambda: {"torso_2_joint": 0.3, "head_1_joint": 0.785, "head_2_joint": -0.3})
    table_top: float = -0.16
    board_centre: tuple[float, float] = (0.5, -0.22)
    board_half: tuple[float, float, float] = (0.3, 0.4, 0.04)
    cells: tuple[int, int] = (3, 4)
    cell: float = 0.05
    iron_half: tuple[float, float, float] = (0.08, 0.045, 0.035)
    board_shift: float = 0.0
    iron_mass: float = IRON_MASS
    board_friction: float = BOARD_FRICTION
    readout: ArmReadout = field(default_factory=ArmReadout, compare=False, repr=False)
    derived: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def built_top(self) -> float:
        """z of the board's cover as built [m]."""
        return self.table_top + 2.0 * self.board_half[2]

    @property
    def board_top(self) -> float:
        """z of the board's cover, where the soleplate rests [m] (as built, moved by ``board_shift``)."""
        return self.built_top + self.board_shift

    @property
    def centres(self) -> np.ndarray:
        """Cell centres on the cover, shape (n_cells, 3) [m]; cell ``i * n_y + j`` is the i-th along x and the
        j-th along y, both increasing."""
        nx, ny = self.cells
        x = self.board_centre[0] + self.cell * (np.arange(nx) - 0.5 * (nx - 1))
        y = self.board_centre[1] + self.cell * (np.arange(ny) - 0.5 * (ny - 1))
        return np.array([[a, b, self.built_top] for a in x for b in y])

    def corners(self, cell: int, inset: float = 0.0) -> np.ndarray:
        """The four corners of a cell's drawn square, shape (4, 3) [m], shrunk by ``inset`` [m]."""
        half = 0.5 * (self.cell - CELL_GAP) - inset
        return self.centres[cell] + np.array(
            [[-half, -half, 0.0], [half, -half, 0.0], [half, half, 0.0], [-half, half, 0.0]]
        )

    def cell_name(self, cell: int) -> str:
        return f"cell-{cell:02d}"

    def start_pose(self, humanoid: Humanoid) -> np.ndarray:
        """The arm (n_arm,) [rad] holding the iron level over the cloth's centre, its soleplate 3 cm above
        (once per robot, arm, posture and reach: :data:`_STARTS`)."""
        key = (humanoid.name, humanoid.arm, tuple(humanoid.grasp_offset), repr(humanoid.posture), tuple(self.hover))
        if key not in _STARTS:
            arm = reach_pointing(humanoid, self.hover, humanoid.arm_reference, np.arange(humanoid.n_joints))
            if np.linalg.norm(humanoid.hand_positions(arm) - self.hover) > 1e-3:
                raise SettingsError(f"the {humanoid.name} arm cannot hold the iron over the cloth")
            _STARTS[key] = arm
        return _STARTS[key].copy()

    @property
    def hover(self) -> np.ndarray:
        """Where the iron's centre waits over the cloth's centre, its soleplate 3 cm above the cover, (3,) [m]."""
        return np.array([*self.board_centre, self.built_top + self.iron_half[2] + 0.03])

    def build(self, simulation: Simulation) -> None:
        """Add the floor, the table and the padded board (static), the cloth's cells on it ("cell-00" ..., drawn
        only: nothing collides with them) and the iron (dynamic, over the cloth)."""
        add_floor(simulation)
        simulation.add_box("table", (0.37, 0.5, 0.02), (0.57, -0.15, self.table_top - 0.02), TABLE_GREY)
        board = simulation.add_box(
            "board",
            self.board_half,
            (*self.board_centre, self.table_top + self.board_half[2]),
            BOARD_BROWN,
            friction=self.board_friction,
        )
        pybullet.changeDynamics(
            board, -1, contactStiffness=BOARD_STIFFNESS, contactDamping=BOARD_DAMPING, physicsClientId=simulation.client
        )
        half = 0.5 * (self.cell - CELL_GAP)
        for cell, centre in enumerate(self.centres):
            body = simulation.add_box(
                self.cell_name(cell), (half, half, 0.0005), centre + [0.0, 0.0, 0.0006], CLOTH_WHITE
            )
            pybullet.setCollisionFilterGroupMask(body, -1, 0, 0, physicsClientId=simulation.client)
        self.add_iron(simulation)

    def add_iron(self, simulation: Simulation) -> int:
        """The iron (over the cloth): a box, and its handle (a box link, :data:`HANDLE` in the hand's frame at the
        start, :data:`HANDLE_FRICTION`) from the iron's centre up, turned about the vertical as the hand
        is at the start pose (see the module's description)."""
        client = simulation.client
        hand = simulation.humanoid.hand_poses(self.start_pose(simulation.humanoid))
        yaw = Rotation.from_matrix(hand[:3, :3]).as_euler("zyx")[0]
        handle = [0.5 * HANDLE[0], 0.5 * HANDLE[1], 0.5 * (self.iron_half[2] + HANDLE[2])]
        shapes = [
            (pybullet.GEOM_BOX, half, colour) for half, colour in ((self.iron_half, IRON_RED), (handle, HANDLE_BLACK))
        ]
        collision = [
            pybullet.createCollisionShape(k, halfExtents=list(h), physicsClientId=client) for k, h, _ in shapes
        ]
        visual = [
            pybullet.createVisualShape(k, halfExtents=list(h), rgbaColor=list(c), physicsClientId=client)
            for k, h, c in shapes
        ]
        return simulation.add_with_handle(
            "iron",
            (collision[0], visual[0]),
            (collision[1], visual[1]),
            self.hover + [0.0, 0.0, 0.1],
            mass=(1.0 - HANDLE_MASS) * self.iron_mass,
            handle_mass=HANDLE_MASS * self.iron_mass,
            handle_position=(0.0, 0.0, handle[2]),
            handle_orientation=Rotation.from_euler("z", yaw).as_quat().tolist(),
            friction=1.0,
            handle_friction=HANDLE_FRICTION,
        )

    def move_board(self, simulation: Simulation, dz: float) -> None:
        """Move the board and the cloth on it up by ``dz`` [m] (down if negative)."""
        for name in ["board", *(self.cell_name(cell) for cell in range(len(self.centres)))]:
            simulation.set_position(name, simulation.position(name) + [0.0, 0.0, dz])

    def show_ironed(self, simulation: Simulation, ironed: np.ndarray) -> None:
        """Colour the cells: ``ironed`` (n_cells,) bool, True for blue."""
        for cell, done in enumerate(np.asarray(ironed, dtype=bool)):
            simulation.set_colour(self.cell_name(cell), IRONED_BLUE if done else CLOTH_WHITE)
