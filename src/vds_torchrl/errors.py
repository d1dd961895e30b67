"""Errors shared across components (a leaf module: imports nothing of the package)."""


class ConfigError(ValueError):
    """A configuration that cannot run; the message names the fix."""
