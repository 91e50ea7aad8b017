"""CLI commands: recording."""
from narrow_road.cli import app  # noqa: F401
