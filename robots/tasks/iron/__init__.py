"""The ironing task (:class:`Iron`), one module per job: its scene, kinesthetic teacher, perception, features,
contact-model prediction and the task itself."""

from robots.tasks.iron.task import Iron

__all__ = ["Iron"]
