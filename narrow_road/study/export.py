"""A study database -> the study's own export format, or the toolkit's dataset (.jsonl / .parquet).

The export has the layout of the original web game's export (see
``../shared/data/seed-study/README.md`` and :mod:`narrow_road.data.study`): ``all-games`` maps a game
id to ``behavior`` (the agent SPEC), ``log`` (``[null, {"red": "from: a1, action: right", "blue":
...}, ...]``, positions before each move), ``redScore`` / ``blueScore`` / ``steps`` / ``win`` for a
finished game (``win`` is left out after a timeout, which is neither), the survey answers
``*_value``, ``drivinglicense``, ``answer-the-quiz``, ``press-the-read-instructions-button``; then one
top-level table per deterministic agent (its action in each of the study's table states, as the study
shipped its agents).  A game that was left before its end has no score and ``"partial": true``: the
readers keep its moves as an unscored record.  Our own fields, which the readers pass over: ``status``,
``participant`` (the salted hash), ``started`` / ``finished`` (UTC ISO times), ``think_ms`` (per move),
``timed_out`` (moves whose time limit ran out), and a ``narrow_road`` key with the study's settings.

Boards: a game on a board other than the web game's 2 x 6 with a pull-over cell in every column carries
``"n"`` and ``"bays"`` (study column numbers 1..n, or null for every column) in its entry;
:func:`narrow_road.data.study.read_export` reads each game on its own board (entries without them, such as
every game of the original study, on the 2 x 6 board), so ``replay`` / ``fit`` read any study's export.
"""
from __future__ import annotations

import datetime as dt
import json
from pathlib import Path

import numpy as np
from sqlalchemy import select
from sqlalchemy.engine import Engine

from narrow_road.agents.table import TableError, table_from_policy
from narrow_road.data.io import write_dataset
from narrow_road.data.records import Dataset, Skipped
from narrow_road.data.study import GAMES_KEY, _Bad, entry_board, parse_entry
from narrow_road.files import write_atomic
from narrow_road.grid.rules import AGENT, HUMAN, OUTCOME_NAMES, GridConfig, action_label, cell_name
from narrow_road.registry import SpecError, make_agent
from narrow_road.study import db

DATASET_SUFFIXES = (".jsonl", ".parquet")


class ExportError(ValueError):
    """The export cannot be written (bad --out name, unreadable database)."""


def _iso(t: float | None) -> str | None:
    return None if t is None else dt.datetime.fromtimestamp(t, dt.timezone.utc).isoformat(timespec="seconds")


def game_key(game_id: int) -> str:
    return f"game-{int(game_id):06d}"


def _tables(cfg: GridConfig, specs: list[str], policies: dict | None) -> tuple[dict, dict]:
    """Study tables of the deterministic agents; {spec: reason} for the others."""

    tables, none = {}, {}
    for spec in specs:
        try:
            pol = (policies or {}).get(spec) or make_agent(spec, cfg)
            t1 = table_from_policy(pol, cfg, rng=np.random.default_rng(1))
            t2 = table_from_policy(pol, cfg, rng=np.random.default_rng(2))
        except (SpecError, TableError, ValueError, OSError) as e:
            none[spec] = f"no table: {e}"
            continue
        if t1 != t2:
            none[spec] = "no table: the agent is stochastic (its logged moves are what it did)"
            continue
        tables[spec] = t1
    return tables, none


