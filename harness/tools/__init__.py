"""The back-ends of the CLI's tools, each used by one command and by nothing else in harness/.

- ``ui``: ``ppmp ui``, the MLflow server on the store; ``dashboard``: optuna-dashboard for ``ppmp study --dashboard``.
- ``play``: a checkpoint's greedy episodes (``ppmp play``), ``video``: their frames as MP4 or GIF.
- ``bench``: ``ppmp bench``, the loop's throughput beside the update's limit.
- ``conformance``: what an agent must do (``ppmp check-agent``, tests/test_conformance.py).

Nothing is imported here: each command loads its own module.
"""
