"""The paint task's world: the paint wall to the robot's front right (CGDA's), and a brush that paints it.

The scene is laid out for Talos's right arm and head camera: every wall square is within the grasp point's reach
and inside the camera's view (tests check both).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robots.scenes import add_floor
from robots.simulation import Simulation

WALL_WHITE = (0.92, 0.92, 0.90, 1.0)
PAINT_BLUE = (0.10, 0.25, 0.85, 1.0)
BRUSH_GREY = (0.25, 0.25, 0.28, 1.0)
BOARD_BROWN = (0.55, 0.40, 0.25, 1.0)  # neither the wall's white nor the paint's blue, for the camera
BRUSH_MASS = 0.05  # [kg]
BRUSH_FRICTION = 0.1  # a wet brush slides on the wall
# [m] length, width, thickness of the brush's handle, from the head's centre back to the robot's fingers (which
# close on its end, 6 to 8 cm behind the head, Paint.reach): the fingers can slide along it when the brush is pressed.
BRUSH_HANDLE = (0.08, 0.024, 0.016)


@dataclass(frozen=True)
class PaintWall:
    """A vertical wall of square cells facing the robot, in a plane x = ``x``.

    Attributes
    ----------
    x : float
        The painted surface's plane [m].
    y, z : tuple of float
        Centres of the columns and the rows [m].
    square : float
        Side of a square [m].
    radius : float
        A square is painted once the held object comes within this distance of its centre [m].
    """

    x: float
    y: tuple[float, ...]
    z: tuple[float, ...]
    square: float
    radius: float

    @property
    def centres(self) -> np.ndarray:
        """Square centres, shape (n_rows * n_columns, 3) [m]: square ``r * n_columns + c`` is row r (z) and
        column c (y), both in increasing order."""
        return np.array([[self.x, y, z] for z in self.z for y in self.y])

    @property
    def shape(self) -> tuple[int, int]:
        """(n_rows, n_columns)."""
        return len(self.z), len(self.y)

    def spans(self, margin: float = 0.0) -> tuple[tuple[float, float], tuple[float, float]]:
        """The (y, z) spans [m] the squares cover, widened by ``margin`` [m] on every side."""
        edge = 0.5 * self.square + margin
        return (min(self.y) - edge, max(self.y) + edge), (min(self.z) - edge, max(self.z) + edge)

    def corners(self, square: int, inset: float = 0.0) -> np.ndarray:
        """The four corners of one square, shape (4, 3) [m], shrunk towards its centre by ``inset`` [m]."""
        centre = self.centres[square]
        half = 0.5 * self.square - inset
        return centre + np.array([[0.0, -half, -half], [0.0, half, -half], [0.0, half, half], [0.0, -half, half]])

    def scaled(self, scale: float, shift: tuple[float, float, float]) -> PaintWall:
        """The wall with every length multiplied by ``scale`` about the robot's origin, then moved by ``shift``."""
        return PaintWall(
            x=scale * self.x + shift[0],
            y=tuple(scale * y + shift[1] for y in self.y),
            z=tuple(scale * z + shift[2] for z in self.z),
            square=scale * self.square,
            radius=scale * self.radius,
        )


#: The lab's simulated wall in TEO's frame (CGDA.md): squares of 0.2 m centred on x = 0.6 m,
#: y = -0.8 .. -0.2 m, z = 0.32 .. 0.92 m, painted within 0.12 m of the held object.
LAB_WALL = PaintWall(x=0.6, y=(-0.8, -0.6, -0.4, -0.2), z=(0.32, 0.52, 0.72, 0.92), square=0.2, radius=0.12)

#: The lab's wall for Talos: halved about the robot's origin and shifted by (0.25, -0.15, -0.16) m, so that it is
#: 0.4 m across (squares of 0.1 m, painted within 0.06 m), 0.55 m in front of the pelvis, to the right and from
#: the pelvis to chest height: the whole wall inside the right hand's reach *and* the head camera's 58 x 45 deg
#: view, which the lab's 0.8 m wall cannot be from Talos's head at arm's length.
TALOS_WALL = LAB_WALL.scaled(0.5, (0.25, -0.15, -0.16))


@dataclass(frozen=True)
class PaintScene:
    """The paint wall to the robot's front right, and a brush (a small sphere) that paints it.

    Attributes
    ----------
    posture : dict of joint name to angle [rad]
        Head pitched down and turned right, towards the wall's centre.
    wall : PaintWall
    brush_radius : float
        [m]
    thickness : float
        Of the wall's squares, behind the painted plane [m].
    board_margin : float
        How far the board the squares are on extends beyond them on every side [m]: farther than the brush can
        go in the search's span, so that the brush and the hand meet a flat wall wherever they go forward (a
        brush that went round the edge of a bare square wall and came back at it from the side would be caught
        on the edge, which the prediction does not model).
    painted_start : tuple of bool
        The squares painted before the motion starts, for a model started from a sensed wall (empty: none).
    brush_friction : float
        The brush's lateral friction coefficient.
    """

    name: str = "paint"
    posture: dict = field(default_factory=lambda: {"head_1_joint": 0.69, "head_2_joint": -0.6})
    wall: PaintWall = TALOS_WALL
    brush_radius: float = 0.02
    thickness: float = 0.05  # thicker than the brush's radius: a brush pressed hard is not pushed out behind
    board_margin: float = 0.4
    painted_start: tuple[bool, ...] = ()
    brush_friction: float = BRUSH_FRICTION

    def square_name(self, square: int) -> str:
        return f"square-{square:02d}"

    @property
    def board(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The (y, z) spans [m] of the board, whose front is the wall's plane."""
        return self.wall.spans(self.board_margin)

    def build(self, simulation: Simulation) -> None:
        """Add the floor, the board and the unpainted squares on it ("square-00" ...), static, and the brush
        (dynamic, at the wall's centre, 0.15 m off)."""
        add_floor(simulation)
        (y0, y1), (z0, z1) = self.board
        # The board's front is a millimetre behind the squares', so that what the brush touches there is a square.
        simulation.add_box(
            "board",
            (0.5 * self.thickness, 0.5 * (y1 - y0), 0.5 * (z1 - z0)),
            (self.wall.x + 0.001 + 0.5 * self.thickness, 0.5 * (y0 + y1), 0.5 * (z0 + z1)),
            BOARD_BROWN,
        )
        half = 0.5 * self.wall.square
        for square, centre in enumerate(self.wall.centres):
            # The squares touch; each is a thin box whose front face is the wall's plane.
            simulation.add_box(
                self.square_name(square),
                (0.5 * self.thickness, half, half),
                centre + [0.5 * self.thickness, 0.0, 0.0],
                WALL_WHITE,
            )
        simulation.add_tool(
            "brush",
            self.brush_radius,
            BRUSH_HANDLE,
            self.wall.centres.mean(axis=0) - [0.15, 0.0, 0.0],
            BRUSH_GREY,
            mass=BRUSH_MASS,
            friction=self.brush_friction,
        )

    def show_painted(self, simulation: Simulation, painted: np.ndarray) -> None:
        """Colour the squares: ``painted`` (n_squares,) bool, True for blue."""
        for square, is_painted in enumerate(np.asarray(painted, dtype=bool)):
            simulation.set_colour(self.square_name(square), PAINT_BLUE if is_painted else WALL_WHITE)
