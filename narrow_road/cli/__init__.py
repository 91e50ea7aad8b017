"""The ``narrow-road`` command line.  Each topic module adds its commands to :data:`app`.

Every command prints a readable table by default and machine-readable JSON with ``--json``.
"""
from __future__ import annotations

import importlib
import os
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


DEBUG_ENV = "NARROW_ROAD_DEBUG"
MIN_FREE_BYTES = 64 * 2**20      # refuse to start work whose --out sits on a (nearly) full disk


def _out_args(argv: list[str]) -> list[str]:
    """The values given to --out / -o on the command line (checked before any work starts)."""
    vals = []
    for i, a in enumerate(argv):
        if a in ("--out", "-o") and i + 1 < len(argv):
            vals.append(argv[i + 1])
        elif a.startswith("--out="):
            vals.append(a.split("=", 1)[1])
    return vals


def preflight_out(value: str) -> str | None:
    """Why ``--out value`` cannot be written (a read-only or missing-permission folder, a full disk), or
    None.  Tried with a real temporary file in the nearest existing folder, so root and read-only mounts
    are judged right; nothing is left behind."""
    import errno
    import shutil
    import tempfile
    from pathlib import Path
    p = Path(value).expanduser()
    target = p if p.is_dir() else p.parent
    probe = target
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        return f"--out {value}: {probe} is not a folder"
    try:
        fd, tmp = tempfile.mkstemp(dir=probe, prefix=".narrow-road-probe.")
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        why = "read-only file system" if e.errno == errno.EROFS else (e.strerror or str(e)).lower()
        return f"--out {value}: cannot write in {probe} ({why}); nothing was run"
    try:
        free = shutil.disk_usage(probe).free
    except OSError:
        return None
    if free < MIN_FREE_BYTES:
        return (f"--out {value}: only {free / 2**20:.1f} MB free on the disk of {probe} (at least "
                f"{MIN_FREE_BYTES // 2**20} MB needed); nothing was run")
    return None


def _one_line(e: BaseException) -> str:
    msg = " ".join(str(e).split()) or type(e).__name__
    return msg if len(msg) <= 400 else msg[:397] + "..."


def main(argv: list[str] | None = None):  # console script entry point
    """Run the CLI: any error is one ``error: ...`` line on stderr and a non-zero exit, never a traceback
    (set NARROW_ROAD_DEBUG=1 to see it); an --out that cannot be written stops before the work."""
    import errno
    import sys
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = os.environ.get(DEBUG_ENV, "") not in ("", "0")
    for v in _out_args(argv):
        why = preflight_out(v)
        if why:
            sys.stderr.write(f"error: {why}\n")
            sys.exit(2)
    try:
        app(args=argv, prog_name="narrow-road")
    except SystemExit:
        raise
    except BaseException as e:  # noqa: BLE001 - the last line of defence: one line, no traceback
        if debug:
            raise
        if isinstance(e, KeyboardInterrupt):
            sys.stderr.write("error: interrupted\n")
            sys.exit(130)
        if isinstance(e, MemoryError):
            msg = "out of memory (try fewer --episodes or a smaller board)"
        elif isinstance(e, OSError) and e.errno == errno.ENOSPC:
            msg = f"no space left on the disk ({_one_line(e)})"
        elif isinstance(e, (OSError, ValueError)):
            msg = _one_line(e)
        else:
            msg = (f"{type(e).__name__}: {_one_line(e)} (an unexpected error - please report it; "
                   f"{DEBUG_ENV}=1 shows the traceback)")
        sys.stderr.write(f"error: {msg}\n")
        sys.exit(1)
