"""The package version, in a module of its own so that no module imports ``agents``."""

__version__ = "0.1.0"
