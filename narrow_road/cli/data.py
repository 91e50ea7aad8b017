"""CLI commands: data."""
from narrow_road.cli import app  # noqa: F401
