"""The ``narrow-road`` command line.  Each topic module adds its commands to :data:`app`
(:mod:`narrow_road.cli.app`), imported only when one of its commands runs (:func:`load_all` imports them all).

Every command prints a readable table by default and machine-readable JSON with ``--json``.
"""
from __future__ import annotations

import errno
import os
import sys
import types

from narrow_road import __version__
from narrow_road.cli.commands import COMMANDS, set_topic_loader, top_help  # noqa: F401  (COMMANDS re-exported)
from narrow_road.cli.plain import parse as parse_plain, run as run_plain
from narrow_road.cli.topics import load_topic
from narrow_road.files import check_writable

set_topic_loader(load_topic)


class _Cli(types.ModuleType):
    """This package, whose ``app`` is the Typer app of :mod:`narrow_road.cli.app` (as ``from narrow_road.cli
    import app`` always gave), imported on first use: Typer, click and rich cost 0.2-0.5 s that ``narrow-road
    --help`` does not need (:func:`main` prints it from :mod:`narrow_road.cli.commands`).  The import system
    binds a loaded submodule on its package (``narrow_road.cli.app`` = the module); the setter keeps the
    app instead (the module class is the documented way to customise a module's attributes)."""

    @property
    def app(self):
        from narrow_road.cli.app import app  # Typer, click and rich (heavy at start-up): only when used
        return app

    @app.setter
    def app(self, value):
        if not isinstance(value, types.ModuleType):
            raise AttributeError("narrow_road.cli.app is the command line's Typer app")


def load_all() -> None:
    """Import every topic module (the whole command line registered on the Typer app)."""
    from narrow_road.cli.app import load_all as _load_all  # Typer, click and rich: only when used
    _load_all()


sys.modules[__name__].__class__ = _Cli

DEBUG_ENV = "NARROW_ROAD_DEBUG"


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
    """Why ``--out value`` cannot be written, or None (:func:`narrow_road.files.check_writable`)."""
    return check_writable(value)


def _one_line(e: BaseException) -> str:
    msg = " ".join(str(e).split()) or type(e).__name__
    return msg if len(msg) <= 400 else msg[:397] + "..."


def _run_plain(command: str, values: dict) -> None:
    """Run a plain call as the Typer app would: a broken pipe on stdout exits 1 quietly (click's way); a
    ``typer.Exit`` (should a command's module have loaded Typer after all) exits with its code."""
    try:
        run_plain(command, values)
    except OSError as e:
        if e.errno != errno.EPIPE:
            raise
        sys.stdout = open(os.devnull, "w")      # nothing more reaches the closed pipe (no error at exit)
        sys.exit(1)
    except Exception as e:
        code = getattr(e, "exit_code", None)
        if type(e).__module__.startswith("typer") and isinstance(code, int):
            sys.exit(code)
        raise


_plain_done = False     # a plain command (cli/plain.py) ran to its end in this process (see entry)


def entry() -> None:
    """The ``narrow-road`` console script and ``python -m narrow_road.cli``: :func:`main`, then - after a
    plain command (:mod:`narrow_road.cli.plain`: ``evaluate``) that ran to its end - the end of the process
    without the interpreter's teardown.  Freeing every module and object once numpy is loaded costs 30-45 ms
    of CPU (``python -c 'import numpy'`` spends 35 ms after its last line), a tenth of a short ``evaluate``.
    Nothing is skipped that a command's output needs: stdout and stderr are flushed, the ``atexit``
    handlers run (weakref finalizers, logging, multiprocessing, Ray), and the exit code is main's (0).  Any
    other end - an error, ``sys.exit``, a Typer command, a flush that fails, a thread still running - ends
    the ordinary way.  Tests calling :func:`main` in their own process are unaffected."""
    main()
    _end_now()


def _end_now() -> None:
    """``os._exit(0)`` after a plain command, once its output is flushed and the atexit handlers have run;
    returns (the interpreter then ends as usual) when that is not certainly safe."""
    if not _plain_done:
        return
    threading = sys.modules.get("threading")
    if threading is not None and (threading.active_count() > 1 or threading.current_thread()
                                  is not threading.main_thread()):
        return                  # the interpreter waits for non-daemon threads: leave it to do so
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except BaseException:       # noqa: BLE001 - e.g. a closed pipe: the interpreter reports it as before
        return
    import atexit
    atexit._run_exitfuncs()     # (what the interpreter would run; it clears them)
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except BaseException:       # noqa: BLE001
        return
    os._exit(0)


def main(argv: list[str] | None = None):  # console script entry point (through entry)
    """Run the CLI: any error is one ``error: ...`` line on stderr and a non-zero exit, never a traceback
    (set NARROW_ROAD_DEBUG=1 to see it); an --out that cannot be written stops before the work."""
    global _plain_done
    _plain_done = False
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv in ([], ["--help"]):        # the top-level help from the command table, without Typer
        sys.stdout.write(top_help())
        sys.exit(0 if argv else 2)      # (no arguments: Typer's usage-error code, as before)
    if argv == ["--version"]:
        sys.stdout.write(f"narrow-road {__version__}\n")
        sys.exit(0)
    debug = os.environ.get(DEBUG_ENV, "") not in ("", "0")
    for v in _out_args(argv):
        why = preflight_out(v)
        if why:
            sys.stderr.write(f"error: {why}\n")
            sys.exit(2)
    plain = parse_plain(argv)      # a plain call of a command that runs without Typer (cli/plain.py), or None
    try:
        if plain is not None:
            _run_plain(*plain)
            _plain_done = True
        else:
            from narrow_road.cli.app import app  # Typer, click and rich (heavy at start-up): every other call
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
