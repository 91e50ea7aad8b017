"""CLI commands: rl."""
from narrow_road.cli import app  # noqa: F401
