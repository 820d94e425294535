"""The block-moving task (:class:`BlockMoving`), one module per job: its scene, teacher, perception, features,
kinematic prediction, figures and the task itself; :mod:`.actions` adds other block actions, for recognition."""

from robots.tasks.block_moving.task import BlockMoving

__all__ = ["BlockMoving"]
