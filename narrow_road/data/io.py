"""The toolkit's own dataset format: one record per game, as JSON lines or Parquet.

Both formats hold the same record fields, in the study's notation so a file is readable as is::

    {"game_id": "game-0002", "behavior": "aggressiveBehavior", "n": 6, "bays": null,
     "agent_cells": ["a6", "a5", ...], "human_cells": ["a1", ...],          # before each move
     "agent_actions": ["left", ...], "human_actions": ["stay", ...],
     "agent_score": -105.0, "human_score": -105.0, "outcome": "collision",
     "survey": {"aggressively_value": 5.0}, "extra": {"win": false}}

* ``.jsonl``: line 1 is the header ``{"format": "narrow-road-dataset", "version": 1, "n": 6,
  "bays": null, "games": N, "source": ..., "skipped": [{"game_id", "reason"}, ...]}``, then one
  record per line.
* ``.parquet`` (pyarrow): one row per record (cells and actions as lists of strings, survey and extra
  as JSON text); the header is the schema metadata key ``narrow_road``.

``n``/``bays`` of a record default to the header's.  :func:`read_dataset` gives the same guarantees as
the study reader: every record is validated (fields, cells, actions, the log replayed through the
rules); a bad line or row becomes a Skipped entry naming its line / row number and the reason, the
good ones are kept; a file that is not a dataset at all raises :class:`DatasetError`.
:func:`write_dataset` writes atomically; :class:`DatasetWriter` writes the same files chunk by chunk (a
streaming evaluation's games at constant memory), also atomically.  The ``skipped`` list of the header carries forward what the
source of the data skipped (e.g. the study export's abandoned sessions).
"""
from __future__ import annotations

import io
import json
import math
from functools import lru_cache
from pathlib import Path

import numpy as np

from narrow_road.data import safejson
from narrow_road.data.records import Dataset, GameRecord, Skipped
from narrow_road.data.study import StudyExport, read_export
from narrow_road.data.validate import check_logs
from narrow_road.grid.rules import (
    AGENT, HUMAN, OUTCOME_NAMES, GameConfigError, GridConfig, action_label, cell_name,
    parse_action, parse_cell,
)
from narrow_road.files import atomic_writer, write_atomic

FORMAT = "narrow-road-dataset"
VERSION = 1
META_KEY = b"narrow_road"
SUFFIXES = (".jsonl", ".parquet")
OUTCOMES = set(OUTCOME_NAMES) - {"running"}
FIELDS = ("game_id", "behavior", "n", "bays", "agent_cells", "human_cells", "agent_actions",
          "human_actions", "agent_score", "human_score", "outcome", "survey", "extra")


class DatasetError(ValueError):
    """The file is not a narrow-road dataset; the message names the file and what is wrong."""


class _Bad(Exception):
    pass


