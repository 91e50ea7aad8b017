"""CLI commands: agents."""
from narrow_road.cli import app  # noqa: F401
