"""The experiment runner: an experiment as steps over a content-addressed cache, run by an engine.

- :mod:`cgda.runner.config`: the experiment file's schema, defaults and checks;
- :mod:`cgda.runner.experiment`: ``cgda run``: one experiment's steps, then its run folder and report;
- :mod:`cgda.runner.cache`: step results stored under keys made from their inputs, so no work is done twice;
- :mod:`cgda.runner.engines`: where steps run (a local process pool by default, Ray for a cluster);
- :mod:`cgda.runner.steps`: teach, select, generalize, execute, verify, each a :class:`~cgda.runner.steps.Step`
  (a module each, one registry);
- :mod:`cgda.runner.pipeline`: runs cells' steps on an engine, typed results passed in memory (``run_cell``:
  one cell on a serial engine);
- :mod:`cgda.runner.checkpoint`, :mod:`cgda.runner.goal_files`: the execution's checkpoint and the goal as
  files (the algorithms read and write none);
- :mod:`cgda.runner.scores`: a cell's results against the task's ground truth;
- :mod:`cgda.runner.sweep`: ``cgda sweep``: many settings x many seeds, each cell end to end;
- :mod:`cgda.runner.sweep_report`: the sweep's tables and figures, made from its ``results.jsonl``.
"""
