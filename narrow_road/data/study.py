"""Reader for the study's web-game export (a Firebase realtime-database JSON export).

Layout (see ``../shared/data/seed-study/README.md``): ``all-games`` maps a game id to an entry with
``behavior``, ``log`` (a Firebase array: element 0 is ``null``, then
``{"red": "from: a3, action: right", "blue": "from: a5, action: left"}`` per move, positions before
the move), ``redScore`` (human) / ``blueScore`` (agent), ``steps``, ``win`` and survey answers; every
other top-level key holding a ``{key: label}`` object is an agent's policy table
(``"<blue> <red>,<prev blue> <prev red>" -> blue's action``).  An entry may name its board with
``"n"`` and ``"bays"`` (``narrow-road study export`` writes them for a board other than 2 x 6); each game
is read and replayed on its own board, the others on the reader's ``cfg`` (default 2 x 6).

:func:`read_export` validates every game entry and keeps the good ones as
:class:`~narrow_road.data.records.GameRecord`; every other entry is reported as a
:class:`~narrow_road.data.records.Skipped` with its id and reason ("no log", "no score",
"unparseable move", a position that does not follow, an illegal action, ...).  It never raises on a
bad entry; only a file that is not an export at all raises :class:`ExportError`.

Unscored games: sessions abandoned after some moves have a (partial) log but no score.  By default
(``unscored="keep"``) they are kept as records with ``agent_score = human_score = None`` and
``outcome = None`` (``extra["partial"] = True``), so a human model can use their moves when asked,
and they are also listed in :attr:`StudyExport.unscored`; everything that uses scores
(:meth:`Dataset.scored`, replay conformance, model fitting) ignores them.  With ``unscored="skip"``
they become Skipped entries with the reason "no score".  Their logs are validated like any other.

Outcome: a scored record's ``outcome`` is the one the web game logged, read from the human's score
(see :func:`logged_outcome`; the ``win`` flag is kept in ``extra`` but is true for two collisions on
the human's destination cell); if the score says neither, the replayed outcome with
``extra["outcome_source"] = "replay"``.
"""
from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from narrow_road.data import safejson
from narrow_road.data.records import Dataset, GameRecord, Skipped
from narrow_road.data.validate import check_log, check_logs
from narrow_road.grid.rules import (
    AGENT, HUMAN, NONE, OUTCOME_NAMES, RUNNING, GameConfigError, GridConfig, parse_action, parse_cell,
)

ENV_VAR = "NARROW_ROAD_STUDY_EXPORT"
DEFAULT_RELATIVE = Path("..") / "shared" / "data" / "seed-study" / "road-game-export.json"
GAMES_KEY = "all-games"
MAX_N = 100          # the widest board an export may name (its move tables grow as n squared)
SURVEY_SUFFIX = "_value"
EXTRA_FIELDS = ("drivinglicense", "win", "steps", "answer-the-quiz", "press-the-read-instructions-button")

_MOVE = re.compile(r"^\s*from:\s*(\S+?)\s*,\s*action:\s*(\S+)\s*$")


class ExportError(ValueError):
    """The file is not a study export at all; the message names the file and what is wrong."""


class _Bad(Exception):
    """An entry that cannot be kept (internal: becomes a Skipped)."""


@dataclass
class StudyExport:
    """A read export: the kept games, the agents' tables, and what was skipped and why."""

    dataset: Dataset
    tables: dict[str, dict[str, str]]
    skipped: list[Skipped]
    path: str = ""
    unscored: list[Skipped] = field(default_factory=list)   # kept, but without a score
    ignored_keys: list[str] = field(default_factory=list)    # top-level keys that are neither

    @property
    def games(self) -> list[GameRecord]:
        return self.dataset.games


def default_export_path() -> Path | None:
    """``$NARROW_ROAD_STUDY_EXPORT``, else ``../shared/data/seed-study/road-game-export.json``
    relative to the current folder, then relative to the repository root; None if none exists.
    A set variable is taken as meant: if it names no file the answer is None, not a fallback."""
    env = os.environ.get(ENV_VAR)
    if env:
        p = Path(env)
        return p if p.is_file() else None
    repo_root = Path(__file__).resolve().parents[2]
    for base in (Path.cwd(), repo_root):
        p = base / DEFAULT_RELATIVE
        if p.is_file():
            return p.resolve()
    return None


