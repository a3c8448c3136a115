"""Controllers as plain classes: ``update(reference, measurement, dt) -> command``."""
