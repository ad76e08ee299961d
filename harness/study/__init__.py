"""The Optuna study engine (``ppmp study``): a study's trials train their seeds as cells of the grid's engine.

- ``options``: the named choices (samplers, pruners, the default file); light, for ``--help``.
- ``config``: the study file, ``StudyConfig`` and the objective (``budget_return``).
- ``storage``: the shared Optuna storage, the study lock, claiming trials, the study's MLflow run.
- ``seeds``: ``SeedCell``, one seed of one trial as a grid cell (its key ``cell_key@trialN``).
- ``engine``: ``run_study``, which hands each trial's seeds to a grid executor (harness/grid/executors.py)
  and writes every run itself, as ``run_grid`` does: workers never touch the store.
- ``tables``: the trials and per-seed tables of a stored study (pandas).

Nothing is imported here: ``ppmp study --help`` loads ``options`` alone.
"""
