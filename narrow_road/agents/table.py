"""Study policy tables as agents, and any policy of ours as a study table.

A study table maps ``"<blue> <red>,<prev blue> <prev red>"`` to blue's (the agent's) action label
(``left|stay|down|up``); ``a-9`` is "no previous position" (see :mod:`narrow_road.grid.states`).
:class:`TablePolicy` loads one into a dense lookup over ``state_index(..., velocity=True)`` so ``act``
is one fancy-index for the whole batch.  With ``side=HUMAN`` it plays the table *as the human* by
mirroring the board (column ``c -> n-1-c``, agent <-> human), which is why ``table:PATH#NAME`` is a
humans SPEC as well as an agent SPEC.

:func:`table_from_policy` goes the other way: it asks any :class:`~narrow_road.policy.Policy`
(batched, one call) for blue's action in every state of the study's table format, so a policy of this
toolkit can be played in the original web game.  :func:`write_policy_file` / :func:`load_table` read
and write the policy-file format agreed in ``notes/interfaces.md`` (an export also works as input).

Which states a table has.  :func:`~narrow_road.grid.states.reachable_velocity_states` enumerates the states the agent can be
asked about under the web game's rules (reachable from the start by any legal moves of both, game not
over, agent not parked): **492 for n = 6, not the study's 601**.  The study's tables are not a
reachability set but a local product (checked key for key on the shared export,
:func:`study_velocity_states`): every (blue, prev blue) that is one legal agent move apart with
neither on ``a1``, times every (red, prev red) one legal human move apart where red's ``a6`` is
absorbing (from ``a6`` only stay), with the two current cells different and the two previous cells
different, plus the start key ``a6 a1,a-9 a-9``.  The 109 extra keys are (i) 80 states with the
human on its destination ``a6`` or in ``b6`` (besides those in (ii) and (iii)) (the study's planning model let the game go on after the
human's arrival), (ii) 4 head-on road swaps (``a2 a3,a3 a2``: the study's model did not count a swap
as a collision, the web game does), (iii) 25 states with the agent in ``b1`` having stayed there,
which no game can reach (the agent's arrival on ``a1`` ends its part).  Mirrored, (i) is exactly what
the human side needs for the states where the agent is parked, so the study tables cover every state
a mirrored human meets.  :func:`table_from_policy` writes the study's key set by default
(``states="study"``) so round trips are exact; ``states="reachable"`` writes the 492 only.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from narrow_road.data import safejson
from narrow_road.files import write_atomic
from narrow_road.grid.rules import (
    AGENT, HUMAN, N_ACTIONS, NONE, STAY, GridConfig, action_label, parse_action,
)
from narrow_road.grid.states import (decode_index, n_states, parse_table_key, reachable_velocity_states, state_index,
                                     table_key)
from narrow_road.policy import Observation, Policy
from narrow_road.registry import register_agent_prefix, register_humans_prefix

META_KEY = "narrow_road"
GAMES_KEY = "all-games"


class TableError(ValueError):
    """A table that cannot be played: malformed key or label, illegal action, missing state."""


# ---- state sets -----------------------------------------------------------------------------

def mirror_cfg(cfg: GridConfig) -> GridConfig:
    """The board seen from the other end (bay columns b -> n+1-b)."""
    return cfg if cfg.bays is None else cfg.with_(bays=tuple(cfg.n + 1 - b for b in cfg.bays))


def mirror_cells(cfg: GridConfig, cells) -> np.ndarray:
    """Column c -> n-1-c in the same row; NONE stays NONE (vectorised)."""
    c = np.asarray(cells)
    m = (c // cfg.n) * cfg.n + (cfg.n - 1 - c % cfg.n)
    return np.where(c == NONE, NONE, m)


def study_velocity_states(cfg: GridConfig):
    """The key set of the study's tables (601 states for n = 6; see the module doc), as
    (agent, human, agent_prev, human_prev) arrays sorted by state index."""
    a_goal, h_goal = cfg.goal
    cells = np.flatnonzero(cfg.exists)
    B, H = [], []
    for p in cells:
        for x in range(N_ACTIONS):
            ca, ch = cfg.move[AGENT, p, x], cfg.move[HUMAN, p, x]
            if ca >= 0 and ca != a_goal and p != a_goal:
                B.append((ca, p))
            if ch >= 0 and (p != h_goal or x == STAY):
                H.append((ch, p))
    B, H = np.array(sorted(set(B))), np.array(sorted(set(H)))
    a, ap = np.repeat(B[:, 0], len(H)), np.repeat(B[:, 1], len(H))
    h, hp = np.tile(H[:, 0], len(B)), np.tile(H[:, 1], len(B))
    ok = (a != h) & (ap != hp)
    idx = state_index(cfg, a[ok], h[ok], ap[ok], hp[ok], velocity=True)
    start = state_index(cfg, *cfg.start, NONE, NONE, velocity=True)
    idx = np.unique(np.append(idx, start))
    return tuple(np.asarray(x) for x in decode_index(cfg, idx, velocity=True))


# ---- the table as a policy --------------------------------------------------------------------

def _build_lut(cfg: GridConfig, table: dict, name: str) -> np.ndarray:
    if not isinstance(table, dict) or not table:
        raise TableError(f"table {name!r} is empty or not an object of key -> action")
    lut = np.full(n_states(cfg, True), -1, dtype=np.int8)
    for key, label in table.items():
        if not isinstance(key, str) or not isinstance(label, str):
            raise TableError(f"table {name!r}: entry {key!r}: {label!r} is not text -> text")
        try:
            a, h, ap, hp = parse_table_key(cfg, key)
            act = parse_action(AGENT, label)
        except ValueError as e:
            raise TableError(f"table {name!r}: entry {key!r}: {e}") from None
        if a == NONE or h == NONE:
            raise TableError(f"table {name!r}: entry {key!r}: current positions cannot be a-9")
        if not cfg.legal[AGENT, a, act]:
            raise TableError(f"table {name!r}: entry {key!r}: {label!r} is illegal for blue there")
        lut[state_index(cfg, a, h, ap, hp, velocity=True)] = act
    return lut


class TablePolicy(Policy):
    """A study table played by lookup.  ``side=HUMAN`` plays it as the human (mirrored board).

    A state the table lacks raises :class:`TableError` naming the key, unless ``fallback="stay"``.
    At construction every state the side can meet under the rules must be in the table (else
    TableError listing how many are missing and one example), unless a fallback is given.
    """

    batch_independent = True   # each game's action depends on its own observation only

    def __init__(self, cfg: GridConfig, table: dict, name: str = "table", side: int = AGENT,
                 fallback: str | None = None):
        if fallback not in (None, "stay"):
            raise TableError(f"fallback must be None or 'stay', got {fallback!r}")
        self.cfg, self.table, self.name, self.side, self.fallback = cfg, table, name, side, fallback
        self._luts: dict[int, np.ndarray] = {}
        self._lut(side)

    def _view_cfg(self, side: int) -> GridConfig:
        return self.cfg if side == AGENT else mirror_cfg(self.cfg)

    def _lut(self, side: int) -> np.ndarray:
        if side not in self._luts:
            vc = self._view_cfg(side)
            lut = _build_lut(vc, self.table, self.name)
            if self.fallback is None:
                self._check_coverage(side, vc, lut)
            self._luts[side] = lut
        return self._luts[side]

    def _check_coverage(self, side, vc, lut):
        a, h, ap, hp = reachable_velocity_states(self.cfg, include_parked=(side == HUMAN))
        if side == HUMAN:
            a, h, ap, hp = (mirror_cells(self.cfg, x) for x in (h, a, hp, ap))
        miss = lut[state_index(vc, a, h, ap, hp, velocity=True)] < 0
        if miss.any():
            i = int(np.flatnonzero(miss)[0])
            key = table_key(vc, a[i], h[i], ap[i], hp[i])
            raise TableError(
                f"table {self.name!r} lacks {int(miss.sum())} of the {len(miss)} states the "
                f"{'agent' if side == AGENT else 'human (mirrored)'} can meet on this board, "
                f"e.g. {key!r} (pass fallback='stay' to play stay there)")

    def reset(self, cfg, side, batch, rng):
        if (cfg.n, cfg.bays) != (self.cfg.n, self.cfg.bays):
            raise TableError(f"table {self.name!r} was loaded for n={self.cfg.n} bays={self.cfg.bays}, "
                             f"not n={cfg.n} bays={cfg.bays}")
        self.side, self.batch = side, batch
        self._lut(side)

    def _view(self, obs: Observation):
        """(blue, red, prev blue, prev red) as the table sees them."""
        if obs.side == AGENT:
            return obs.me, obs.other, obs.me_prev, obs.other_prev
        m = lambda x: mirror_cells(self.cfg, x)  # noqa: E731
        return m(obs.me), m(obs.other), m(obs.me_prev), m(obs.other_prev)

    def act(self, obs: Observation, rng=None) -> np.ndarray:
        lut = self._lut(obs.side)
        vc = self._view_cfg(obs.side)
        b, r, bp, rp = self._view(obs)
        act = lut[state_index(vc, b, r, bp, rp, velocity=True)].astype(np.int64)
        ask = np.asarray(obs.active, bool).copy()
        if obs.side == AGENT:
            ask &= obs.me != self.cfg.goal[AGENT]      # a parked agent does not choose
        missing = ask & (act < 0)
        if missing.any():
            if self.fallback is None:
                i = int(np.flatnonzero(missing)[0])
                key = table_key(vc, b[i], r[i], bp[i], rp[i])
                raise TableError(f"table {self.name!r} has no entry {key!r} (episode {i}"
                                 f"{', mirrored for the human side' if obs.side == HUMAN else ''})")
        act[~ask | (act < 0)] = STAY
        return act

    def action_probs(self, obs: Observation) -> np.ndarray:
        a = self.act(obs)
        p = np.zeros((len(a), N_ACTIONS))
        p[np.arange(len(a)), a] = 1.0
        return p

    def __repr__(self):
        return f"<TablePolicy {self.name} side={'agent' if self.side == AGENT else 'human'}>"


# ---- policies -> tables --------------------------------------------------------------------------

def table_from_policy(policy: Policy, cfg: GridConfig, *, states: str = "study",
                      rng: np.random.Generator | None = None) -> dict[str, str]:
    """Blue's action of ``policy`` (playing the agent) in every state of the table -> study-format
    dict.  One batched ``act`` call.  ``states``: ``"study"`` (the study's key set, 601 for n=6) or
    ``"reachable"`` (the states the agent can meet under the rules, 492 for n=6)."""
    if states == "study":
        a, h, ap, hp = study_velocity_states(cfg)
        ra, rh, rap, rhp, rdep = reachable_velocity_states(cfg, with_depth=True)
        depth = dict(zip(state_index(cfg, ra, rh, rap, rhp, velocity=True).tolist(), rdep.tolist()))
        idx = state_index(cfg, a, h, ap, hp, velocity=True)
        # unreachable states: the fewest columns either player must have travelled
        lb = np.maximum(cfg.progress(AGENT, a), cfg.progress(HUMAN, h))
        t = np.array([depth.get(i, int(lb[k])) for k, i in enumerate(idx.tolist())], dtype=np.int64)
    elif states == "reachable":
        a, h, ap, hp, t = reachable_velocity_states(cfg, with_depth=True)
    else:
        raise ValueError(f"states must be 'study' or 'reachable', got {states!r}")
    rng = rng if rng is not None else np.random.default_rng(0)
    B = len(a)
    policy.reset(cfg, AGENT, B, rng)
    obs = Observation(cfg, AGENT, a, h, ap, hp, t, np.ones(B, bool))
    acts = np.asarray(policy.act(obs, rng), dtype=np.int64)
    if acts.shape != (B,):
        raise TableError(f"{policy!r} returned actions of shape {acts.shape}, expected ({B},)")
    bad = ~cfg.legal[AGENT, a, np.clip(acts, 0, N_ACTIONS - 1)] | (acts < 0) | (acts >= N_ACTIONS)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise TableError(f"{policy!r} chose illegal action {int(acts[i])} in state "
                         f"{table_key(cfg, a[i], h[i], ap[i], hp[i])!r}")
    return {table_key(cfg, a[i], h[i], ap[i], hp[i]): action_label(AGENT, int(acts[i])) for i in range(B)}


def write_policy_file(path, tables: dict[str, dict[str, str]], meta: dict | None = None) -> Path:
    """Write tables (name -> study table) plus optional metadata as a policy file, atomically."""

    if META_KEY in tables or GAMES_KEY in tables:
        raise TableError(f"a table cannot be named {META_KEY!r} or {GAMES_KEY!r}")
    doc = dict(tables)
    if meta is not None:
        doc[META_KEY] = meta
    return write_atomic(path, json.dumps(doc, indent=1, default=lambda o: o.item()
                                         if isinstance(o, np.generic) else str(o)) + "\n")


def read_policy_file(path) -> tuple[dict[str, dict[str, str]], dict]:
    """(tables, metadata) of a policy file or a study export."""
    path = Path(path)
    try:
        doc = safejson.load_file(path, "policy file or study export", duplicates="keep")
    except safejson.JSONFileError as e:
        raise TableError(str(e)) from None
    if not isinstance(doc, dict):
        raise TableError(f"{path}: expected a JSON object of table name -> table")
    meta = doc.get(META_KEY) if isinstance(doc.get(META_KEY), dict) else {}
    # a table with a repeated key (or a table name given twice) is ambiguous: it is left out
    twice = {k for k, _ in getattr(doc, "duplicates", [])}
    tables = {k: dict(v) for k, v in doc.items() if k not in (META_KEY, GAMES_KEY) and k not in twice
              and isinstance(v, dict) and v and not getattr(v, "duplicates", None)
              and all(isinstance(x, str) for x in v.values())}
    return tables, meta


def _raw_keys(path) -> set:
    try:
        return set(safejson.load_file(path, duplicates="keep"))
    except (safejson.JSONFileError, TypeError):
        return set()


def load_table(path, name: str | None = None) -> dict[str, str]:
    """Table ``name`` from a policy file or export; ``name=None`` if the file holds exactly one."""
    tables, _ = read_policy_file(path)
    if not tables:
        raise TableError(f"{path}: holds no policy table")
    if name is None or name == "":
        if len(tables) != 1:
            raise TableError(f"{path} holds {len(tables)} tables; name one with #NAME: {', '.join(sorted(tables))}")
        return next(iter(tables.values()))
    if name not in tables:
        if name in _raw_keys(path):
            raise TableError(f"{path}: {name!r} is not a table of key -> action label")
        raise TableError(f"{path}: no table {name!r}; it holds: {', '.join(sorted(tables))}")
    return tables[name]


def parse_spec(rest: str) -> tuple[str, str | None]:
    """``PATH#NAME`` -> (PATH, NAME); ``PATH`` -> (PATH, None)."""
    path, _, name = rest.rpartition("#") if "#" in rest else (rest, "", "")
    return path, (name or None)


def _from_spec(rest: str, cfg: GridConfig, side: int, fallback=None, **_):
    path, name = parse_spec(rest)
    table = load_table(path, name)
    return TablePolicy(cfg, table, name=name or Path(path).stem, side=side, fallback=fallback)


@register_agent_prefix("table", "PATH#NAME (a table of a study export or policy file)")
def _agent_table(rest: str, cfg: GridConfig, **kw):
    return _from_spec(rest, cfg, AGENT, **kw)


@register_humans_prefix("table", "PATH#NAME (a study table played as the human, mirrored)")
def _humans_table(rest: str, cfg: GridConfig, **kw):
    return _from_spec(rest, cfg, HUMAN, **kw)
