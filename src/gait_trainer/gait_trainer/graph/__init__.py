"""The learning runs through the ROS graph: the trainer node, its inbox, shards, and the
launch plan and supervisor."""
