"""The ``narrow-road`` command line.  Each topic module adds its commands to :data:`app`.

Every command prints a readable table by default and machine-readable JSON with ``--json``.
"""
from __future__ import annotations

import importlib
from typing import Optional

import typer

from narrow_road.cli.vocab import plain_flags

plain_flags()   # flags (--json, --help, ...) show no <bool> placeholder

# markdown: a docstring's lines flow into paragraphs (rich mode would keep each source line break)
app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode="markdown",
                  help="narrow-road: the single track road problem - grid game, study data, SARL, "
                       "a highway-env scenario, rerun recordings and RL baselines.")


def _version(value: bool):
    if value:
        from narrow_road import __version__
        typer.echo(f"narrow-road {__version__}")
        raise typer.Exit()


@app.callback()
def _main(version: Optional[bool] = typer.Option(None, "--version", callback=_version, is_eager=True,
                                                 help="print the version and exit")):
    """narrow-road: the single track road problem - grid game, study data, SARL, a highway-env scenario,
    rerun recordings and RL baselines."""

# topic modules, each owning its commands
_TOPICS = ("data", "models", "planning", "agents", "experiments", "experiments_pop", "validation", "scenario",
           "recording", "rl", "study", "demo")
for _t in _TOPICS:
    importlib.import_module(f"narrow_road.cli.{_t}")


def main():  # console script entry point: any unexpected error is one line and exit 1, never a traceback
    import os
    import sys
    try:
        app(standalone_mode=True)
    except (RecursionError, OverflowError, MemoryError, ValueError, OSError) as e:
        if os.environ.get("NARROW_ROAD_DEBUG"):
            raise
        sys.stderr.write(f"error: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''} "
                         "(set NARROW_ROAD_DEBUG=1 for the traceback)\n")
        sys.exit(1)
