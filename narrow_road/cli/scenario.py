"""CLI commands: scenario."""
from narrow_road.cli import app  # noqa: F401