def build_export(engine: Engine, *, tables: bool = True, policies: dict | None = None) -> dict:
    """The export document of every game in the database (finished, partial and empty sessions)."""
    with engine.connect() as c:
        parts = {p["id"]: p for p in c.execute(select(db.participants)).mappings().all()}
        games = c.execute(select(db.games).order_by(db.games.c.id)).mappings().all()
        moves: dict[int, list] = {}
        for m in c.execute(select(db.moves).order_by(db.moves.c.game_id, db.moves.c.t)).mappings():
            moves.setdefault(m["game_id"], []).append(m)
    all_games, boards = {}, {}
    for g in games:
        cfg = GridConfig(n=int(g["n"]), bays=tuple(g["bays"]) if g["bays"] else None)
        boards.setdefault((cfg.n, cfg.bays), set()).add(g["agent"])
        p = parts[g["participant_id"]]
        ms = moves.get(g["id"], [])
        entry: dict = {"behavior": g["agent"]}
        if ms:
            entry["log"] = [None] + [{"red": f"from: {cell_name(cfg, int(m['human_cell']))}, action: "
                                             f"{action_label(HUMAN, int(m['human_action']))}",
                                      "blue": f"from: {cell_name(cfg, int(m['agent_cell']))}, action: "
                                              f"{action_label(AGENT, int(m['agent_action']))}"} for m in ms]
            entry["think_ms"] = [round(float(m["think_ms"]), 1) for m in ms]
            timed = [int(m["t"]) + 1 for m in ms if m["timed_out"]]
            if timed:
                entry["timed_out"] = timed
        outcome = OUTCOME_NAMES[int(g["outcome"])]
        if outcome != "running":
            entry["redScore"] = float(g["human_score"])
            entry["blueScore"] = float(g["agent_score"])
            entry["steps"] = float(g["steps"])
            if outcome in ("arrived", "collision"):
                entry["win"] = outcome == "arrived"
            entry["status"] = outcome
        else:
            entry["status"] = "partial" if ms else "not started"
            entry["partial"] = True
        if cfg.n != 6 or cfg.bays is not None:
            entry["n"], entry["bays"] = cfg.n, (list(cfg.bays) if cfg.bays else None)
        for k, v in (p["survey"] or {}).items():
            entry[k] = float(v)
        if p["drivinglicense"]:
            entry["drivinglicense"] = p["drivinglicense"]
        if p["quiz_passed"] is not None:
            entry["answer-the-quiz"] = bool(p["quiz_passed"])
            entry["quiz_attempts"] = int(p["quiz_attempts"])
        if p["instructions_read"]:
            entry["press-the-read-instructions-button"] = True
        entry["participant"] = p["pid_raw"] or p["pid_hash"]
        entry["started"], entry["finished"] = _iso(g["created_at"]), _iso(g["finished_at"])
        all_games[game_key(g["id"])] = entry
    doc: dict = {GAMES_KEY: all_games}
    meta = {"format": "narrow-road-study-export", "version": 1, "games": len(all_games),
            "participants_without_game": len(set(parts) - {g["participant_id"] for g in games}),
            "boards": [{"n": n, "bays": list(b) if b else None, "agents": sorted(a)} for (n, b), a in boards.items()]}
    if tables:
        std = [a for (n, b), agents in boards.items() if n == 6 and b is None for a in sorted(agents)]
        tabs, none = _tables(GridConfig(), std, policies)
        doc.update({k: v for k, v in tabs.items() if k not in (GAMES_KEY, "narrow_road")})
        meta["tables"] = {a: ("in this export" if a in tabs else none.get(a, "no table")) for a in std}
        for (n, b), agents in boards.items():   # a top-level table has no board: the study's 2 x 6 only
            if (n, b) != (6, None):
                for a in sorted(agents):
                    meta["tables"].setdefault(a, f"no table for board n={n} bays={list(b) if b else None} "
                                                 "(tables are written for the 2 x 6 board)")
    doc["narrow_road"] = meta
    return doc


def export_dataset(doc: dict) -> Dataset:
    """The export's games as records (kept: finished and partial games; skipped: sessions without moves)."""
    records, skipped = [], []
    for gid, entry in doc[GAMES_KEY].items():
        try:
            rec = parse_entry(entry_board(GridConfig(), entry), gid, entry)
        except _Bad as e:
            skipped.append(Skipped(gid, str(e)))
            continue
        for k in ("status", "participant", "started", "finished", "think_ms", "timed_out"):
            if k in entry:
                rec.extra[k] = entry[k]
        records.append(rec)
    return Dataset(records, skipped, source="study database")


def write_export(engine: Engine, out, *, force: bool = False, policies: dict | None = None) -> dict:
    """Write the export (``.json``) or dataset (``.jsonl`` / ``.parquet``) atomically; returns a summary."""

    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".json",) + DATASET_SUFFIXES:
        raise ExportError(f"--out {out}: use a .json (study export), .jsonl or .parquet file name")
    if out.exists() and not force:
        raise ExportError(f"--out {out} exists (use --force to replace it)")
    doc = build_export(engine, tables=suffix == ".json", policies=policies)
    games = doc[GAMES_KEY]
    finished = sum(1 for e in games.values() if "redScore" in e)
    partial = sum(1 for e in games.values() if e.get("partial") and "log" in e)
    if suffix == ".json":
        write_atomic(out, json.dumps(doc, indent=1) + "\n")
    else:
        write_dataset(export_dataset(doc), out)
    return {"out": str(out), "games": len(games), "finished": finished, "partial": partial,
            "not_started": len(games) - finished - partial,
            "moves": sum(len(e.get("log", [None])) - 1 for e in games.values())}
