"""Sweeps: a grid of experiments run as independent, resumable cells, locally or on Ray.

``narrow-road sweep CONFIG [--workers N] [--ray-address local|HOST:PORT] [--out DIR] [--json]``

A sweep is a config file (TOML or JSON, same keys) describing a grid; every combination is a *cell*:

* ``kind = "evaluate"`` (default): one cell per agent x population x beta x seed - the ENGINE's
  :func:`~narrow_road.experiments.engine.run_episodes` of the agent against the population for
  ``episodes`` games with that seed (agents and populations built by the registry's
  :func:`~narrow_road.registry.make_agent` / :func:`~narrow_road.registry.make_humans`).  ``betas`` are
  crossed with the agents that take a beta (the planning agents: ``vi``, ``vel-vi``, ``social-vi``,
  ``sarl``, ``altruist``, built with ``beta=``); any other agent gets one cell per population x seed
  (its ``beta`` column is empty).  Without ``betas`` every agent keeps its own default.  One seed is
  the same participants for every agent (common random numbers).
* ``kind = "train"``: one cell per population x beta x seed - :func:`narrow_road.rl.train.train` of
  ``[train] algo`` on ``GridRoad-v0`` (policies land in ``OUT/policies/<cell>/``, resumable from their
  checkpoints), then the trained policy is evaluated like an evaluate cell (``episodes`` games,
  ``[train] eval_seed``, the same for every cell).  The RL package trains: it registers the trainer
  (:func:`register_trainer`) as one of :data:`narrow_road.SPEC_PROVIDERS`, since this module sits a layer
  below it.  An ``sb3:`` agent of a grid is checked at parse time by its folder's digests
  (:mod:`narrow_road.policy_folders`: no torch, nothing unpickled) and loaded in its cell through the SPEC
  registry, so this module never imports :mod:`narrow_road.rl`.

Example (``scripts/sweep_beta.toml``)::

    name = "beta-grid"
    kind = "evaluate"
    episodes = 1000
    # games = true               # also store every game (default: summaries only)
    dataset = "jsonl"            # or "parquet": format of the games' dataset
    # out = "sweeps/beta-grid"   # default: sweeps/NAME (relative to the working directory)

    [grid]
    agents = ["sarl", "social-vi", "careful", "theorem-B"]
    populations = ["mixed", "cautious", "assertive"]
    betas = [0.0, 0.25, 0.5, 0.75, 1.0]
    seeds = [0, 1, 2]

    [board]                      # optional: the GridConfig
    n = 6
    max_steps = 50

    # kind = "train" (scripts/sweep_train.toml) has no grid.agents and uses
    # [train]
    # algo = "ppo"               # ppo | dqn | maskable-ppo
    # steps = 50000
    # n_envs = 4
    # eval_seed = 12345
    # hyperparams = { n_steps = 256 }

Top-level keys: ``name``, ``kind``, ``episodes``, ``games`` (store every game, default false: summaries
only; ``narrow-road sweep --games`` sets it; ``record`` is its older name), ``dataset``, ``out``,
``[grid]``, ``[board]``, ``[train]``.  The config is validated into dataclasses:
an unknown key, an empty grid list, an unknown agent or population SPEC, a beta outside [0, 1] or a
value of the wrong type raises :class:`SweepError` naming the field (``grid.betas[2]``) and its valid
forms.

Results (``OUT/``), every file written atomically:

* ``cells/<cell>.json`` - one per finished cell: its parameters, summary row, timing;
* with ``games = true``, ``dataset.jsonl`` (or ``.parquet``) - every cell's games in one dataset (the
  toolkit's format, :mod:`narrow_road.data.io`; game ids prefixed by the cell; ``extra`` carries
  ``cell``, ``beta``, ``population``).  Each game is stored once: a finished cell's games wait in
  ``cells/<cell>.jsonl`` until the dataset is written, then that file is removed (``summary.json``
  records where each cell's games sit in ``dataset.jsonl``, so a later run keeps them without a copy);
* ``summary.csv`` and ``summary.json`` - one row per cell (scores with 95% CIs, rates, the
  beta-weighted score ``beta * agent + (1 - beta) * human`` where the agent has a beta); the JSON also
  holds the resolved config and per-cell wall times;
* ``sweep.json`` - the resolved config.

Resuming: a cell is done when ``cells/<cell>.json`` exists, names the same parameters and (with games)
its games are in its records file of the recorded size or in the dataset the last run wrote.  The cell
name is readable parameters plus a hash of all of them (episodes, board, training settings included), so changing the config never reuses a stale result.  A re-run (after
an interrupt, a crash, a deleted cell file) runs only the missing cells; the combined files are rebuilt
from the cell files.  A cell that fails does not stop the others; the sweep then raises
:class:`SweepError` naming the failed cells (the finished ones are kept).

Executors (one interface, :func:`make_executor`): local processes by default (``workers=1`` runs cells
inline; ``workers=N`` a process pool), Ray when ``ray_address`` is given (``"local"`` starts a local Ray
instance with ``workers`` CPUs, anything else is passed to ``ray.init(address=...)``; Ray is the
optional extra ``pip install narrow-road[ray]``).  Workers return results to the driver, which writes
every file, so a Ray cluster needs no shared filesystem (training cells write their policies on the
worker).  Cells are seeded and independent: the results do not depend on the executor or the number
of workers.
"""
from __future__ import annotations

