"""The ``narrow-road`` command line.  Each topic module adds its commands to :data:`app`.

Every command prints a readable table by default and machine-readable JSON with ``--json``.
"""
from __future__ import annotations

import importlib

import typer

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="narrow-road: the single track road problem - grid game, study data, SARL, "
                       "a highway-env scenario, rerun recordings and RL baselines.")

# topic modules, each owning its commands
_TOPICS = ("data", "models", "planning", "agents", "experiments", "experiments_pop", "validation", "scenario",
           "recording", "rl", "study", "demo")
for _t in _TOPICS:
    importlib.import_module(f"narrow_road.cli.{_t}")


def main():  # console script entry point
    app()
