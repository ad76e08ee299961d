"""The grid engine (``ppmp grid``): grid files to cells, cells to workers, workers' events to the store.

- ``spec``: grid files -> ``Grid`` of ``Cell``s (``load_grid``, ``parse_grid``); light enough for a worker.
- ``executors``: where cells run: ``LocalExecutor`` (spawned processes), ``RayExecutor``; tasks from a list
  or a source, events back to the caller.
- ``orchestrator``: ``run_grid`` (resume, the parent run, the heartbeat) and ``CellWriter``, the store's single
  writer, which the study (harness/study/engine.py) drives too.

Nothing is imported here: a worker unpickling a cell loads ``spec`` alone.
"""
