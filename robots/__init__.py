"""The execution layer of cgda: a humanoid, its simulated world, its head camera, perception, scripted teachers.

One module per stage: :mod:`robots.humanoid` (the model and fast arm kinematics), :mod:`robots.simulation`
(PyBullet), :mod:`robots.camera` (head RGB-D camera), :mod:`robots.perception` (images to object positions),
:mod:`robots.features` (object positions to task features), :mod:`robots.scenes` (table and blocks, paint
wall), :mod:`robots.teachers` (scripted demonstrators), :mod:`robots.teach` (recording a demonstration set),
:mod:`robots.environments` (the executor's environments), :mod:`robots.actions` (taught actions to recognize),
:mod:`robots.tasks` (one module per task, registered in the ``cgda.tasks`` entry-point group).
Import the modules themselves; this package imports nothing heavy.
"""
