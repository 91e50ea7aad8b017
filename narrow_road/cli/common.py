"""Shared helpers of the CLI: JSON output, tables, errors, atomic writes."""
from __future__ import annotations

import json
import os
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from narrow_road.data import safejson

def _width(stream) -> int | None:
    """$COLUMNS if set, else the terminal's width, else 160 for logs and pipes (rich would use 80)."""
    cols = os.environ.get("COLUMNS", "")
    if cols.isdigit():
        return int(cols)
    try:
        return None if stream.isatty() else 160
    except (AttributeError, ValueError):
        return 160


console = Console(width=_width(sys.stdout))
err_console = Console(stderr=True, width=_width(sys.stderr))


def _default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if hasattr(o, "__dataclass_fields__"):
        return {k: getattr(o, k) for k in o.__dataclass_fields__}
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def to_json(obj) -> str:
    """Strict JSON: NaN and infinities are written as null."""
    return json.dumps(safejson.strict(obj, _default), default=_default, indent=2, allow_nan=False)


def print_json(obj) -> None:
    sys.stdout.write(to_json(obj) + "\n")


def table(title: str, columns: list[str], rows: list[list]) -> Table:
    """A rich table of plain text: cells, headers and title are escaped (a ``[s]`` unit or a game id
    ``[/]`` is text, not markup) and fold onto more lines when the terminal is narrow (never cropped)."""
    from rich.markup import escape
    t = Table(title=escape(str(title)))
    for c in columns:
        t.add_column(escape(str(c)), overflow="fold")
    for r in rows:
        t.add_row(*[escape(f"{v:.2f}" if isinstance(v, float) else str(v)) for v in r])
    return t


def fail(msg: str, code: int = 2):
    """One ``error: ...`` line on stderr (the message escaped: it often quotes user input) and exit."""
    err_console.print(f"[bold red]error:[/] {escape(' '.join(str(msg).split()))}", soft_wrap=True)
    raise typer.Exit(code)


@contextmanager
def atomic_writer(path: str | Path, mode: str = "w"):
    """Open a file to be written atomically: the writes go to a temporary file in the same folder, which
    replaces ``path`` only when the ``with`` block ends without an error (else it is removed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as f:
            yield f
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_atomic(path: str | Path, data: str | bytes) -> Path:
    """Write a file atomically: a temporary file in the same folder, then rename."""
    with atomic_writer(path, "wb" if isinstance(data, bytes) else "w") as f:
        f.write(data)
    return Path(path)
