"""The execution layer of cgda: a humanoid, its simulated world, its head camera, and the tasks it learns.

What every task shares, one module per job: :mod:`robots.humanoid` (the model and fast arm kinematics),
:mod:`robots.simulation` (PyBullet), :mod:`robots.camera` (head RGB-D camera), :mod:`robots.perception` (colour
ranges, a tracker, what was seen), :mod:`robots.scenes` (the floor, what a scene is), :mod:`robots.teachers` (a
person's human-like paths), :mod:`robots.world` (what a task supplies: :class:`robots.world.TaskWorld`),
:mod:`robots.teach` (recording a demonstration set), :mod:`robots.kinematic` (the search's setup and kinematic
environment), :mod:`robots.sensed` (verification under physics, offline and online). Each task is a package of
:mod:`robots.tasks` (its scene, teacher, perception, features and prediction), registered in the ``cgda.tasks``
entry-point group. Import the modules themselves; this package imports nothing heavy.
"""