# ---- one entry ----------------------------------------------------------------------------

MAX_MOVES = 10_000      # a game on the study's board ends within max_steps; a longer log is not a game


def _number(entry: dict, key: str):
    v = entry.get(key)
    if v is None:
        return None
    try:
        ok = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
    except OverflowError:
        ok = False
    if not ok:
        raise _Bad(f"{key} is not a finite number (got {str(v)[:40]!r})")
    return float(v)


def _firebase_list(log, what: str) -> list:
    """A Firebase array: a list whose element 0 is null, or an object keyed "1", "2", ..."""
    if isinstance(log, dict):
        if len(log) > MAX_MOVES:
            raise _Bad(f"{what} has {len(log)} moves (more than {MAX_MOVES})")
        idx = {}
        for k, v in log.items():
            if not (isinstance(k, str) and k.isascii() and k.isdigit() and len(k) <= 6):
                raise _Bad(f"{what} is an object with a key that is not a move number ({k[:20]!r})")
            idx[int(k)] = v
        if not idx:
            return []
        if 0 in idx and idx[0] is not None:
            raise _Bad(f"{what} has a move 0 (moves are numbered from 1)")
        count = len(idx) - (0 in idx)
        for i in range(1, count + 1):   # keys 1..count: anything else leaves a gap (and no 10^9 list)
            if i not in idx:
                raise _Bad(f"{what} has no move {i}")
        return [idx[i] for i in range(1, count + 1)]
    if not isinstance(log, list):
        raise _Bad(f"{what} is not a list (got {type(log).__name__})")
    if len(log) > MAX_MOVES:
        raise _Bad(f"{what} has {len(log)} moves (more than {MAX_MOVES})")
    moves = log[1:] if log and log[0] is None else list(log)
    return moves


def _parse_move(cfg: GridConfig, k: int, move) -> tuple[int, int, int, int]:
    if not isinstance(move, dict):
        raise _Bad(f"unparseable move {k}: expected an object with 'red' and 'blue', got {move!r}")
    out = []
    for colour, side in (("blue", AGENT), ("red", HUMAN)):
        text = move.get(colour)
        if not isinstance(text, str):
            raise _Bad(f"unparseable move {k}: no {colour} move (got {text!r})")
        m = _MOVE.match(text)
        if not m:
            raise _Bad(f"unparseable move {k}: {colour} {text!r} (expected 'from: a3, action: right')")
        try:
            cell = parse_cell(cfg, m.group(1))
            if cell == NONE:
                raise ValueError(f"cell {m.group(1)!r} is the no-position placeholder")
            act = parse_action(side, m.group(2))
        except ValueError as e:
            raise _Bad(f"unparseable move {k}: {colour} {text!r}: {e}") from None
        out += [cell, act]
    return out[0], out[2], out[1], out[3]


def logged_outcome(cfg: GridConfig, human_score: float, steps: int, win) -> str | None:
    """The outcome the web game logged, read from the human's score: ``steps * step + arrival``
    is an arrival, ``steps * step + collision`` a collision.  The ``win`` flag only says whether the
    human reached its destination: the web game sets it true when the human drives into an agent
    waiting on that destination (game-0150, game-0296: a collision), so it is the fallback only
    when the score is neither.  None if neither says."""
    base = steps * cfg.step
    if math.isclose(human_score, base + cfg.arrival):
        return "arrived"
    if math.isclose(human_score, base + cfg.collision):
        return "collision"
    if isinstance(win, bool):
        return "arrived" if win else "collision"
    return None


def _replayed_outcome(state, b: int) -> str | None:
    return None if state.outcome[b] == RUNNING else OUTCOME_NAMES[state.outcome[b]]


