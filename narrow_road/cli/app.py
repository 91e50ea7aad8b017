"""The ``narrow-road`` Typer application every topic module of :mod:`narrow_road.cli` adds its commands to."""
from __future__ import annotations

from typing import Optional

import typer

from narrow_road.cli.vocab import plain_flags
from narrow_road import __version__

plain_flags()   # flags (--json, --help, ...) show no <bool> placeholder

# markdown: a docstring's lines flow into paragraphs (rich mode would keep each source line break)
app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode="markdown",
                  help="narrow-road: the single track road problem - grid game, study data, SARL, "
                       "a highway-env scenario, rerun recordings and RL baselines.")


def _version(value: bool):
    if value:
        typer.echo(f"narrow-road {__version__}")
        raise typer.Exit()


@app.callback()
def _main(version: Optional[bool] = typer.Option(None, "--version", callback=_version, is_eager=True,
                                                 help="print the version and exit")):
    """narrow-road: the single track road problem - grid game, study data, SARL, a highway-env scenario,
    rerun recordings and RL baselines."""