import csv
import hashlib
import io
import json
import re
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from narrow_road import load_providers
from narrow_road.planning.agents import PLANNED
from narrow_road.data.io import FORMAT, VERSION, jsonl_text, read_dataset, record_from_dict, write_dataset
from narrow_road.data.records import Dataset
from narrow_road.experiments.engine import run_episodes
from narrow_road.experiments.parallel import ExecutorError, ProcessExecutor, RayExecutor
from narrow_road.files import atomic_writer, write_atomic
from narrow_road.policy_folders import UnsafeFileError, parse_spec_rest, resolve_policy_dir, verify_folder
from narrow_road.grid.rules import GameConfigError, GridConfig
from narrow_road.registry import (_AGENT_PREFIXES, _HUMAN_PREFIXES, SpecError, agent_names, human_names,
                                  make_agent, make_humans, valid_forms)

from narrow_road.data import safejson

KINDS = ("evaluate", "train")
DATASET_FORMATS = ("jsonl", "parquet")
CELL_VERSION = 1
TOP_KEYS = ("name", "kind", "episodes", "games", "record", "dataset", "out", "grid", "board", "train")
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")

# summary columns (CSV order); None values are written as empty fields
ROW_KEYS = ("cell", "kind", "agent", "population", "beta", "seed", "episodes",
            "agent_score", "agent_low", "agent_high", "human_score", "human_low", "human_high",
            "welfare", "welfare_low", "welfare_high", "weighted_score",
            "collision_rate", "timeout_rate", "mean_steps",
            "first_none", "first_agent", "first_human", "first_both")


class SweepError(ValueError):
    """A bad sweep config (the message names the field and its valid forms) or failed cells."""


# ---- config dataclasses ----------------------------------------------------------------------

@dataclass
class GridSpec:
    agents: list[str] = field(default_factory=list)
    populations: list[str] = field(default_factory=list)
    betas: list[float] = field(default_factory=list)
    seeds: list[int] = field(default_factory=list)


@dataclass
class BoardSpec:
    n: int = 6
    bays: list[int] | None = None
    max_steps: int = 50


@dataclass
class TrainSpec:
    algo: str = "ppo"
    steps: int = 50_000
    n_envs: int = 4
    eval_seed: int = 12345
    hyperparams: dict = field(default_factory=dict)


@dataclass
class Sweep:
    """A validated sweep: the config and its cells (in a fixed order)."""

    name: str
    kind: str
    episodes: int
    record: bool
    dataset: str
    out: Path
    grid: GridSpec
    board: BoardSpec
    train: TrainSpec
    source: str = ""
    cells: list[dict] = field(default_factory=list)

    def config(self) -> dict:
        d = {"name": self.name, "kind": self.kind, "episodes": self.episodes, "record": self.record,
             "dataset": self.dataset, "grid": asdict(self.grid), "board": asdict(self.board)}
        if self.kind == "train":
            d["train"] = asdict(self.train)
        return d

    @property
    def cfg(self):
        return grid_config(self.board)


@dataclass
class SweepResult:
    out: Path
    csv: Path
    json: Path
    dataset: Path | None
    rows: list[dict]
    skipped: int          # cells already done before this run
    ran: int              # cells run now
    seconds: float


# ---- validation helpers ----------------------------------------------------------------------

