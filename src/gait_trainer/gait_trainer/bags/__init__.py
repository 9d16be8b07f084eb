"""The bag format, written and read without rosbag2: writer, reader, recorder node, player."""
