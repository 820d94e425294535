"""The tasks the humanoid learns, one package each (:mod:`robots.tasks.block_moving`, :mod:`robots.tasks.paint`),
on the shared :class:`robots.tasks.base.SimulatedTask`; registered in the ``cgda.tasks`` entry-point group."""
