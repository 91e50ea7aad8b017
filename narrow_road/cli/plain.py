"""Plain argument parsing for the commands that run without Typer, click or rich (``evaluate``).

Typer, click and rich cost 0.1-0.2 s of start-up, a third of a short ``narrow-road evaluate``.  A command
named in :data:`PLAIN` lists its options as Typer declares them (name -> parameter, kind, default, least
value; ``tests/test_cli_plain.py`` checks the table against the Typer command's own options), and
:func:`parse` returns the command and its values when every argument is plainly one of those options
with a valid value.  Anything else - ``--help``, an unknown or misspelt option, a missing or out-of-range
value, a value that looks like an option, a repeated single option, a hidden alias - returns None, and the
call goes through Typer as before, so help, usage errors and their exit codes are Typer's own.
This module imports nothing but the standard library.
"""
from __future__ import annotations

from pathlib import Path

# kinds: "str", "int", "path" (a pathlib.Path), "flag" (True when given), "multi" (a repeatable str)
EVALUATE = {
    "--agent": ("agent", "multi", None, None),
    "--humans": ("humans", "str", "study", None),
    "--episodes": ("episodes", "int", 10000, 1),
    "--seed": ("seed", "int", 0, 0),
    "--workers": ("workers", "int", 1, 1),
    "--out": ("out", "path", None, None),
    "--baseline": ("baseline", "str", None, None),
    "--max-steps": ("max_steps", "int", 50, 1),
    "--chunk": ("chunk", "int", 1_000_000, 1),
    "--ray-address": ("ray_address", "str", None, None),
    "--json": ("json_out", "flag", False, None),
    "--force": ("force", "flag", False, None),
}
# command -> (its options, the parameters that must be given)
PLAIN = {"evaluate": (EVALUATE, ("agent",))}


def parse(argv: list[str]) -> tuple[str, dict] | None:
    """``(command, {parameter: value})`` when ``argv`` is a plain call of a command of :data:`PLAIN` (module
    doc), else None (Typer parses it)."""
    if not argv or argv[0] not in PLAIN:
        return None
    options, required = PLAIN[argv[0]]
    values: dict = {}
    i = 1
    while i < len(argv):
        arg = argv[i]
        name, eq, value = arg.partition("=") if arg.startswith("--") else (arg, "", "")
        if name not in options:
            return None
        param, kind, _, least = options[name]
        if kind == "flag":
            if eq or param in values:
                return None
            values[param] = True
            i += 1
            continue
        if not eq:
            if i + 1 >= len(argv):
                return None
            value = argv[i + 1]
        i += 1 if eq else 2
        if not value or value.startswith("-"):
            return None
        if kind == "int":
            if not (value.isascii() and value.isdigit()):
                return None
            value = int(value)
            if least is not None and value < least:
                return None
        elif kind == "path":
            value = Path(value)
        if kind == "multi":
            values.setdefault(param, []).append(value)
        elif param in values:
            return None
        else:
            values[param] = value
    if any(p not in values for p in required):
        return None
    for param, kind, default, _ in options.values():
        values.setdefault(param, [] if kind == "multi" else default)
    return argv[0], values


def run(command: str, values: dict) -> None:
    """Run a command parsed by :func:`parse`."""
    if command == "evaluate":
        from narrow_road.cli.evaluation_run import run_evaluate  # loads numpy (heavy): only when it runs
        run_evaluate(**values)
    else:
        raise KeyError(f"no plain command {command!r}")


__all__ = ["PLAIN", "EVALUATE", "parse", "run"]
