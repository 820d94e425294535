"""An experiment as steps: teach -> select -> generalize -> execute -> verify, one module each.

A step (:class:`~cgda.runner.steps.base.Step`) has a name, a version, the steps whose results it reads
(``inputs``), a ``key`` made of the cell's settings that matter to it and those inputs' keys, the ``work``
that computes its result (a :class:`Job`, or :class:`Parts` run side by side), and ``store``/``load``
(its result as the cache's files, and back) and ``publish`` (into a run folder). Importing this package
registers the built-in steps in :data:`STEPS`, in an order they can run in;
:mod:`cgda.runner.pipeline` runs them.
"""

from cgda.runner.steps.base import SAMPLE_PERIOD, STEPS, VERIFY_MODES, Cell, Hooks, Job, Parts, Say, Step, ordered
from cgda.runner.steps.execute import Executed, ExecuteStep
from cgda.runner.steps.generalize import GeneralizeStep
from cgda.runner.steps.select import Selected, SelectStep
from cgda.runner.steps.teach import Taught, TeachStep
from cgda.runner.steps.verify import Verified, VerifyStep

__all__ = [
    "SAMPLE_PERIOD",
    "STEPS",
    "VERIFY_MODES",
    "Cell",
    "ExecuteStep",
    "Executed",
    "GeneralizeStep",
    "Hooks",
    "Job",
    "Parts",
    "Say",
    "SelectStep",
    "Selected",
    "Step",
    "Taught",
    "TeachStep",
    "Verified",
    "VerifyStep",
    "ordered",
]
