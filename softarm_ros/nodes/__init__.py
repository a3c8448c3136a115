"""Thin rclpy nodes: parameters, topics, timers. The logic lives in the layers below."""
