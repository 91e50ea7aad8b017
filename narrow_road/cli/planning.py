"""CLI commands: planning."""
from narrow_road.cli import app  # noqa: F401
