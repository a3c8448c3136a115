"""Pure physics models: numpy/scipy only, no rclpy, no I/O beyond ``from_yaml`` constructors."""
