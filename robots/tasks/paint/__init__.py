"""The paint task (:class:`Paint`), one module per job: its scene, teacher, perception, features, kinematic
prediction and the task itself."""

from robots.tasks.paint.task import Paint

__all__ = ["Paint"]
