"""The default planning agents solved ahead of time, used only when they are exactly what would be solved now.

``narrow-road evaluate --agent sarl`` used to spend most of its start-up importing ``scipy.sparse`` (0.3-0.6 s
CPU: scipy's array-API shim touches every lazy numpy submodule) and reading the study export (0.13 s) to
build and solve an MDP of 492 states in a few milliseconds.  ``planned_agents.npz`` next to this module
holds, for each name of :data:`narrow_road.planning.agents.PLANNED` with its default options on the study's
board (``GridConfig()``, ``reward="paper"``, the default gamma, the default model), the solved Q and V of
the running states, their keys and cells, the start state and beta - and what they were computed from:

* the SHA-256 of the study export's bytes the default model and sarl's beta were fitted on, and
* a fingerprint of the source of the code that computes them (:data:`SOURCES`).

:func:`shipped_policy` returns the shipped solution only when the export found now
(:func:`narrow_road.data.study.default_export_path`) has exactly those bytes and the code exactly that
source; anything else (another export, none, edited code, other options) solves as before.  The
policy's ``mdp`` and ``solution`` are rebuilt on first use (the same build and solve as without the
file).  ``python scripts/ship_planned.py`` writes the file; ``tests/test_planning_shipped.py`` recomputes
every entry and checks it is identical, and fails (with that command) when the file is stale.
"""
from __future__ import annotations

import hashlib
import io
from pathlib import Path

import numpy as np

from narrow_road.data.study import default_export_path
from narrow_road.files import atomic_writer, source_fingerprint
from narrow_road.grid.rules import GridConfig
from narrow_road.planning.policy import SolvedPolicy

PATH = Path(__file__).with_name("planned_agents.npz")
# the modules whose code decides the default planned agents' tables (the export reader, the Laplace fit,
# beta, the MDP builder and solver, the policy's fields, the rules and the state index)
SOURCES = ("data/study.py", "data/records.py", "humans/laplace.py", "planning/agents.py", "planning/beta.py",
           "planning/build.py", "planning/mdp.py", "planning/policy.py", "grid/rules.py", "grid/states.py")
FIELDS = ("keys", "Q", "V", "a", "h", "ap", "hp")
_LOADED: dict = {}


def code_fingerprint() -> str:
    """SHA-256 over the source of :data:`SOURCES` (:func:`narrow_road.files.source_fingerprint`)."""
    return source_fingerprint(SOURCES)


def file_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class _Members:
    """The shipped file's arrays, each read (and decompressed) on first use: a short command uses two or
    three of its 47 (what one or two agents need)."""

    def __init__(self, data: bytes):
        self._z = np.load(io.BytesIO(data), allow_pickle=False)     # in memory: no file is kept open
        self._read: dict = {}

    def __contains__(self, key: str) -> bool:
        return key in self._z.files

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._read:
            self._read[key] = self._z[key]
        return self._read[key]

    def get(self, key: str, default=None):
        return self[key] if key in self else default


def _load() -> _Members | None:
    """The shipped file's contents, or None when it is missing or does not match the export and code now."""
    if "data" in _LOADED:
        return _LOADED["data"]
    out = None
    export = default_export_path()
    if export is not None and PATH.is_file():
        try:
            d = _Members(PATH.read_bytes())
            ok = (str(d.get("export_sha256")) == file_sha256(export) and str(d.get("code")) == code_fingerprint())
        except (OSError, ValueError, KeyError):      # unreadable or damaged: solved as before
            ok = False
        if ok:
            out = d
    _LOADED["data"] = out
    return out


def shipped_policy(cfg, name: str, velocity: bool, gamma, reward: str, rebuild):
    """The shipped SolvedPolicy of the PLANNED entry ``name`` (the caller matched its velocity and beta) for
    these options (see module doc), or None.  ``rebuild()`` -> (mdp, solution): what ``.mdp`` and
    ``.solution`` of the policy are built from on first use (the normal build and solve)."""
    if cfg != GridConfig() or gamma is not None or reward != "paper":
        return None
    key = ("policy", name)
    if key in _LOADED:
        return _LOADED[key]
    d = _load()
    if d is None or f"{name}.Q" not in d:
        return None
    try:
        f = {k: d[f"{name}.{k}"] for k in FIELDS + ("start_value", "beta")}
    except (OSError, ValueError, KeyError):          # a damaged member: solved as before
        return None
    pol = SolvedPolicy.from_tables(cfg, velocity, f["keys"], f["Q"], f["V"], (f["a"], f["h"], f["ap"], f["hp"]),
                                   start_value=float(f["start_value"]), rebuild=rebuild, name=name)
    pol.beta = float(f["beta"])
    _LOADED[key] = pol
    return pol


def clear_cache() -> None:
    _LOADED.clear()


def tables(pol) -> dict:
    """The arrays :func:`write` stores for one solved policy (what a shipped entry must equal)."""
    a, h, ap, hp = pol.mdp.info["cells"]
    return {"keys": pol.keys, "Q": pol.Q, "V": pol.V, "a": a, "h": h, "ap": ap, "hp": hp,
            "start_value": np.float64(pol.start_value), "beta": np.float64(pol.beta)}


def contents(solved: dict, export: Path) -> dict:
    """What the file stores: each ``name -> SolvedPolicy`` (solved the normal way from ``export``) with the
    export's hash and the code's fingerprint."""
    out = {"export_sha256": np.str_(file_sha256(export)), "code": np.str_(code_fingerprint())}
    for name, pol in solved.items():
        for k, v in tables(pol).items():
            out[f"{name}.{k}"] = np.asarray(v)
    return out


def write(solved: dict, export: Path, path: Path = PATH) -> Path:
    """Write :func:`contents` to ``path`` atomically."""
    d = contents(solved, export)
    with atomic_writer(path, "wb") as f:
        np.savez_compressed(f, **d)
    clear_cache()
    return Path(path)


__all__ = ["PATH", "SOURCES", "shipped_policy", "code_fingerprint", "contents", "write", "tables", "clear_cache"]