def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _is_num(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _check_keys(d: dict, valid, where: str):
    if not isinstance(d, dict):
        raise SweepError(f"{where} must be a table/object with keys {', '.join(valid)}; got {type(d).__name__}")
    bad = sorted(set(d) - set(valid))
    if bad:
        raise SweepError(f"unknown key(s) {bad} in {where}; valid keys: {', '.join(valid)}")


def _list(d: dict, key: str, where: str, form: str, required: bool = True) -> list:
    v = d.get(key)
    if v is None:
        if required:
            raise SweepError(f"{where}.{key} is missing; valid form: {form}")
        return []
    if not isinstance(v, list):
        raise SweepError(f"{where}.{key} must be a list; valid form: {form}; got {v!r}")
    if required and not v:
        raise SweepError(f"{where}.{key} is empty; valid form: {form}")
    return v


def _spec_ok(spec, kind: str, field_name: str, cfg) -> str:
    """Name/prefix check of an agent or humans SPEC; prefixed forms are built once to catch bad paths."""
    if not isinstance(spec, str) or not spec.strip():
        raise SweepError(f"{field_name} must be a non-empty {kind} SPEC string, got {spec!r}. Valid: "
                         + valid_forms(kind))
    spec = spec.strip()
    names = agent_names() if kind == "agent" else human_names()
    if spec in names:
        return spec
    prefixes = _AGENT_PREFIXES if kind == "agent" else _HUMAN_PREFIXES
    if spec.startswith("sb3:") and "sb3" in prefixes:
        # a trained model is not loaded to validate a config: its folder is found and its files checked
        # against the manifest's digests (no torch, nothing unpickled; loading happens in the cell)
        try:
            ref, _ = parse_spec_rest(spec[4:])
            man = verify_folder(resolve_policy_dir(ref))
        except (SpecError, UnsafeFileError) as e:
            raise SweepError(f"{field_name}: {e}") from None
        side = "agent" if kind == "agent" else "human"
        if man.get("side", "agent") != side:
            raise SweepError(f"{field_name}: {spec} was trained as the {man.get('side', 'agent')}; it cannot "
                             f"play the {side}")
        return spec
    if ":" in spec and spec.split(":", 1)[0] in prefixes:
        try:
            (make_agent if kind == "agent" else make_humans)(spec, cfg)
        except SpecError as e:
            raise SweepError(f"{field_name}: {e}") from None
        except Exception as e:  # noqa: BLE001 - a provider failing to build: say which field
            raise SweepError(f"{field_name}: {kind} SPEC {spec!r} could not be built ({e}). Valid: "
                             + valid_forms(kind)) from None
        return spec
    raise SweepError(f"{field_name}: unknown {kind} SPEC {spec!r}. Valid: " + valid_forms(kind))


def beta_agents() -> tuple[str, ...]:
    """Agent names built with ``beta=`` (the planning agents)."""
    return tuple(PLANNED)


def grid_config(board: BoardSpec):
    return GridConfig(n=board.n, bays=tuple(board.bays) if board.bays is not None else None,
                      max_steps=board.max_steps)


def _parse_board(d: dict) -> BoardSpec:
    _check_keys(d, [f.name for f in fields(BoardSpec)], "[board]")
    b = BoardSpec()
    if "n" in d:
        if not _is_int(d["n"]) or d["n"] < 3:
            raise SweepError(f"board.n must be an integer >= 3 (grid columns), got {d['n']!r}")
        b.n = int(d["n"])
    if "max_steps" in d:
        if not _is_int(d["max_steps"]) or d["max_steps"] < 1:
            raise SweepError(f"board.max_steps must be a positive integer, got {d['max_steps']!r}")
        b.max_steps = int(d["max_steps"])
    if d.get("bays") is not None:
        v = d["bays"]
        if not isinstance(v, list) or not v or not all(_is_int(x) for x in v):
            raise SweepError(f"board.bays must be a list of study column numbers 1..{b.n} (or omitted for "
                             f"every column), got {v!r}")
        b.bays = [int(x) for x in v]
    try:
        grid_config(b)
    except GameConfigError as e:
        raise SweepError(f"[board]: {e}") from None
    return b


def _parse_train(d: dict) -> TrainSpec:
    ALGOS = trainer()[0]
    _check_keys(d, [f.name for f in fields(TrainSpec)], "[train]")
    t = TrainSpec()
    if "algo" in d:
        a = d["algo"]
        if not isinstance(a, str) or a.lower() not in ALGOS:
            raise SweepError(f"train.algo must be one of {', '.join(ALGOS)}, got {a!r}")
        t.algo = a.lower()
    for k in ("steps", "n_envs"):
        if k in d:
            if not _is_int(d[k]) or d[k] < 1:
                raise SweepError(f"train.{k} must be a positive integer, got {d[k]!r}")
            setattr(t, k, int(d[k]))
    if "eval_seed" in d:
        if not _is_int(d["eval_seed"]) or d["eval_seed"] < 0:
            raise SweepError(f"train.eval_seed must be a non-negative integer, got {d['eval_seed']!r}")
        t.eval_seed = int(d["eval_seed"])
    if "hyperparams" in d:
        if not isinstance(d["hyperparams"], dict):
            raise SweepError("train.hyperparams must be a table of SB3 keyword arguments, e.g. "
                             f"{{ n_steps = 256 }}; got {d['hyperparams']!r}")
        t.hyperparams = dict(d["hyperparams"])
    return t


def _parse_grid(d: dict, kind: str, cfg) -> GridSpec:
    valid = ["agents", "populations", "betas", "seeds"] if kind == "evaluate" else ["populations", "betas", "seeds"]
    if kind == "train" and isinstance(d, dict) and "agents" in d:
        raise SweepError("grid.agents is not used by kind = \"train\" (the trained policy is the agent); "
                         "set [train] algo, and grid.populations / betas / seeds")
    _check_keys(d, valid, "[grid]")
    g = GridSpec()
    if kind == "evaluate":
        form = 'a non-empty list of agent SPECs, e.g. agents = ["sarl", "careful", "sb3:policies/NAME"]'
        raw = _list(d, "agents", "grid", form)
        g.agents = [_spec_ok(a, "agent", f"grid.agents[{i}]", cfg) for i, a in enumerate(raw)]
    form = 'a non-empty list of humans SPECs, e.g. populations = ["mixed", "cautious", "model:PATH"]'
    raw = _list(d, "populations", "grid", form)
    g.populations = [_spec_ok(p, "humans", f"grid.populations[{i}]", cfg) for i, p in enumerate(raw)]
    form = "a non-empty list of non-negative integers, e.g. seeds = [0, 1, 2]"
    raw = _list(d, "seeds", "grid", form)
    for i, s in enumerate(raw):
        if not _is_int(s) or s < 0:
            raise SweepError(f"grid.seeds[{i}] = {s!r} is not a non-negative integer; valid form: {form}")
    if len(set(raw)) != len(raw):
        raise SweepError(f"grid.seeds has repeated values {raw}; valid form: {form}")
    g.seeds = [int(s) for s in raw]
    form = "a list of numbers in [0, 1] (1 = selfish, 0.5 = social, 0 = the human's score only), e.g. betas = [0, 0.5, 1]"
    raw = _list(d, "betas", "grid", form, required=False)
    if "betas" in d and not raw:
        raise SweepError(f"grid.betas is empty; valid form: {form} (or omit it for each agent's default)")
    for i, b in enumerate(raw):
        if not _is_num(b) or not np.isfinite(float(b)) or not 0.0 <= float(b) <= 1.0:
            raise SweepError(f"grid.betas[{i}] = {b!r} is outside [0, 1]; valid form: {form}")
    g.betas = [float(b) for b in raw]
    if len(set(g.betas)) != len(g.betas):
        raise SweepError(f"grid.betas has repeated values {raw}; valid form: {form}")
    if kind == "evaluate" and g.betas and not any(a in beta_agents() for a in g.agents):
        raise SweepError(f"grid.betas is given but none of grid.agents {g.agents} takes a beta; agents with a "
                         f"beta: {', '.join(beta_agents())}")
    return g


def _read_config(path: Path) -> dict:
    if not path.is_file():
        raise SweepError(f"sweep config {path}: no such file")
    suf = path.suffix.lower()
    if suf == ".json":
        try:
            return safejson.load_file(path, "sweep config")
        except safejson.JSONFileError as e:
            raise SweepError(f"sweep config {e}") from None
    try:
        if path.stat().st_size > 16 * 2**20:
            raise SweepError(f"sweep config {path}: larger than 16 MB; not a config")
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise SweepError(f"sweep config {path}: cannot read ({e})") from None
    if suf == ".toml":
        try:
            import tomllib
        except ImportError:  # Python 3.10
            try:
                import tomli as tomllib  # type: ignore[no-redef]
            except ImportError:
                raise SweepError(f"sweep config {path}: TOML needs Python >= 3.11 or the tomli package; "
                                 f"or write the config as JSON") from None
        if safejson.nesting_depth(text) > safejson.MAX_DEPTH:
            raise SweepError(f"sweep config {path}: nested more than {safejson.MAX_DEPTH} levels deep")
        try:
            return tomllib.loads(text)
        except (tomllib.TOMLDecodeError, RecursionError, ValueError) as e:
            raise SweepError(f"sweep config {path}: not valid TOML ({str(e)[:200]})") from None
    raise SweepError(f"sweep config {path}: unknown format {suf or '(no suffix)'!r}; valid: .toml or .json")


def parse_sweep(d: dict, *, out=None, default_name: str = "sweep", source: str = "",
                games: bool | None = None) -> Sweep:
    """Validate a config dict (the parsed TOML / JSON) into a :class:`Sweep` with its cells; ``games``
    (if not None) overrides the config's ``games``."""
    _check_keys(d, TOP_KEYS, "the sweep config (top level)")
    name = d.get("name", default_name)
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise SweepError(f"name must be a folder name (letters, digits, '-', '_', '.'), got {name!r}")
    kind = d.get("kind", "evaluate")
    if kind not in KINDS:
        raise SweepError(f"kind must be one of {', '.join(repr(k) for k in KINDS)}, got {kind!r}")
    episodes = d.get("episodes", 1000)
    if not _is_int(episodes) or episodes < 1:
        raise SweepError(f"episodes must be a positive integer (games per cell), got {episodes!r}")
    if "games" in d and "record" in d and d["games"] != d["record"]:
        raise SweepError(f"games = {d['games']!r} and record = {d['record']!r} disagree; record is the older "
                         f"name of games: give one of them")
    key = "games" if "games" in d else "record"
    record = d.get(key, False) if games is None else games
    if not isinstance(record, bool):
        raise SweepError(f"{key} must be true or false (store every game in the dataset; default false: "
                         f"summaries only), got {record!r}")
    dataset = d.get("dataset", "jsonl")
    if dataset not in DATASET_FORMATS:
        raise SweepError(f"dataset must be one of {', '.join(DATASET_FORMATS)}, got {dataset!r}")
    if "out" in d and (not isinstance(d["out"], str) or not d["out"]):
        raise SweepError(f"out must be a folder path string, got {d['out']!r}")
    board = _parse_board(d.get("board", {}))
    train = _parse_train(d.get("train", {})) if kind == "train" else TrainSpec()
    if kind == "evaluate" and "train" in d:
        raise SweepError('[train] is only used with kind = "train"; valid top-level keys for kind = "evaluate": '
                         + ", ".join(k for k in TOP_KEYS if k != "train"))
    if "grid" not in d:
        raise SweepError("[grid] is missing; valid form: [grid] with populations, seeds"
                         + (", agents" if kind == "evaluate" else "") + " (and optionally betas)")
    grid = _parse_grid(d["grid"], kind, grid_config(board))
    out_dir = Path(out) if out is not None else Path(d["out"]) if "out" in d else Path("sweeps") / name
    sw = Sweep(name=name, kind=kind, episodes=int(episodes), record=record, dataset=dataset, out=out_dir,
               grid=grid, board=board, train=train, source=source)
    sw.cells = make_cells(sw)
    return sw


def load_sweep(path, out=None, games: bool | None = None) -> Sweep:
    """Read and validate a sweep config (.toml or .json); ``out`` overrides the config's folder and
    ``games`` (if not None) its ``games``."""
    path = Path(path)
    return parse_sweep(_read_config(path), out=out, default_name=path.stem, source=str(path), games=games)


# ---- cells -------------------------------------------------------------------------------------

def _slug(s: str, width: int = 24) -> str:
    s = re.sub(r"[^A-Za-z0-9._-]+", "_", s).strip("_.-")
    return s[:width] or "x"


def cell_id(params: dict) -> str:
    h = hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:10]
    parts = [params.get("agent") or params.get("algo"), params["population"]]
    if params.get("beta") is not None:
        parts.append(f"b{params['beta']:g}")
    parts.append(f"s{params['seed']}")
    return "__".join(_slug(str(p)) for p in parts) + "__" + h


