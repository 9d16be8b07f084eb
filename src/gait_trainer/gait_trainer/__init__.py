"""gait_trainer: the learning runs (GA, online Q and LCS runs, checkpoints, summaries) at the top;
``bags`` (format, recorder, player), ``graph`` (trainer node, launch plan), ``studies`` and
``bench`` above them, each depending only downward (tests/test_layers.py)."""
