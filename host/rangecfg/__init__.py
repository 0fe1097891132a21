"""rangecfg: the host tool of the ranged camera proximity sensor."""

__version__ = "0.1.0"