def make_cells(sw: Sweep) -> list[dict]:
    """Every cell's parameters (a plain JSON-able dict each, with its ``id``), in grid order."""
    common = {"kind": sw.kind, "episodes": sw.episodes, "record": sw.record, "board": asdict(sw.board)}
    cells = []
    if sw.kind == "evaluate":
        takes_beta = set(beta_agents())
        for a in sw.grid.agents:
            betas = sw.grid.betas if (sw.grid.betas and a in takes_beta) else [None]
            for p in sw.grid.populations:
                for b in betas:
                    for s in sw.grid.seeds:
                        cells.append({**common, "agent": a, "population": p, "beta": b, "seed": s})
    else:
        betas = sw.grid.betas or [1.0]
        for p in sw.grid.populations:
            for b in betas:
                for s in sw.grid.seeds:
                    cells.append({**common, **asdict(sw.train), "env": "GridRoad-v0", "population": p,
                                  "beta": b, "seed": s})
    for c in cells:
        c["id"] = cell_id(c)
    ids = [c["id"] for c in cells]
    if len(set(ids)) != len(ids):
        raise SweepError("the grid has repeated cells (a SPEC listed twice?): "
                         + ", ".join(sorted({i for i in ids if ids.count(i) > 1})))
    return cells


def _summary_row(cell: dict, summary, beta) -> dict:
    row = {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in summary.row().items()}
    out = {"cell": cell["id"], "kind": cell["kind"], "agent": row["agent"], "population": cell["population"],
           "beta": None if beta is None else float(beta), "seed": cell["seed"]}
    out.update({k: row[k] for k in ROW_KEYS if k in row and k not in out})
    out["weighted_score"] = (None if beta is None else
                             float(beta) * row["agent_score"] + (1.0 - float(beta)) * row["human_score"])
    return {k: out.get(k) for k in ROW_KEYS}