def _plain(o):
    """JSON default for numpy scalars/arrays and tuples in extra fields."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (set, frozenset)):
        return sorted(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


# ---- records <-> dicts ----------------------------------------------------------------------

def record_to_dict(g: GameRecord) -> dict:
    cfg = g.cfg
    return {
        "game_id": g.game_id, "behavior": g.behavior, "n": g.n,
        "bays": list(g.bays) if g.bays is not None else None,
        "agent_cells": [cell_name(cfg, int(c)) for c in g.agent_cells],
        "human_cells": [cell_name(cfg, int(c)) for c in g.human_cells],
        "agent_actions": [action_label(AGENT, int(a)) for a in g.agent_actions],
        "human_actions": [action_label(HUMAN, int(a)) for a in g.human_actions],
        "agent_score": None if g.agent_score is None else float(g.agent_score),
        "human_score": None if g.human_score is None else float(g.human_score),
        "outcome": g.outcome,
        "survey": {k: float(v) for k, v in g.survey.items()},
        "extra": json.loads(json.dumps(g.extra, default=_plain)),
    }


def _score(d: dict, key: str):
    v = d.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _Bad(f"{key} is not a finite number (got {v!r})")
    return float(v)


def _str_list(d: dict, key: str) -> list[str]:
    v = d.get(key)
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise _Bad(f"{key} is not a list of strings (got {type(v).__name__})")
    return v


@lru_cache(maxsize=64)
def _codes(cfg: GridConfig) -> tuple[dict, dict, dict]:
    cells = {cell_name(cfg, c): c for c in np.flatnonzero(cfg.exists).tolist()}
    return cells, {action_label(AGENT, a): a for a in range(4)}, {action_label(HUMAN, a): a for a in range(4)}


def _encode(table: dict, names: list[str], slow) -> np.ndarray:
    try:
        return np.array([table[x] for x in names], np.int64)
    except KeyError:
        for x in names:           # find the culprit and let the parser word the error
            if x not in table:
                slow(x)
                raise ValueError(f"{x!r} is not a position here") from None
        raise


def record_from_dict(d, default_n: int = 6, default_bays=None, *, check: bool = True) -> GameRecord:
    """Validate one record dict; raises _Bad(reason).  ``check=False`` skips replaying the log
    (the readers replay all records at once with :func:`~narrow_road.data.validate.check_logs`)."""
    if not isinstance(d, dict):
        raise _Bad(f"record is not an object (got {type(d).__name__})")
    unknown = set(d) - set(FIELDS)
    if unknown:
        raise _Bad(f"unknown field(s) {sorted(unknown)}")
    gid = d.get("game_id")
    if not isinstance(gid, (str, int)) or isinstance(gid, bool) or gid == "":
        raise _Bad(f"game_id is missing or not a string (got {gid!r})")
    behavior = d.get("behavior")
    if behavior is not None and not isinstance(behavior, str):
        raise _Bad(f"behavior is not a string (got {behavior!r})")
    n = d.get("n", default_n)
    bays = d.get("bays", default_bays)
    try:
        if n is None:
            n = default_n
        if not isinstance(n, int) or isinstance(n, bool):
            raise _Bad(f"n is not an integer (got {n!r})")
        if bays is not None and (not isinstance(bays, list) or
                                 not all(isinstance(b, int) and not isinstance(b, bool) for b in bays)):
            raise _Bad(f"bays is not a list of column numbers (got {bays!r})")
        cfg = GridConfig(n=n, bays=tuple(bays) if bays is not None else None)
    except GameConfigError as e:
        raise _Bad(str(e)) from None
    cols = {k: _str_list(d, k) for k in ("agent_cells", "human_cells", "agent_actions", "human_actions")}
    lens = {len(v) for v in cols.values()}
    if len(lens) != 1:
        raise _Bad("agent_cells, human_cells, agent_actions, human_actions differ in length "
                   f"({', '.join(str(len(v)) for v in cols.values())})")
    if not lens.pop():
        raise _Bad("no moves")
    cells, a_codes, h_codes = _codes(cfg)
    try:
        ac = _encode(cells, cols["agent_cells"], lambda x: parse_cell(cfg, x))
        hc = _encode(cells, cols["human_cells"], lambda x: parse_cell(cfg, x))
        aa = _encode(a_codes, cols["agent_actions"], lambda x: parse_action(AGENT, x))
        ha = _encode(h_codes, cols["human_actions"], lambda x: parse_action(HUMAN, x))
    except ValueError as e:
        raise _Bad(f"unparseable move: {e}") from None
    if check:
        _, (reason,) = check_logs(cfg, [(ac, hc, aa, ha)])
        if reason:
            raise _Bad(reason)
    a_s, h_s = _score(d, "agent_score"), _score(d, "human_score")
    if (a_s is None) != (h_s is None):
        raise _Bad("only one of agent_score / human_score is present")
    outcome = d.get("outcome")
    if outcome is not None and (not isinstance(outcome, str) or outcome not in OUTCOMES):
        raise _Bad(f"outcome {outcome!r} is not one of {sorted(OUTCOMES)}")
    survey = d.get("survey") or {}
    if not isinstance(survey, dict) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in survey.values()):
        raise _Bad("survey is not an object of numbers")
    extra = d.get("extra") or {}
    if not isinstance(extra, dict):
        raise _Bad(f"extra is not an object (got {type(extra).__name__})")
    return GameRecord(game_id=str(gid), behavior=behavior, agent_cells=ac, human_cells=hc,
                      agent_actions=aa, human_actions=ha, agent_score=a_s, human_score=h_s,
                      outcome=outcome, n=cfg.n, bays=cfg.bays,
                      survey={k: float(v) for k, v in survey.items()}, extra=extra)


def _validate_batch(parsed: list[tuple[int, str, GameRecord]], label: str):
    """Replay all parsed records (grouped by board) at once; returns (good records in order,
    [(position, Skipped)] for the ones whose log is bad)."""
    groups: dict[tuple, list[int]] = {}
    bad: dict[int, str] = {}
    seen: set[str] = set()
    for i, (_, _, g) in enumerate(parsed):
        if g.game_id in seen:
            bad[i] = "duplicate game id: an earlier record with this id is kept"
            continue
        seen.add(g.game_id)
        groups.setdefault((g.n, g.bays), []).append(i)
    for (n, bays), idx in groups.items():
        logs = [(g.agent_cells, g.human_cells, g.agent_actions, g.human_actions)
                for g in (parsed[i][2] for i in idx)]
        _, reasons = check_logs(GridConfig(n=n, bays=bays), logs)
        bad.update({i: r for i, r in zip(idx, reasons) if r})
    good = [g for i, (_, _, g) in enumerate(parsed) if i not in bad]
    skipped = [(parsed[i][0], Skipped(parsed[i][1], f"{label} {parsed[i][0]}: {r}")) for i, r in sorted(bad.items())]
    return good, skipped


# ---- header -------------------------------------------------------------------------------

def _header(ds: Dataset) -> dict:
    boards = {(g.n, g.bays) for g in ds.games}
    n, bays = boards.pop() if len(boards) == 1 else (6, None) if not boards else (None, None)
    return {"format": FORMAT, "version": VERSION, "n": n,
            "bays": list(bays) if bays is not None else None, "games": len(ds.games),
            "source": ds.source, "skipped": [{"game_id": s.game_id, "reason": s.reason} for s in ds.skipped]}


def _check_header(path: Path, h) -> dict:
    if not isinstance(h, dict) or h.get("format") != FORMAT:
        raise DatasetError(f"{path}: no narrow-road dataset header (expected "
                           f"{{\"format\": \"{FORMAT}\", ...}} first)")
    v = h.get("version")
    if not isinstance(v, int) or v > VERSION or v < 1:
        raise DatasetError(f"{path}: dataset format version {v!r} is not supported (this reader: {VERSION})")
    if h.get("n") is not None and (not isinstance(h["n"], int) or h["n"] < 3):
        raise DatasetError(f"{path}: header n must be an integer >= 3, got {h.get('n')!r}")
    return h


def _carried(h: dict) -> list[Skipped]:
    out = []
    carried = h.get("skipped") or []
    for s in carried if isinstance(carried, list) else []:
        if isinstance(s, dict) and "game_id" in s and "reason" in s:
            out.append(Skipped(str(s["game_id"]), str(s["reason"])))
    return out


# ---- writing ------------------------------------------------------------------------------

def _suffix(path: Path) -> str:
    suf = path.suffix.lower()
    if suf not in SUFFIXES:
        raise DatasetError(f"{path}: unknown dataset format {suf or '(no suffix)'!r}; use .jsonl or .parquet")
    return suf


def jsonl_text(ds: Dataset) -> str:
    """The dataset in the JSON-lines format: the header line, then one line per game."""
    lines = [json.dumps(_header(ds))] + [json.dumps(record_to_dict(g), default=_plain) for g in ds.games]
    return "\n".join(lines) + "\n"


def _parquet_schema(header: dict):
    import pyarrow as pa  # pyarrow is heavy to import: loaded only when used
    return pa.schema([
        ("game_id", pa.string()), ("behavior", pa.string()), ("n", pa.int32()),
        ("bays", pa.list_(pa.int32())),
        ("agent_cells", pa.list_(pa.string())), ("human_cells", pa.list_(pa.string())),
        ("agent_actions", pa.list_(pa.string())), ("human_actions", pa.list_(pa.string())),
        ("agent_score", pa.float64()), ("human_score", pa.float64()), ("outcome", pa.string()),
        ("survey", pa.string()), ("extra", pa.string()),
    ], metadata={META_KEY: json.dumps(header).encode()})


def _parquet_table(games: list[GameRecord], schema):
    import pyarrow as pa  # pyarrow is heavy to import: loaded only when used
    rows = [record_to_dict(g) for g in games]
    cols = {f: [r[f] for r in rows] for f in FIELDS}
    cols["survey"] = [json.dumps(r["survey"]) for r in rows]
    cols["extra"] = [json.dumps(r["extra"]) for r in rows]
    return pa.table(cols, schema=schema)


def write_dataset(ds: Dataset, path) -> Path:
    """Write ``ds`` to ``path`` (.jsonl or .parquet), atomically."""
    path = Path(path)
    suf = _suffix(path)
    if suf == ".jsonl":
        return write_atomic(path, jsonl_text(ds))
    import pyarrow.parquet as pq  # pyarrow is heavy to import: loaded only when used

    table = _parquet_table(ds.games, _parquet_schema(_header(ds)))
    buf = io.BytesIO()
    pq.write_table(table, buf)
    return write_atomic(path, buf.getvalue())


class DatasetWriter:
    """Write a dataset chunk by chunk: ``with DatasetWriter(path, games=N, n=6, bays=None, source=...) as w:
    w.write(games)``.  The header (which holds the number of games) is written first, so ``games`` is
    the total to come; the file appears at ``path`` only when the block ends without an error and exactly
    ``games`` records were written (a temporary file in the same folder until then, removed on an error
    or Ctrl-C).  Memory: one chunk of games at a time."""

    def __init__(self, path, *, games: int, n: int | None = 6, bays=None, source: str = ""):
        self.path = Path(path)
        self.suffix = _suffix(self.path)
        self.header = {"format": FORMAT, "version": VERSION, "n": n,
                       "bays": list(bays) if bays is not None else None, "games": int(games),
                       "source": source, "skipped": []}
        self.count = 0
        self._cm = self._f = self._pq = None

    def __enter__(self) -> "DatasetWriter":
        self._cm = atomic_writer(self.path, "w" if self.suffix == ".jsonl" else "wb")
        self._f = self._cm.__enter__()
        if self.suffix == ".jsonl":
            self._f.write(json.dumps(self.header) + "\n")
        else:
            import pyarrow.parquet as pq  # pyarrow is heavy to import: loaded only when used
            self._schema = _parquet_schema(self.header)
            self._pq = pq.ParquetWriter(self._f, self._schema)
        return self

    def write(self, games: list[GameRecord]) -> None:
        if not games:
            return
        self.count += len(games)
        if self.count > self.header["games"]:
            raise DatasetError(f"{self.path}: more games written ({self.count}) than the header's "
                               f"{self.header['games']}")
        if self._pq is None:
            self._f.write("".join(json.dumps(record_to_dict(g), default=_plain) + "\n" for g in games))
        else:
            self._pq.write_table(_parquet_table(games, self._schema))

    def __exit__(self, et, ev, tb):
        err = None
        if et is None and self.count != self.header["games"]:
            err = DatasetError(f"{self.path}: {self.count} games written, the header says "
                               f"{self.header['games']}; the file was not written")
        if self._pq is not None:
            try:
                self._pq.close()
            except Exception as e:  # noqa: BLE001 - an earlier error is the one to report
                err = err or (e if et is None else None)
        if et is None and err is None:
            self._cm.__exit__(None, None, None)          # the temporary file replaces path
            return False
        if et is None:
            self._cm.__exit__(type(err), err, None)      # removes the temporary file
            raise err
        return self._cm.__exit__(et, ev, tb)             # removes it; the error propagates


# ---- reading ------------------------------------------------------------------------------

def _read_jsonl(path: Path) -> Dataset:
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise DatasetError(f"{path}: not a text file, so not a .jsonl dataset") from None
    lines = text.splitlines()
    if not lines or not lines[0].strip():
        raise DatasetError(f"{path}: empty file, no dataset header")
    try:
        header = safejson.loads(lines[0], f"{path}: line 1 (the header)")
    except safejson.JSONFileError as e:
        raise DatasetError(str(e)) from None
    header = _check_header(path, header)
    carried = _carried(header)
    n0, bays0 = header.get("n") or 6, header.get("bays")
    count = 0
    parsed, early = [], []
    for no, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        count += 1
        try:
            d = safejson.loads(line, f"line {no}")
        except safejson.JSONFileError as e:
            early.append((no, Skipped(f"line {no}", str(e))))
            continue
        gid = d.get("game_id") if isinstance(d, dict) and isinstance(d.get("game_id"), str) else f"line {no}"
        try:
            parsed.append((no, gid, record_from_dict(d, n0, bays0, check=False)))
        except _Bad as e:
            early.append((no, Skipped(gid, f"line {no}: {e}")))
    games, late = _validate_batch(parsed, "line")
    skipped = carried + [s for _, s in sorted(early + late, key=lambda x: x[0])]
    _check_count(path, header, count, skipped)
    return Dataset(games, skipped, source=str(path))


def _check_count(path, header, count, skipped):
    want = header.get("games")
    if isinstance(want, int) and want != count:
        skipped.append(Skipped(str(path), f"the header says {want} games but the file holds {count} "
                                          "records (truncated or edited?)"))


def _read_parquet(path: Path) -> Dataset:
    import pyarrow as pa  # pyarrow is heavy to import: loaded only when used
    import pyarrow.parquet as pq  # pyarrow is heavy to import: loaded only when used

    try:
        table = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as e:
        raise DatasetError(f"{path}: not a Parquet file ({e})") from None
    meta = table.schema.metadata or {}
    if META_KEY not in meta:
        raise DatasetError(f"{path}: Parquet file without a narrow-road dataset header "
                           f"(schema metadata {META_KEY.decode()!r})")
    try:
        header = safejson.loads(meta[META_KEY], f"{path}: the dataset header")
    except safejson.JSONFileError as e:
        raise DatasetError(str(e)) from None
    header = _check_header(path, header)
    missing = [f for f in ("game_id", "agent_cells", "human_cells", "agent_actions", "human_actions")
               if f not in table.column_names]
    if missing:
        raise DatasetError(f"{path}: Parquet dataset without column(s) {missing}")
    carried = _carried(header)
    n0, bays0 = header.get("n") or 6, header.get("bays")
    rows = table.to_pylist()
    parsed, early = [], []
    for no, r in enumerate(rows, start=1):
        gid = r.get("game_id") if isinstance(r.get("game_id"), str) else f"row {no}"
        try:
            for k in ("survey", "extra"):
                if isinstance(r.get(k), str):
                    try:
                        r[k] = safejson.loads(r[k], k)
                    except safejson.JSONFileError:
                        raise _Bad(f"{k} is not JSON text") from None
            parsed.append((no, gid, record_from_dict(r, n0, bays0, check=False)))
        except _Bad as e:
            early.append((no, Skipped(gid, f"row {no}: {e}")))
    games, late = _validate_batch(parsed, "row")
    skipped = carried + [s for _, s in sorted(early + late, key=lambda x: x[0])]
    _check_count(path, header, len(rows), skipped)
    return Dataset(games, skipped, source=str(path))


def read_dataset(path) -> Dataset:
    """Read a .jsonl or .parquet dataset: good records kept, bad ones reported as Skipped."""
    path = Path(path)
    suf = _suffix(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such file")
    return _read_jsonl(path) if suf == ".jsonl" else _read_parquet(path)


def export_to_dataset(export, cfg: GridConfig | None = None) -> Dataset:
    """A study export (path or :class:`~narrow_road.data.study.StudyExport`) -> Dataset."""

    ex = export if isinstance(export, StudyExport) else read_export(export, cfg)
    return Dataset(list(ex.dataset.games), list(ex.skipped), source=ex.path)


def read_games(path, cfg: GridConfig | None = None) -> Dataset:
    """Any games file: a .jsonl / .parquet dataset or a study export (.json)."""
    p = Path(path)
    if p.suffix.lower() in SUFFIXES:
        return read_dataset(p)
    return export_to_dataset(p, cfg)
