"""gait_trainer: the GA, episode evaluation, experiments and (later) the trainer node."""
