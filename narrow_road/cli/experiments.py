"""CLI commands: experiments."""
from narrow_road.cli import app  # noqa: F401
