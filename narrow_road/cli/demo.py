"""CLI commands: the main job (``narrow-road demo``) and small helpers."""
from __future__ import annotations

import typer

from narrow_road.cli import app


@app.command()
def version():
    """Print the installed version."""
    from importlib.metadata import version as v
    typer.echo(v("narrow-road"))
