"""The teleport mutant: a :class:`robots.simulation.Simulation` that renders the kinematic plan and runs no physics.

A physics test must fail against it (``pytest --runslow --teleport -m physics``: each test marked ``physics``
runs with this mutant in place of the physics and is expected to fail, strictly). What it does instead:

- every step sets the arm's joints to the motors' targets and moves a held object with the hand, and the clock
  advances; nothing is stepped (nothing falls, is pushed or slides, no motor lags);
- holding puts the object's centre at the grasp point and attaches it (the grasp always holds); letting go
  leaves it where it is;
- contacts are still found, geometrically, after every step (PyBullet's collision detection without dynamics),
  so that a test cannot tell the mutant by its contacts alone unless something had to push.
"""

from __future__ import annotations

import numpy as np
import pybullet

from robots.simulation import TIME_STEP, Grasp, Simulation


def _step(self: Simulation, n: int = 1) -> None:
    for _ in range(n):
        self.set_arm(self._reference)
        if self._held is not None:
            body, _, in_hand, _ = self._held
            self.set_pose(body, self._hand_link_pose() @ in_hand)
        self.time += TIME_STEP
        pybullet.performCollisionDetection(physicsClientId=self.client)
        self._note_contacts()
        self.tracking.setdefault(self.phase, [0.0, round(self.time, 6)])


def _hold(self: Simulation, name: str, *, force: float = 60.0) -> Grasp:
    body = self._body(name)
    pose = self.pose(body)
    pose[:3, 3] = self.hand_pose()[:3, 3]
    self.set_pose(body, pose)
    grasp = Grasp(name, round(self.time, 6), held=True, limit_n=force)
    self.grasps.append(grasp)
    self._held = (body, -1, np.linalg.inv(self._hand_link_pose()) @ pose, grasp)
    return grasp


def _release(self: Simulation) -> None:
    if self._held is not None:
        self._held[3].released_s = round(self.time, 6)
        self._held = None


def _regrip(self: Simulation, grip, grasps) -> None:
    self._held = None
    self.grasps = list(grasps)
    if grip is not None:
        self._held = (self._body(grip["body"]), -1, np.array(grip["in_hand"]), self.grasps[grip["grasp"]])


def _carry(self: Simulation, name: str, position, *, force: float = 60.0) -> None:
    self.set_position(name, position)


def _put_down(self: Simulation, name: str) -> None:
    """Nothing to let go of: a carried object was only placed."""


def install(monkeypatch) -> None:
    """Put the mutant in place of the physics for one test (``monkeypatch``: pytest's fixture)."""
    for name, method in {
        "step": _step,
        "hold": _hold,
        "release": _release,
        "regrip": _regrip,
        "carry": _carry,
        "put_down": _put_down,
    }.items():
        monkeypatch.setattr(Simulation, name, method)
