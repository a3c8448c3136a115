"""Wire protocol, serial transport and the simulated Arduino."""
