"""The package version (one place; read by plan.json and the command line)."""

__version__ = "0.1.0"
