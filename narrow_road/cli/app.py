"""The ``narrow-road`` Typer application every topic module of :mod:`narrow_road.cli` adds its commands to.

The command group is lazy: :data:`COMMANDS` names every command, its topic module and its one-line help,
so ``narrow-road --help`` lists them without importing any topic module (or numpy, scipy, gymnasium,
highway-env, torch ...), and a command's module is imported only when that command runs (or shows its own
help).  ``tests/test_cli_lazy.py`` checks that the table is what the modules register.  The import itself
is :func:`narrow_road.cli.topics.load_topic` (a static import per topic, in a module no topic imports:
this module, which every topic imports for :data:`app`, imports no topic), handed to the group by
``narrow_road/cli/__init__.py`` through :func:`set_topic_loader`.
"""
from __future__ import annotations

from typing import Optional

import typer
from typer.core import TyperCommand, TyperGroup
from typer.main import get_command_from_info, get_command_name, get_group_from_info

from narrow_road import __version__
from narrow_road.cli.commands import COMMANDS, TITLE, load_topic, set_topic_loader  # noqa: F401  (re-exported)
from narrow_road.cli.vocab import plain_flags

plain_flags()   # flags (--json, --help, ...) show no <bool> placeholder

class LazyGroup(TyperGroup):
    """The top-level group: commands listed from :data:`COMMANDS`, built from their module on first use."""

    _listing = False

    def list_commands(self, ctx) -> list[str]:
        return list(COMMANDS) + [c for c in self.commands if c not in COMMANDS]

    def get_command(self, ctx, name: str):
        if name in self.commands or name not in COMMANDS:
            return self.commands.get(name)
        module, short = COMMANDS[name]
        if self._listing:           # the group's own --help: the line of help, no import
            return TyperCommand(name, help=short)   # (typer's own click: the click package is not loaded)
        load_topic(module)
        cmd = _build(name)
        if cmd is not None:
            self.commands[name] = cmd
        return cmd

    def format_help(self, ctx, formatter):
        self._listing = True
        try:
            return super().format_help(ctx, formatter)
        finally:
            self._listing = False


def _build(name: str):
    """The click command (or group) ``name`` as Typer builds it, from what its module registered."""
    for ci in app.registered_commands:
        if (ci.name or get_command_name(ci.callback.__name__)) == name:
            return get_command_from_info(ci, pretty_exceptions_short=app.pretty_exceptions_short,
                                         rich_markup_mode=app.rich_markup_mode)
    for gi in app.registered_groups:
        if gi.name == name:
            return get_group_from_info(gi, pretty_exceptions_short=app.pretty_exceptions_short,
                                       rich_markup_mode=app.rich_markup_mode, suggest_commands=True)
    return None


# markdown: a docstring's lines flow into paragraphs (rich mode would keep each source line break)
app = typer.Typer(cls=LazyGroup, add_completion=False, no_args_is_help=True, rich_markup_mode="markdown",
                  help=TITLE)


def _version(value: bool):
    if value:
        typer.echo(f"narrow-road {__version__}")
        raise typer.Exit()


@app.callback()
def _main(version: Optional[bool] = typer.Option(None, "--version", callback=_version, is_eager=True,
                                                 help="print the version and exit")):
    """narrow-road: the single track road problem - grid game, study data, SARL, a highway-env scenario,
    rerun recordings and RL baselines."""


def load_all() -> None:
    """Import every topic module (the whole command line registered on :data:`app`)."""
    for module in dict.fromkeys(m for m, _ in COMMANDS.values()):
        load_topic(module)
