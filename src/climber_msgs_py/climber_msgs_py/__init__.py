"""climber_msgs_py: the contract shared by every climber node (topics, QoS, layouts, codecs, config)."""