def parse_entry(cfg: GridConfig, game_id: str, entry, *, unscored: str = "keep", check: bool = True) -> GameRecord:
    """One ``all-games`` entry -> GameRecord; raises _Bad(reason) if it cannot be kept.
    ``check=False`` leaves replaying the log to the caller (:func:`read_export` replays all entries
    at once), including the replayed outcome of a record marked ``extra["outcome_source"]``."""
    if not isinstance(entry, dict):
        raise _Bad(f"entry is not an object (got {type(entry).__name__})")
    dup = _first_duplicate(entry)
    if dup is not None:
        raise _Bad(f"duplicate key {dup!r} in the entry (which one is meant is unknowable)")
    behavior = entry.get("behavior")
    if behavior is not None and not isinstance(behavior, str):
        raise _Bad(f"behavior is not a string (got {behavior!r})")
    log = entry.get("log")
    moves = [] if log is None else _firebase_list(log, "log")
    if not moves:
        raise _Bad("no log")
    red, blue = _number(entry, "redScore"), _number(entry, "blueScore")
    if red is None or blue is None:
        if red is not None or blue is not None:
            raise _Bad(f"no score: only {'redScore' if red is not None else 'blueScore'} is present")
        if unscored != "keep":
            raise _Bad("no score")
    parsed = [_parse_move(cfg, k + 1, m) for k, m in enumerate(moves)]
    ac, hc, aa, ha = (np.array(x, dtype=np.int64) for x in zip(*parsed))
    state = None
    if check:
        state, reason = check_log(cfg, ac, hc, aa, ha)
        if reason:
            raise _Bad(reason)

    survey, extra = {}, {}
    for key, v in entry.items():
        if key.endswith(SURVEY_SUFFIX):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                extra.setdefault("invalid_survey", {})[key] = v
            else:
                survey[key] = float(v)
    for key in EXTRA_FIELDS:
        if key in entry:
            extra[key] = entry[key]
    outcome = None
    if red is not None:
        outcome = logged_outcome(cfg, red, len(moves), entry.get("win"))
        if outcome is None:
            extra["outcome_source"] = "replay"
            outcome = None if state is None else _replayed_outcome(state, 0)
    else:
        extra["partial"] = True
    return GameRecord(game_id=str(game_id), behavior=behavior, agent_cells=ac, human_cells=hc,
                      agent_actions=aa, human_actions=ha, agent_score=blue, human_score=red,
                      outcome=outcome, n=cfg.n, bays=cfg.bays, survey=survey, extra=extra)


# ---- the file -----------------------------------------------------------------------------

def _load_json(path: Path):
    try:
        return safejson.load_file(path, "study export JSON file", duplicates="keep")
    except safejson.JSONFileError as e:
        raise ExportError(str(e)) from None


def _first_duplicate(o):
    """The first key repeated inside ``o`` (any depth), or None."""
    stack = [o]
    while stack:
        x = stack.pop()
        if isinstance(x, dict):
            if getattr(x, "duplicates", None):
                return x.duplicates[0][0]
            stack.extend(x.values())
        elif isinstance(x, list):
            stack.extend(x)
    return None


def _is_table(v) -> bool:
    return isinstance(v, dict) and bool(v) and all(isinstance(k, str) and isinstance(x, str)
                                                   for k, x in v.items())


def entry_board(cfg: GridConfig, entry) -> GridConfig:
    """The board a game was played on: the entry's own ``n`` / ``bays`` fields (written by
    ``narrow-road study export`` for a board other than the web game's 2 x 6 with a pull-over cell in
    every column), else ``cfg``'s board.  Rewards and the move cap are always ``cfg``'s."""
    if not isinstance(entry, dict) or ("n" not in entry and "bays" not in entry):
        return cfg
    n, bays = entry.get("n", cfg.n), entry.get("bays")
    if isinstance(n, bool) or not isinstance(n, int) or not 3 <= n <= MAX_N:
        raise _Bad(f"board: n must be a whole number of columns in 3..{MAX_N} (got {n!r})")
    if bays is not None and (not isinstance(bays, list)
                             or any(isinstance(b, bool) or not isinstance(b, int) for b in bays)):
        raise _Bad(f"board: bays is not a list of column numbers (got {bays!r})")
    try:
        return cfg.with_(n=n, bays=tuple(bays) if bays is not None else None)
    except GameConfigError as e:
        raise _Bad(f"board: {e}") from None


