"""Seeded plants for closed-loop simulation: pneumatics, mechanics, sensors."""
