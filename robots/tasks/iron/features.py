"""The ironing task's features: the wrist's wrench (6), the hand's pose (7) and the percentage of the cloth ironed
(1), as the lab's IROS 2018 ironing recorded force, kinesthetic and vision features."""

from robots.wrist import POSE_NAMES, POSE_UNITS, WRENCH_NAMES, WRENCH_UNITS

IRON_FEATURES = (*WRENCH_NAMES, *POSE_NAMES, "ironed")
UNITS = {**WRENCH_UNITS, **POSE_UNITS, "ironed": "%"}
FORCES = ("Fx", "Fy", "Fz")
POSITIONS = ("X", "Y", "Z")