def _records_text(res, cell: dict, beta) -> tuple[str, int]:
    """The cell's games as dataset JSON lines (header first), ids prefixed by the cell."""
    ds = res.dataset
    for g in ds.games:
        g.game_id = f"{cell['id']}/{g.game_id}"
        g.extra = {**g.extra, "cell": cell["id"], "beta": beta, "population": cell["population"]}
    ds.source = f"narrow-road sweep cell {cell['id']}"
    return jsonl_text(ds), len(ds.games)


def run_cell(cell: dict) -> dict:
    """Run one cell (in whatever process): returns its summary row, its records as dataset text and
    the wall time.  Pure function of ``cell``: the same cell gives the same row and records."""
    t0 = time.perf_counter()
    board = BoardSpec(**cell["board"])
    cfg = grid_config(board)
    humans = make_humans(cell["population"], cfg)
    if cell["kind"] == "evaluate":
        kw = {"beta": cell["beta"]} if cell["beta"] is not None else {}
        agent = make_agent(cell["agent"], cfg, **kw)
        agent_name, seed = cell["agent"], cell["seed"]
        beta = getattr(agent, "beta", None) if cell["agent"] in beta_agents() else None
        meta = {}
    else:
        agent, manifest = _train_cell(cell, cfg)
        agent_name, seed, beta = agent.name, cell["eval_seed"], cell["beta"]
        meta = {"policy": manifest.get("name"), "train_seconds": manifest.get("train_seconds"),
                "steps": manifest.get("steps")}
    res = run_episodes(cfg, agent, humans, cell["episodes"], seed, record=cell["record"],
                       agent_name=agent_name, humans_name=cell["population"])
    row = _summary_row(cell, res.summary, beta)
    text, games = (_records_text(res, cell, beta) if cell["record"] else (None, 0))
    return {"id": cell["id"], "row": row, "records": text, "games": games,
            "seconds": round(time.perf_counter() - t0, 3), "meta": meta}


