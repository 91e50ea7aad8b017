"""Shared helpers of the CLI: consoles, JSON on stdout, tables, errors (files are written by
:mod:`narrow_road.files`); no Typer (a plain call of :mod:`narrow_road.cli.plain` runs without it).  rich (~0.1 s of imports) loads on first use of :data:`console`,
:data:`err_console` or :func:`table`: a command run with ``--json`` or stopped by an error does not
need it (an error line is plain text unless stderr is a terminal)."""
from __future__ import annotations

import os
import sys

from narrow_road.files import OutputError, check_output, to_json


def _width(stream) -> int | None:
    """$COLUMNS if set, else the terminal's width, else 160 for logs and pipes (rich would use 80)."""
    cols = os.environ.get("COLUMNS", "")
    if cols.isdigit():
        return int(cols)
    try:
        return None if stream.isatty() else 160
    except (AttributeError, ValueError):
        return 160


def __getattr__(name: str):
    """``console`` (stdout) and ``err_console`` (stderr): rich consoles made on first use."""
    if name in ("console", "err_console"):
        from rich.console import Console  # ~0.1 s with its imports: only when something is drawn
        globals()["console"] = Console(width=_width(sys.stdout))
        globals()["err_console"] = Console(stderr=True, width=_width(sys.stderr))
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def escape(text: str) -> str:
    """rich's markup escape (``[`` of a would-be tag written as text)."""
    from rich.markup import escape as _escape  # rich only when drawing
    return _escape(text)


def print_json(obj) -> None:
    sys.stdout.write(to_json(obj) + "\n")


def table(title: str, columns: list[str], rows: list[list]) -> Table:
    """A rich table of plain text: title, headers and cells are rich ``Text`` (a ``[s]`` unit, a game id ``[/]``
    or ``a:smile:b`` prints as it is; rich parses no markup and loads no emoji codes: a third less of the
    drawing); columns fold onto more lines when the terminal is narrow (never cropped)."""
    from rich.table import Table  # rich only when drawing
    from rich.text import Text  # (loaded by rich.table)
    t = Table(title=Text(str(title), style="table.title"))   # the style rich gives a title it renders itself
    for c in columns:
        t.add_column(Text(str(c)), overflow="fold")
    for r in rows:
        t.add_row(*[Text(f"{v:.2f}" if isinstance(v, float) else str(v)) for v in r])
    return t


def fail(msg: str, code: int = 2):
    """One ``error: ...`` line on stderr (the message escaped: it often quotes user input) and exit."""
    line = " ".join(str(msg).split())
    try:
        tty = sys.stderr.isatty()
    except (AttributeError, ValueError):
        tty = False
    if tty or "err_console" in globals():   # rich's red on a terminal (or once loaded); else plain text
        __getattr__("err_console").print(f"[bold red]error:[/] {escape(line)}", soft_wrap=True)
    else:
        sys.stderr.write(f"error: {line}\n")
        sys.stderr.flush()
    raise _exit(code)


def _exit(code: int) -> BaseException:
    """The exit of :func:`fail`: ``typer.Exit`` under the Typer app (what every command raised), a plain
    ``SystemExit`` on the path that runs a command without Typer (:mod:`narrow_road.cli.plain`)."""
    typer = sys.modules.get("typer")
    return typer.Exit(code) if typer is not None else SystemExit(code)


FORCE_HELP = "overwrite even a shipped file or one of this command's inputs"


def guard_out(out, inputs=(), force: bool = False, what: str = "--out", folder: bool = False):
    """The command's ``--out`` checked by :func:`narrow_road.files.check_output`: one line and exit 2 if
    it would overwrite an input or a shipped file (without ``--force``) or is not a writable kind of path."""
    if out is None:
        return None
    try:
        check_output(out, [i for i in inputs if i is not None], force=force, what=what, folder=folder)
    except OutputError as e:
        fail(str(e))
    return out
