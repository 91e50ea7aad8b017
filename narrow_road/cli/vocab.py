"""The one command-line vocabulary, shared by every command.

* the human side is ``--humans SPEC`` (repeatable where a command compares several); the old spellings
  ``--driver``, ``--human``, ``--population``, ``--player`` are hidden aliases for one release;
* agents are a repeatable ``--agent SPEC``; the comma-separated ``--agents`` is a hidden alias;
* the study export / dataset is a positional ``EXPORT`` (``--export`` a hidden alias), optional where a
  default exists (``$NARROW_ROAD_STUDY_EXPORT`` or ``../shared/data/seed-study/road-game-export.json``);
* outputs go where ``--out`` says; nothing shipped (the package, the repository's ``policies/``) and no
  input of the command is overwritten unless ``--force``;
* ``--json`` is a plain flag: the help shows no ``<bool>`` after a flag (:func:`plain_flags`).
"""
from __future__ import annotations

from pathlib import Path

from narrow_road.cli.common import fail, guard_out
from narrow_road.files import SHIPPED

# how the study writes states and moves (printed under tables that show them)
NOTATION = ("notation: a state 'a4 b1,a5 a1' is the agent's (blue) cell and the human's (red) cell, then their "
            "previous cells; row a is the road, row b the pull-over cells, columns 1..n from the agent's goal "
            "(a1) to the human's (an); a-9 = no previous cell (the first move).  Moves: left / right = advance "
            "(the agent drives left, the human right), stay, down = pull over, up = back onto the road.")
PACKAGE_DIR = Path(__file__).resolve().parents[1]
REPO_POLICIES = PACKAGE_DIR.parent / "policies"


def plain_flags() -> None:
    """Show flags (``--json``, ``--help``, ``--grid`` ...) without a value placeholder in the help: typer
    0.29 prints ``<bool>`` after every flag, which reads as ``--json true`` (then an error)."""
    import typer.core  # Typer (heavy at start-up): only where the Typer app is built
    core = typer.core
    if getattr(core.TyperOption, "_narrow_road_plain_flags", False):
        return
    original = getattr(core.TyperOption, "display_type_rich", None)
    if original is None:        # typer <= 0.28 (the pinned one) shows no placeholder after a flag
        return

    def display_type_rich(self, ctx):
        if self.is_flag and self.metavar is None:
            return None
        return original(self, ctx)

    core.TyperOption.display_type_rich = display_type_rich
    core.TyperOption._narrow_road_plain_flags = True


def one(name: str, value, **aliases):
    """``value`` of option ``name`` or of its one hidden alias given (``--driver`` for ``--humans``...);
    two different values are an error."""
    given = {f"--{k.replace('_', '-')}": v for k, v in aliases.items() if v is not None}
    if value is not None:
        for k, v in given.items():
            if v != value:
                fail(f"{name} and {k} (its old spelling) disagree: {value!r} vs {v!r}; give {name} only")
        return value
    if len(set(map(str, given.values()))) > 1:
        fail(f"{' and '.join(given)} (old spellings of {name}) disagree; give {name} only")
    return next(iter(given.values()), None)


def many(name: str, values, **aliases) -> list[str]:
    """A repeatable option's values plus its hidden aliases' (a list, or a comma-separated string for
    the old ``--agents a,b``), in order, without empty items."""
    out = [v for v in (values or []) if str(v).strip()]
    for v in aliases.values():
        if v is None:
            continue
        items = v if isinstance(v, (list, tuple)) else str(v).split(",")
        out += [s.strip() for s in items if str(s).strip()]
    return out


def export_path(positional: Path | None, option: Path | None = None, *, required: bool = True,
                what: str = "EXPORT") -> Path | None:
    """The EXPORT argument (or its hidden ``--export`` alias); without either the default study export
    (``$NARROW_ROAD_STUDY_EXPORT`` or ``../shared/data/seed-study/road-game-export.json``) when
    ``required``.  A missing file is a one-line error."""
    p = one(what, positional, export=option)
    if p is None:
        if not required:
            return None
        from narrow_road.data.study import default_export_path  # loads numpy (heavy for start-up): only when used
        p = default_export_path()
        if p is None:
            fail(f"no {what} given and no default study export found (set $NARROW_ROAD_STUDY_EXPORT or "
                 f"pass the export's path)")
    p = Path(p)
    if not p.exists():
        fail(f"{what} {p}: no such file")
    if p.is_dir():
        fail(f"{what} {p} is a folder; give the export's .json (or a .jsonl / .parquet dataset)")
    return p


def shipped(path: Path) -> bool:
    """True for a path inside the installed package or the repository's ``policies/``."""
    try:
        r = Path(path).resolve()
    except OSError:
        return False
    return any(r.is_relative_to(root.resolve()) for root in SHIPPED)


def check_out(out: Path | None, *, force: bool = False, inputs=(), option: str = "--out",
              folder: bool = False) -> Path | None:
    """Refuse an output that is a shipped file or one of the command's inputs (unless ``force``): the one
    guard, :func:`narrow_road.cli.common.guard_out` (:func:`narrow_road.files.check_output`)."""
    return guard_out(None if out is None else Path(out), list(inputs), force, what=option, folder=folder)


def unused(mode: str, **given) -> None:
    """Options a mode does not use, given anyway: one error naming them."""
    bad = [f"--{k.replace('_', '-')}" for k, v in given.items() if v is not None and v is not False]
    if bad:
        fail(f"{', '.join(bad)} {'does' if len(bad) == 1 else 'do'} not apply {mode}")


def hidden(default=None, *decls: str):
    """A hidden option (an old spelling kept for one release)."""
    import typer  # Typer (heavy at start-up): only where a Typer command is declared
    return typer.Option(default, *decls, hidden=True)


__all__ = ["NOTATION", "plain_flags", "one", "many", "export_path", "check_out", "shipped", "unused", "hidden"]