# the training cells' trainer, registered by the RL package (a layer above): (algos, train_cell) with
# train_cell(cell, cfg) -> (trained Policy, manifest dict)
_TRAINER: list = []


def register_trainer(algos: tuple[str, ...], train_cell: Callable) -> None:
    """Register the trainer of ``kind = "train"`` cells (done by :mod:`narrow_road.rl.specs`)."""
    _TRAINER[:] = [(tuple(algos), train_cell)]


def trainer() -> tuple[tuple[str, ...], Callable]:
    """(algorithm names, train_cell) of the registered trainer; a clear error when there is none."""
    load_providers()
    if not _TRAINER:
        raise SweepError('kind = "train" needs the RL package (narrow_road.rl with stable-baselines3); '
                         'it registered no trainer')
    return _TRAINER[0]


def _train_cell(cell: dict, cfg):
    return trainer()[1](cell, cfg)


# ---- executors ---------------------------------------------------------------------------------

def make_executor(workers: int = 1, ray_address: str | None = None):
    """The executor of a run: :class:`~narrow_road.experiments.parallel.RayExecutor` when ``ray_address`` is
    given, else :class:`~narrow_road.experiments.parallel.ProcessExecutor` (their errors as
    :class:`SweepError`)."""
    try:
        return RayExecutor(ray_address, workers) if ray_address else ProcessExecutor(workers)
    except (ExecutorError, ValueError) as e:
        raise SweepError(str(e)) from None


# ---- files -------------------------------------------------------------------------------------

def cell_paths(out: Path, cid: str) -> tuple[Path, Path]:
    return out / "cells" / f"{cid}.json", out / "cells" / f"{cid}.jsonl"


def dataset_index(out: Path) -> dict[str, list]:
    """Where each cell's games sit in the dataset the last run wrote (``{cell id: [start byte, end byte,
    games]}``; bytes None for parquet), or {} when there is none or it has changed since."""
    try:
        d = json.loads((Path(out) / "summary.json").read_text(encoding="utf-8"))
        path = Path(out) / Path(d["dataset"]).name
        if path.is_file() and path.stat().st_size == d.get("dataset_bytes"):
            return dict(d.get("dataset_cells") or {})
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        pass
    return {}


def finished(out: Path, cell: dict, index: dict | None = None) -> dict | None:
    """The stored result of ``cell`` if it is complete and belongs to these parameters, else None.
    ``index``: :func:`dataset_index` of ``out`` (read when not given)."""
    jp, rp = cell_paths(out, cell["id"])
    if not jp.is_file():
        return None
    try:
        d = json.loads(jp.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None
    if not isinstance(d, dict) or d.get("version") != CELL_VERSION or d.get("cell") != cell:
        return None
    if cell["record"]:
        if rp.is_file() and rp.stat().st_size == d.get("records_bytes"):
            return d
        if index is None:
            index = dataset_index(out)
        entry = index.get(cell["id"])
        return d if entry is not None and entry[2] == d.get("games") else None
    return d


def _store(out: Path, cell: dict, result: dict) -> dict:
    jp, rp = cell_paths(out, cell["id"])
    d = {"version": CELL_VERSION, "cell": cell, "row": result["row"], "games": result["games"],
         "seconds": result["seconds"], "meta": result.get("meta", {})}
    if result["records"] is not None:
        data = result["records"].encode("utf-8")
        write_atomic(rp, data)
        d["records_bytes"] = len(data)
    write_atomic(jp, safejson.dumps(d, indent=1) + "\n")   # written last: its presence marks the cell done
    return d


def _csv_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(ROW_KEYS), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r[k]) for k in ROW_KEYS})
    return buf.getvalue()


