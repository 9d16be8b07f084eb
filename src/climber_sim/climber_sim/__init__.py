"""climber_sim: the pure numpy model of the pneumatic wall-climbing robot (no rclpy)."""
