"""Inverse kinematics on top of the models."""
