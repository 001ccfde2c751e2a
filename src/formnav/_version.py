"""The version of formnav (one place; read by the package metadata and the run logs)."""

__version__ = "0.1.0"