def _cell_lines(path: Path) -> tuple[dict, Iterator[str]]:
    f = path.open("r", encoding="utf-8")
    header = json.loads(f.readline())

    def lines():
        with f:
            for line in f:
                if line.strip():
                    yield line if line.endswith("\n") else line + "\n"
    return header, lines()


def _combine(sw: Sweep, index: dict) -> tuple[Path | None, dict]:
    """Every cell's games into one dataset (the toolkit's format, :mod:`narrow_road.data.io`), cells in grid
    order: a cell's games come from its records file when this run wrote one, else from the dataset the
    last run wrote (``index``: where they sit there).  Returns (path, the new index); the records files
    are then removed, so each game is stored once.  The games were written by :func:`run_cell` from
    validated engine games, so they are copied as they are (``.jsonl``, streamed to a temporary file,
    then renamed) or parsed without replaying the logs (``.parquet``)."""
    if not sw.record:
        return None, {}
    path = sw.out / f"dataset.{sw.dataset}"
    fresh = {}
    for c in sw.cells:
        rp = cell_paths(sw.out, c["id"])[1]
        if rp.is_file():
            fresh[c["id"]] = rp
        elif c["id"] not in index:
            raise SweepError(f"cell {c['id']}: its games are neither in {rp} nor in {path}; delete "
                             f"{cell_paths(sw.out, c['id'])[0]} to run it again")
    source = f"narrow-road sweep {sw.name}: {len(sw.cells)} cells"
    new_index: dict[str, list] = {}
    if sw.dataset == "parquet":
        old = {}
        if len(fresh) < len(sw.cells):
            for g in read_dataset(path).games:
                old.setdefault(g.extra.get("cell"), []).append(g)
        games = []
        for c in sw.cells:
            if c["id"] in fresh:
                h, lines = _cell_lines(fresh[c["id"]])
                got = [record_from_dict(json.loads(x), h.get("n") or 6, h.get("bays"), check=False) for x in lines]
            else:
                got = old.get(c["id"], [])
            new_index[c["id"]] = [None, None, len(got)]
            games.extend(got)
        write_dataset(Dataset(games, [], source=source), path)
    else:
        counts = {c["id"]: (int(json.loads(fresh[c["id"]].open("r", encoding="utf-8").readline()).get("games", 0))
                            if c["id"] in fresh else index[c["id"]][2]) for c in sw.cells}
        header = {"format": FORMAT, "version": VERSION, "n": sw.board.n, "bays": sw.board.bays,
                  "games": sum(counts.values()), "source": source, "skipped": []}
        old_f = path.open("rb") if len(fresh) < len(sw.cells) else None
        try:
            with atomic_writer(path, "wb") as f:
                pos = f.write((json.dumps(header) + "\n").encode("utf-8"))
                for c in sw.cells:
                    start = pos
                    if c["id"] in fresh:
                        _, lines = _cell_lines(fresh[c["id"]])
                        for line in lines:
                            pos += f.write(line.encode("utf-8"))
                    else:
                        a, b, _ = index[c["id"]]
                        old_f.seek(a)
                        left = b - a
                        while left:
                            chunk = old_f.read(min(left, 1 << 20))
                            if not chunk:
                                raise SweepError(f"{path} is shorter than its summary says; delete it and "
                                                 f"{sw.out / 'cells'} to run the sweep again")
                            pos += f.write(chunk)
                            left -= len(chunk)
                    new_index[c["id"]] = [start, pos, counts[c["id"]]]
        finally:
            if old_f is not None:
                old_f.close()
    return path, new_index


def _combined_current(sw: Sweep) -> bool:
    """True when summary.json and the dataset were written from exactly the current cells."""
    try:
        d = json.loads((sw.out / "summary.json").read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return False
    if d.get("cell_ids") != [c["id"] for c in sw.cells] or d.get("config") != sw.config():
        return False
    if not (sw.out / "summary.csv").is_file():
        return False
    if sw.record:
        p = sw.out / f"dataset.{sw.dataset}"
        return p.is_file() and p.stat().st_size == d.get("dataset_bytes") and all(
            not cell_paths(sw.out, c["id"])[1].exists() for c in sw.cells)
    return True


# ---- running -----------------------------------------------------------------------------------

def _progress(total: int, done: int, label: str):
    p = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                 console=Console(stderr=True), transient=True)
    return p, p.add_task(label, total=total, completed=done)