def read_export(path, cfg: GridConfig | None = None, *, unscored: str = "keep") -> StudyExport:
    """Read a study export: validated games, the agents' tables, skipped entries with reasons.

    A game is read on its entry's board (``n`` / ``bays`` fields, see :func:`entry_board`), else on
    ``cfg``'s (default: the study's 2 x 6 board); each board's games are replayed on that board."""
    if unscored not in ("keep", "skip"):
        raise ValueError(f"unscored must be 'keep' or 'skip', got {unscored!r}")
    cfg = cfg or GridConfig()
    path = Path(path)
    doc = _load_json(path)
    if not isinstance(doc, dict):
        raise ExportError(f"{path}: top level is a JSON {type(doc).__name__}, expected an object "
                          f"with an '{GAMES_KEY}' key (a study export)")
    if GAMES_KEY not in doc:
        keys = ", ".join(list(doc)[:8]) or "none"
        raise ExportError(f"{path}: no '{GAMES_KEY}' key, so not a study export (top-level keys: {keys})")
    # two 'all-games' keys: the games of both are read (a later copy of a game id is skipped below)
    blocks = [doc[GAMES_KEY]] + [v for k, v in getattr(doc, "duplicates", []) if k == GAMES_KEY]
    items = []
    for games in blocks:
        if isinstance(games, list):        # Firebase writes an object with numeric keys as an array
            items += [(str(i), g) for i, g in enumerate(games) if g is not None]
        elif isinstance(games, dict):
            items += list(games.items()) + list(getattr(games, "duplicates", []))
        else:
            raise ExportError(f"{path}: '{GAMES_KEY}' is a JSON {type(games).__name__}, expected an "
                              "object of game entries")

    boards: dict[GridConfig, list[tuple[int, GameRecord]]] = {}
    skipped = []
    seen: set[str] = set()
    for k, (gid, entry) in enumerate(items):
        if str(gid) in seen:
            skipped.append(Skipped(str(gid), "duplicate game id: an earlier entry with this id is kept"))
            continue
        seen.add(str(gid))
        try:
            board = entry_board(cfg, entry)
            boards.setdefault(board, []).append((k, parse_entry(board, gid, entry, unscored=unscored,
                                                                check=False)))
        except _Bad as e:
            skipped.append(Skipped(str(gid), str(e)))
    kept: list[tuple[int, GameRecord]] = []
    for board, parsed in boards.items():          # every board's logs replayed at once, on that board
        state, reasons = check_logs(board, [(g.agent_cells, g.human_cells, g.agent_actions, g.human_actions)
                                            for _, g in parsed])
        for b, ((k, rec), reason) in enumerate(zip(parsed, reasons)):
            if reason:
                skipped.append(Skipped(rec.game_id, reason))
                continue
            if rec.extra.get("outcome_source") == "replay":
                rec.outcome = _replayed_outcome(state, b)
            kept.append((k, rec))
    records, partial = [], []
    for _, rec in sorted(kept, key=lambda x: x[0]):
        records.append(rec)
        if not rec.scored:
            partial.append(Skipped(rec.game_id, f"no score: partial log of {rec.steps} moves kept "
                                                "as an unscored record"))
    order = {str(gid): i for i, (gid, _) in enumerate(items)}
    skipped.sort(key=lambda s: order.get(s.game_id, -1))
    tables, ignored = {}, []
    for key, v in doc.items():
        if key == GAMES_KEY:
            continue
        (tables.__setitem__(key, dict(v)) if _is_table(v) and _first_duplicate(v) is None
         else ignored.append(key))
    ignored += [k for k, _ in getattr(doc, "duplicates", []) if k != GAMES_KEY]
    ds = Dataset(records, skipped, source=str(path))
    return StudyExport(dataset=ds, tables=tables, skipped=skipped, path=str(path),
                       unscored=partial, ignored_keys=ignored)


def read_study_dataset(path=None, cfg: GridConfig | None = None) -> Dataset:
    """Convenience: the Dataset of an export (default: :func:`default_export_path`)."""
    path = path or default_export_path()
    if path is None:
        raise ExportError(f"no study export found (set {ENV_VAR} or put it at {DEFAULT_RELATIVE})")
    return read_export(path, cfg).dataset
