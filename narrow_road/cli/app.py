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

from typing import Callable, Optional

import click
import typer
from typer.core import TyperGroup

from narrow_road import __version__
from narrow_road.cli.vocab import plain_flags

plain_flags()   # flags (--json, --help, ...) show no <bool> placeholder

# name -> (topic module under narrow_road.cli, the first paragraph of its help); in the order --help lists
COMMANDS: dict[str, tuple[str, str]] = {
    "fit": ("models", "Fit the paper's Laplace-rule human model on the scored games; save it as JSON."),
    "model-score": ("models", "Log-likelihood and accuracy of a human model on the human moves of games."),
    "agents": ("agents", "List the agent names and SPEC forms with a line of help each."),
    "predict": ("agents", "Exact expected scores of agents against a human model."),
    "equilibrium": ("agents", "Exploitability of the Theorem's pairs (and --agent vs --humans), with deviations."),
    "replay": ("data", "Replay every scored game through the rules and compare with the logged scores."),
    "convert": ("data", "Convert a study export to the toolkit's dataset format (one record per game)."),
    "demo": ("demo", "The main job: the reproduction report and two rerun demonstration files."),
    "version": ("demo", "Print the installed version."),
    "evaluate": ("experiments", "Evaluate agents against a population: scores with 95% CIs and comparisons."),
    "collect": ("experiments", "Play the data-gathering agents against a population and write the games as a "
                               "dataset."),
    "reproduce": ("experiments", "Write the reproduction report: the paper's tables beside ours, with figures and "
                                 "numbers."),
    "populations": ("experiments_pop", "List the shipped human-like populations (humans SPECs)."),
    "calibrate": ("experiments_pop", "Fit a population to the human moves of the scored games by maximum "
                                     "likelihood."),
    "beta": ("planning", "The paper's beta = (1 - corr(R_agent, R_human)) / 2 from the games' scores."),
    "solve": ("planning", "Solve the agent's MDP against a human model; write the greedy policy as a study table."),
    "record": ("recording", "Record K episodes of an agent against the human side into a rerun file "
                            "(`rerun FILE`)."),
    "train": ("rl", "Train an SB3 agent (or human-side player) into OUT/NAME."),
    "sweep": ("rl", "Run a resumable grid of experiments (beta x populations x seeds x agents, or training "
                    "seeds)."),
    "bc": ("rl", "Fit a behaviour-cloned human player on the study's moves; report held-out log-likelihood."),
    "human-ll": ("rl", "Log-likelihood per move of the study's human moves under each model of people."),
    "policy-seal": ("rl", "Record the SHA-256 of each policy file in its manifest."),
    "drive": ("scenario", "Drive the continuous road headless: pass, collision and deadlock rates with 95% CIs."),
    "fidelity": ("scenario", "The abstraction's fidelity: grid-predicted vs continuous outcomes per agent and "
                             "driver."),
    "play": ("study", "Drive the oncoming (red) car of NarrowRoad-v0 yourself, in a window."),
    "validate-humans": ("validation", "Judge models of people by leaving one agent out: predicted vs real "
                                      "outcomes."),
    "study": ("study", "Run a study with people in a browser, and export its games."),
}


# the function that imports a topic module (narrow_road.cli.topics.load_topic, set by narrow_road/cli/__init__.py)
_TOPIC_LOADER: list[Callable[[str], None]] = []


def set_topic_loader(load: Callable[[str], None]) -> None:
    """Set the function that imports a topic module by its name in :data:`COMMANDS`."""
    _TOPIC_LOADER[:] = [load]


def load_topic(module: str) -> None:
    """Import one topic module of the command line (it registers its commands on :data:`app`)."""
    _TOPIC_LOADER[0](module)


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
            return click.Command(name, help=short)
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
    from typer.main import get_command_from_info, get_command_name, get_group_from_info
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


def load_all() -> None:
    """Import every topic module (the whole command line registered on :data:`app`)."""
    for module in dict.fromkeys(m for m, _ in COMMANDS.values()):
        load_topic(module)