def run_sweep(sw: Sweep, workers: int = 1, ray_address: str | None = None, progress: bool = False,
              on_cell: Callable[[dict, dict], None] | None = None) -> SweepResult:
    """Run the cells of ``sw`` not already finished in ``sw.out``, then write the combined dataset and the
    summary.  ``on_cell(cell, stored)`` is called after each cell's files are written (raising in it
    stops the sweep; the cells stored so far are kept).  Cells that fail are reported together in a
    :class:`SweepError` after the others have finished."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise SweepError(f"workers must be a positive integer (local processes, or Ray CPUs with "
                         f"ray_address='local'), got {workers!r}")
    t0 = time.perf_counter()
    out = Path(sw.out)
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "sweep.json", json.dumps({**sw.config(), "source": sw.source}, indent=2) + "\n")
    cells = sw.cells
    if sw.kind == "train":
        pol_dir = str((out / "policies").resolve())
        cells = [{**c, "policies_dir": pol_dir} for c in cells]
    stored: dict[str, dict] = {}
    todo = []
    index = dataset_index(out)
    for c, full in zip(sw.cells, cells):
        d = finished(out, c, index)
        if d is None:
            todo.append((c, full))
        else:
            stored[c["id"]] = d
    skipped = len(stored)
    failures: list[str] = []
    ex = make_executor(workers, ray_address) if todo else None
    bar = _progress(len(cells), skipped, f"sweep {sw.name}") if progress and todo else None
    try:
        if bar:
            bar[0].start()
        if todo:
            for i, result, err in ex.map(run_cell, [full for _, full in todo]):
                cell = todo[i][0]
                if err is not None:
                    failures.append(f"{cell['id']} ({cell.get('agent') or cell.get('algo')} vs "
                                    f"{cell['population']}, seed {cell['seed']}): {type(err).__name__}: {err}")
                    continue
                stored[cell["id"]] = _store(out, cell, result)
                if bar:
                    bar[0].advance(bar[1])
                if on_cell is not None:
                    on_cell(cell, stored[cell["id"]])
    finally:
        if bar:
            bar[0].stop()
        if ex is not None:
            ex.close()
    if failures:
        raise SweepError(f"{len(failures)} of {len(cells)} cells failed ({len(stored)} finished cells are kept "
                         f"in {out / 'cells'}; re-run to retry the rest):\n  " + "\n  ".join(failures))
    rows = [stored[c["id"]]["row"] for c in sw.cells]
    csv_path, json_path = out / "summary.csv", out / "summary.json"
    dataset = out / f"dataset.{sw.dataset}" if sw.record else None
    if todo or not _combined_current(sw):      # nothing new and the combined files match: keep them
        dataset, new_index = _combine(sw, index)
        write_atomic(csv_path, _csv_text(rows))
        summary = {"name": sw.name, "kind": sw.kind, "config": sw.config(), "cell_ids": [c["id"] for c in sw.cells],
                   "cells": rows, "dataset": str(dataset) if dataset else None,
                   "dataset_bytes": dataset.stat().st_size if dataset else None, "dataset_cells": new_index,
                   "timings": {c["id"]: stored[c["id"]]["seconds"] for c in sw.cells},
                   "meta": {c["id"]: stored[c["id"]]["meta"] for c in sw.cells if stored[c["id"]].get("meta")}}
        write_atomic(json_path, safejson.dumps(summary, indent=2) + "\n")
        for c in sw.cells:                      # the games now sit in the dataset only
            cell_paths(out, c["id"])[1].unlink(missing_ok=True)
    return SweepResult(out=out, csv=csv_path, json=json_path, dataset=dataset, rows=rows, skipped=skipped,
                       ran=len(todo), seconds=round(time.perf_counter() - t0, 3))


def _pm(r: dict, k: str) -> str:
    p = k.split("_")[0]
    v, lo, hi = r.get(k), r.get(p + "_low"), r.get(p + "_high")
    if v is None:                      # a non-finite number is stored as null (strict JSON)
        return "n/a"
    return f"{v:.2f}" if lo is None or hi is None else f"{v:.2f}±{(hi - lo) / 2:.2f}"


def summary_rows(rows: list[dict]) -> list[dict]:
    """The compact table of a sweep, one row per cell: agent, population, beta, seed, the mean scores
    ± the half-width of their 95% CIs, the beta-weighted score, collision and timeout rates."""
    return [{"agent": r["agent"], "population": r["population"],
             "beta": "" if r["beta"] is None else f"{r['beta']:g}", "seed": r["seed"],
             "agent_score": _pm(r, "agent_score"), "human_score": _pm(r, "human_score"),
             "welfare": _pm(r, "welfare"),
             "weighted": "" if r["weighted_score"] is None else f"{r['weighted_score']:.2f}",
             "collision": round(r["collision_rate"], 4), "timeout": round(r["timeout_rate"], 4)}
            for r in rows]


__all__ = ["Sweep", "SweepResult", "SweepError", "GridSpec", "BoardSpec", "TrainSpec", "load_sweep",
           "parse_sweep", "make_cells", "run_cell", "run_sweep", "summary_rows", "make_executor",
           "finished", "cell_paths", "beta_agents", "ROW_KEYS"]
