"""The command line's table of commands and its top-level help, light enough to print without Typer.

:data:`COMMANDS` names every command, its topic module under :mod:`narrow_road.cli` and its one-line help
(the lazy group of :mod:`narrow_road.cli.app` lists them from here; ``tests/test_cli_lazy.py`` checks the
table is what the topic modules register).  :func:`top_help` is ``narrow-road --help`` drawn from the same
table in plain Python, what :func:`narrow_road.cli.main` prints for ``narrow-road`` / ``--help`` /
``--version`` without importing Typer, click or rich (0.2-0.5 s of start-up, most of that call); every
other call goes through the Typer app.  This module imports nothing but the standard library.
"""
from __future__ import annotations

import os
import sys
from typing import Callable

TITLE = ("narrow-road: the single track road problem - grid game, study data, SARL, a highway-env scenario, "
         "rerun recordings and RL baselines.")
USAGE = "Usage: narrow-road [OPTIONS] COMMAND [ARGS]..."
OPTIONS = (("--version", "print the version and exit"), ("--help", "Show this message and exit."))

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
    "evaluate": ("evaluation", "Evaluate agents against a population: scores with 95% CIs and comparisons."),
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
    """Import one topic module of the command line (it registers its commands on the Typer app)."""
    _TOPIC_LOADER[0](module)


def _width() -> int:
    """The terminal's columns as rich takes them: $COLUMNS, else the terminal's, else 80."""
    cols = os.environ.get("COLUMNS", "")
    if cols.isdigit() and int(cols) > 20:
        return int(cols)
    if sys.stdout.isatty():
        import shutil  # (only to draw the help: a command's start-up does not pay it)
        return max(40, shutil.get_terminal_size((80, 24)).columns)
    return 80


def _panel(title: str, rows, width: int, key: int) -> list[str]:
    import textwrap  # (only to draw the help: a command's start-up does not pay it)
    inner = width - 4
    lines = [f"╭─ {title} " + "─" * (width - len(title) - 5) + "╮"]
    for name, help_ in rows:
        wrapped = textwrap.wrap(help_, max(10, inner - key), break_on_hyphens=False) or [""]
        for i, part in enumerate(wrapped):
            cell = (name if i == 0 else "").ljust(key) + part
            lines.append(f"│ {cell.ljust(inner)} │")
    lines.append("╰" + "─" * (width - 2) + "╯")
    return lines


def top_help(width: int | None = None) -> str:
    """``narrow-road --help``: usage, the title, the options and one row per command (Typer's layout)."""
    import textwrap  # (only to draw the help: a command's start-up does not pay it)
    width = width or _width()
    key = max(len(n) for n in list(COMMANDS) + [o for o, _ in OPTIONS]) + 2
    out = ["", f" {USAGE}", ""]
    out += [f" {line}" for line in textwrap.wrap(TITLE, width - 2, break_on_hyphens=False)]
    out.append("")
    out += _panel("Options", OPTIONS, width, key)
    out += _panel("Commands", [(n, h.replace("`", "")) for n, (_, h) in COMMANDS.items()], width, key)  # markdown
    return "\n".join(out) + "\n"
