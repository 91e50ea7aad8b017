"""The machine-readable rows of the benchmarks: what ``scripts/bench_*.py --json [PATH]`` writes.

A bench adds :func:`add_arguments` to its parser (``--json [PATH]``: the rows as JSON to PATH, or to stdout
with the bench's own printout moved to stderr; ``--quick``: smaller sizes where a row takes over ~60 s), calls
:func:`row` once per result it prints, and runs its ``main`` through :func:`run`.  One document per run::

    {"schema": 1, "bench": "bench_scenario", "argv": [...], "commit": "81ff2ed", "dirty": false,
     "date": "2026-12-17T01:30:00+00:00", "quick": false, "seconds": 84.2, "cpus": 2,
     "load_start": [1.0, 1.1, 1.2], "load_end": [...], "rows": [ROW, ...]}

    ROW = {"id": "scenario.single.steps",      # stable across runs and sizes
           "what": "NarrowRoad-v0, one highway-env env, fixed action",
           "units": "env steps/s", "better": "higher" | "lower",
           "ours": 1700.0, "peer": 80.0, "peer_name": "two-way-v0",   # peer null: no comparison
           "ratio": 21.2,         # how many times better ours is: ours/peer (higher) or peer/ours (lower)
           "target": ">= 20000" | "ratio >= 0.5" | null,              # on ours, or on the ratio
           "load": 1.3,           # the 1-min load average when the row was measured
           "extra": {...}}

``scripts/speed_table.py`` runs benches in fresh processes, stores these documents and renders the README's
speed table from them.  ``commit`` is the checkout's HEAD (``dirty``: tracked files other than README.md and
benchmarks/ differ from it).
"""
from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

SCHEMA = 1
ROOT = Path(__file__).resolve().parents[1]
_ROWS: list[dict] = []
_STATE = {"quick": False}


def add_arguments(ap: argparse.ArgumentParser, quick: bool = True) -> None:
    """``--json [PATH]`` and (unless the bench has its own) ``--quick`` on a bench's parser."""
    ap.add_argument("--json", nargs="?", const="-", default=None, metavar="PATH",
                    help="also write the rows as JSON to PATH (no PATH: to stdout, the printout goes to stderr)")
    if quick:
        ap.add_argument("--quick", action="store_true",
                        help="smaller sizes where a row takes over ~60 s (the rows say what they measured)")


def quick() -> bool:
    """Whether this run was started with ``--quick``."""
    return _STATE["quick"]


def _num(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _clean(o):
    """``o`` with non-finite floats as None and numpy scalars as Python numbers (strict JSON)."""
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if hasattr(o, "item") and not isinstance(o, (str, bytes)):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def row(id: str, what: str, ours, units: str, *, peer=None, peer_name: str | None = None,
        better: str = "higher", target: str | None = None, **extra) -> dict:
    """Record one row (see the module doc); returns it.  ``better`` says which way ours is good."""
    if better not in ("higher", "lower"):
        raise ValueError(f"better must be 'higher' or 'lower', got {better!r}")
    ours, peer = _num(ours), _num(peer)
    ratio = None
    if ours is not None and peer is not None and ours > 0 and peer > 0:
        ratio = ours / peer if better == "higher" else peer / ours
    r = {"id": id, "what": what, "units": units, "better": better, "ours": ours, "peer": peer,
         "peer_name": peer_name if peer is not None else None, "ratio": ratio, "target": target,
         "load": os.getloadavg()[0], "extra": _clean(extra)}
    _ROWS.append(r)
    return r


def rows() -> list[dict]:
    return list(_ROWS)


def _git(*a: str) -> str | None:
    try:
        r = subprocess.run(["git", "-C", str(ROOT), *a], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def commit() -> tuple[str | None, bool]:
    """(HEAD's short id, whether tracked files other than README.md and benchmarks/ differ from it)."""
    head = _git("rev-parse", "--short=10", "HEAD")
    status = _git("status", "--porcelain", "--untracked-files=no", "--", ".", ":!README.md", ":!benchmarks")
    return head, bool(status)


def document(bench: str, argv: list[str], started: float, load_start, seconds: float) -> dict:
    head, dirty = commit()
    return {"schema": SCHEMA, "bench": bench, "argv": argv, "commit": head, "dirty": dirty,
            "date": _dt.datetime.fromtimestamp(started, _dt.timezone.utc).isoformat(timespec="seconds"),
            "quick": quick(), "seconds": round(seconds, 3), "cpus": os.cpu_count(),
            "load_start": list(load_start), "load_end": list(os.getloadavg()), "rows": rows()}


def run(main, bench: str | None = None, argv: list[str] | None = None):
    """Run a bench's ``main()`` and write its rows where ``--json`` says (its return value is returned)."""
    argv = sys.argv[1:] if argv is None else argv
    bench = bench or Path(sys.argv[0]).stem
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--json", nargs="?", const="-", default=None)
    pre.add_argument("--quick", action="store_true")
    known, _ = pre.parse_known_args(argv)
    if "-h" in argv or "--help" in argv:
        return main()
    _STATE["quick"] = known.quick
    _ROWS.clear()
    started, load_start, t0 = time.time(), os.getloadavg(), time.perf_counter()
    if known.json == "-":
        # the printout to stderr, at the file-descriptor level too (a child process that inherits stdout)
        sys.stdout.flush()
        saved = os.dup(1)
        os.dup2(2, 1)
        try:
            with contextlib.redirect_stdout(sys.stderr):
                out = main()
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)
    else:
        out = main()
    if not known.json:
        return out
    doc = document(bench, argv, started, load_start, time.perf_counter() - t0)
    text = json.dumps(doc, indent=1, allow_nan=False) + "\n"
    if known.json == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
    else:
        sys.path.insert(0, str(ROOT))
        from narrow_road.files import write_atomic
        write_atomic(known.json, text)
        print(f"{len(doc['rows'])} rows written to {known.json}", file=sys.stderr)
    return out
