"""CLI commands: models."""
from narrow_road.cli import app  # noqa: F401
