"""The agent as played: what the study's logged agent moves show, not what its exported table says.

An export holds, per data-gathering behavior, a policy table and the games played against it.  The two
need not agree: the study's ``randomBehavior`` did not play its table (on the shared export 609 of the
933 logged moves of its 82 scored games differ from it, in every one of those games), and in general a
behavior's table can change during a study.  This module checks which agent each game was really played
against and builds that agent.

**Agreement** (:func:`agreement`): every logged agent move of a scored game where the agent is not yet
parked on its destination (a parked agent does not choose) is compared with the behavior's table in the
same state - the table's own key, ``(agent, human, agent_prev, human_prev)`` before the move.  Per
behavior: moves, agreeing moves, the games with a differing move, and

* a **change point** in the export's game order (the order the study's ids follow): the split of the
  games into a first and a second run that maximises the two-run Bernoulli likelihood of the per-move
  agreement, its likelihood-ratio statistic and a permutation p-value (the games' order shuffled,
  seeded); significant (p < 0.01) with the two runs' agreement rates;
* a **fresh-uniform test**: are the logged moves consistent with a fresh uniform draw over the agent's
  legal actions at every move?  Conditional on the states visited, three statistics are compared with
  their distribution under that hypothesis (Monte Carlo, ``reps`` seeded redraws of every move):
  the pooled chi-square of the action counts per state against uniform-over-legal, the number of
  agreements with the table (two-sided), and - as a plain fact against any fixed table - the number of
  states seen more than once with more than one action;
* a **verdict**: ``table`` (every move agrees), ``not-table`` (the agreement with the table is what
  chance gives, p >= 0.01), ``changed`` (a significant change point) or ``partial`` (neither), and the
  **table weight** ``w``: 1 for ``table``, 0 for ``not-table``, else the share of moves explained by the
  table beyond chance, ``w = (r - c) / (1 - c)`` clipped to [0, 1], where ``r`` is the agreement rate and
  ``c`` the mean chance of agreeing (``1 / #legal``).

**The played agent** (:class:`PlayedPolicy`, SPEC ``played:EXPORT#BEHAVIOR``): per state, the empirical
distribution of the logged agent actions in that state (all scored games of the behavior; a state where
the logs show one action is deterministic, several actions make it stochastic, in proportion); where the
logs are silent, ``w * table + (1 - w) * rest`` (a missing table entry counts as ``rest``), where ``rest``
is a uniform draw over the legal actions if the fresh-uniform test accepts, else the behavior's logged
action frequencies pooled over the states of the same class - the same legal actions and the same last
agent move (first move / stayed / moved) - with one pseudo-count per legal action.  So a behavior that
played its table is its table off the logs too.  ``action_probs`` is exact; the policy is Markov
(tabulated by the engine).  A parked agent stays.  An EXPORT without a table for the behavior (a dataset
file, or a behavior named by a SPEC) gets ``w = 0``.

**What the shared export shows** (``narrow-road replay EXPORT``, seed 0, 2000 redraws): the semi-careful,
aggressive and semi-aggressive agents played their tables exactly (1055, 334 and 436 moves).  The
random agent did not play its table (324 of 933 moves agree, all 82 games have a differing move, no
change point: p = 0.39) - but neither did it draw afresh uniformly: the pooled chi-square is 1035 on
293 degrees of freedom (Monte Carlo p < 0.001), it stayed on 65% of its moves where uniform gives 38%,
and stays are sticky (72% stays after a stay, 53% after a move), and 63 of the 94 states it met more
than once show more than one action, so it was no fixed table either.  Its played agent is therefore its
logged moves, and the pooled frequencies (not a uniform draw) where the logs are silent.
"""
from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from narrow_road.data.io import DatasetError, read_dataset
from narrow_road.data.records import Dataset
from narrow_road.data.study import ExportError, read_export
from narrow_road.grid.rules import AGENT, N_ACTIONS, NONE, STAY, GridConfig, parse_action
from narrow_road.grid.states import decode_index, n_states, parse_table_key, state_index
from narrow_road.policy import Observation, Policy, sample_legal
from narrow_road.registry import register_agent_prefix

ALPHA = 0.01          # significance level of the change-point and uniform tests


class PlayedError(ValueError):
    """An export / behavior the played agent cannot be built from; the message says which."""


# ---- the logged agent moves ---------------------------------------------------------------------

@dataclass
class Moves:
    """The logged agent moves of one behavior (agent not parked), in game order."""

    game: np.ndarray      # (M,) index into game_ids
    state: np.ndarray     # (M,) velocity state index
    action: np.ndarray    # (M,) logged action code
    game_ids: list[str]


def agent_moves(ds: Dataset, behavior: str, cfg: GridConfig) -> Moves:
    """Every logged agent move of the scored games of ``behavior`` where the agent is not yet parked."""
    gs, st, ac, ids = [], [], [], []
    goal = cfg.goal[AGENT]
    for g in ds.games:
        if g.behavior != behavior or not g.scored:
            continue
        if (g.n, g.bays) != (cfg.n, cfg.bays):
            raise PlayedError(f"game {g.game_id} of {behavior} was played on n={g.n} bays={g.bays}, "
                              f"not on n={cfg.n} bays={cfg.bays}")
        a, h = np.asarray(g.agent_cells, np.int64), np.asarray(g.human_cells, np.int64)
        ap = np.concatenate([[NONE], a[:-1]]) if len(a) else a
        hp = np.concatenate([[NONE], h[:-1]]) if len(h) else h
        keep = a != goal
        gs.append(np.full(int(keep.sum()), len(ids)))
        st.append(state_index(cfg, a[keep], h[keep], ap[keep], hp[keep], velocity=True))
        ac.append(np.asarray(g.agent_actions, np.int64)[keep])
        ids.append(g.game_id)
    cat = (lambda x: np.concatenate(x).astype(np.int64)) if ids else (lambda x: np.zeros(0, np.int64))
    return Moves(cat(gs), cat(st), cat(ac), ids)


def table_lut(cfg: GridConfig, table: dict | None) -> np.ndarray:
    """(n_states,) the table's action per velocity state, -1 where it has no (legal) entry."""
    lut = np.full(n_states(cfg, True), -1, np.int64)
    for key, label in (table or {}).items():
        try:
            a, h, ap, hp = parse_table_key(cfg, key)
            act = parse_action(AGENT, label)
        except ValueError:
            continue
        if a != NONE and h != NONE and cfg.legal[AGENT, a, act]:
            lut[state_index(cfg, a, h, ap, hp, velocity=True)] = act
    return lut


def _legal_of_states(cfg: GridConfig, state: np.ndarray) -> np.ndarray:
    a = decode_index(cfg, state, velocity=True)[0]
    return cfg.legal[AGENT, a]


# ---- agreement, change point, uniform test --------------------------------------------------------

@dataclass
class ChangePoint:
    after_game: str | None    # the last game of the first run (None: no split)
    index: int                # games in the first run
    rate_before: float
    rate_after: float
    lr: float                 # 2 * log-likelihood ratio of two runs vs one
    p_value: float
    significant: bool


@dataclass
class UniformTest:
    """Are the logged moves consistent with a fresh uniform legal draw per move? (module doc)"""

    moves: int
    chi2: float
    chi2_df: int
    chi2_p: float             # Monte Carlo, P(chi2 >= observed) under fresh uniform
    table_agree: int
    table_agree_expected: float
    table_agree_p: float      # two-sided Monte Carlo
    repeated_states: int      # states seen more than once
    inconsistent_states: int  # ... of which with more than one logged action (0 for any fixed table)
    reps: int
    consistent: bool          # both p-values >= ALPHA
    stay_rate: float = float("nan")             # share of logged stays
    stay_rate_uniform: float = float("nan")     # ... expected under fresh uniform
    stay_after_stay: float = float("nan")       # share of stays where the agent stayed the move before
    stay_after_move: float = float("nan")       # ... where it moved the move before


@dataclass
class BehaviorAgreement:
    behavior: str
    has_table: bool
    games: int
    moves: int
    agree: int
    disagreeing_games: list[str]
    chance_rate: float        # mean 1/#legal over the moves: the agreement a fresh uniform draw gives
    table_weight: float       # w of the played agent (module doc)
    verdict: str              # table | not-table | changed | partial | no-table
    change: ChangePoint | None = None
    uniform: UniformTest | None = None
    per_game: list[dict] = field(default_factory=list)   # game, moves, agree

    @property
    def rate(self) -> float:
        return self.agree / self.moves if self.moves else float("nan")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["rate"] = self.rate
        return d


def _bern_ll(k, n):
    k, n = np.asarray(k, float), np.asarray(n, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.where(n > 0, k / np.maximum(n, 1), 0.0)
        t1 = np.where(k > 0, k * np.log(np.where(p > 0, p, 1)), 0.0)
        t2 = np.where(n - k > 0, (n - k) * np.log(np.where(p < 1, 1 - p, 1)), 0.0)
    return t1 + t2


def _max_split_lr(agree_g: np.ndarray, moves_g: np.ndarray):
    """max over splits (first i games | the rest) of 2 * (ll(two runs) - ll(one run)); also the argmax."""
    K, N = np.cumsum(agree_g, axis=-1), np.cumsum(moves_g, axis=-1)
    kt, nt = K[..., -1:], N[..., -1:]
    k1, n1 = K[..., :-1], N[..., :-1]
    lr = 2 * (_bern_ll(k1, n1) + _bern_ll(kt - k1, nt - n1) - _bern_ll(kt, nt))
    if lr.shape[-1] == 0:
        return np.zeros(lr.shape[:-1]), np.zeros(lr.shape[:-1], np.int64)
    return lr.max(axis=-1), lr.argmax(axis=-1)


def change_point(game_ids, agree_g, moves_g, rng: np.random.Generator, reps: int = 500) -> ChangePoint:
    agree_g, moves_g = np.asarray(agree_g, float), np.asarray(moves_g, float)
    G = len(agree_g)
    if G < 2 or moves_g.sum() == 0:
        return ChangePoint(None, G, float("nan"), float("nan"), 0.0, 1.0, False)
    lr, i = _max_split_lr(agree_g, moves_g)
    i = int(i) + 1
    perm = np.argsort(rng.random((reps, G)), axis=1)
    lr_null, _ = _max_split_lr(agree_g[perm], moves_g[perm])
    p = float((1 + np.sum(lr_null >= lr - 1e-9)) / (reps + 1))
    rb = agree_g[:i].sum() / max(moves_g[:i].sum(), 1)
    ra = agree_g[i:].sum() / max(moves_g[i:].sum(), 1)
    return ChangePoint(game_ids[i - 1], i, float(rb), float(ra), float(lr), p, bool(p < ALPHA and lr > 0))


def uniform_test(cfg: GridConfig, moves: Moves, lut: np.ndarray | None, rng: np.random.Generator,
                 reps: int = 2000) -> UniformTest:
    """Monte Carlo test of "a fresh uniform draw over the legal actions at every move" (module doc)."""
    M = len(moves.action)
    legal = _legal_of_states(cfg, moves.state)
    k = legal.sum(axis=1)
    uniq, inv = np.unique(moves.state, return_inverse=True)
    S = len(uniq)
    legal_s = _legal_of_states(cfg, uniq)
    n_s = np.bincount(inv, minlength=S).astype(float)
    E = np.where(legal_s, (n_s / np.maximum(legal_s.sum(1), 1))[:, None], 0.0)

    def chi(counts):   # counts (..., S, 4)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(E > 0, (counts - E) ** 2 / np.where(E > 0, E, 1), 0.0)
        return t.sum(axis=(-2, -1))

    obs_c = np.bincount(inv * N_ACTIONS + moves.action, minlength=S * N_ACTIONS).reshape(S, N_ACTIONS)
    chi_obs = float(chi(obs_c))
    # redraw every move uniformly among its legal actions, reps times
    u = rng.random((reps, M))
    rank = np.minimum((u * k).astype(np.int64), k - 1)
    order = np.cumsum(legal, axis=1) - 1
    sim = np.argmax(legal[None] & (order[None] == rank[..., None]), axis=2)      # (reps, M)
    flat = (np.arange(reps)[:, None] * S + inv[None]) * N_ACTIONS + sim
    sim_c = np.bincount(flat.ravel(), minlength=reps * S * N_ACTIONS).reshape(reps, S, N_ACTIONS)
    chi_sim = chi(sim_c)
    chi_p = float((1 + np.sum(chi_sim >= chi_obs - 1e-9)) / (reps + 1))
    if lut is not None:
        t = lut[moves.state]
        agree_obs = int(np.sum(moves.action == t))
        agree_sim = np.sum(sim == t[None], axis=1)
        lo = (1 + np.sum(agree_sim <= agree_obs)) / (reps + 1)
        hi = (1 + np.sum(agree_sim >= agree_obs)) / (reps + 1)
        agree_p = float(min(1.0, 2 * min(lo, hi)))
        expected = float(np.sum(np.where(t >= 0, 1.0 / k, 0.0)))
    else:
        agree_obs, agree_p, expected = 0, 1.0, 0.0
    distinct = np.zeros(S, np.int64)
    np.add.at(distinct, np.arange(S), (obs_c > 0).sum(axis=1))
    rep_states = int(np.sum(n_s > 1))
    inconsistent = int(np.sum((n_s > 1) & (distinct > 1)))
    df = int(np.sum(np.maximum(legal_s.sum(1) - 1, 0)))
    a, _, ap, _ = decode_index(cfg, moves.state, velocity=True)
    stay = moves.action == STAY
    rate = lambda m: float(stay[m].mean()) if m.any() else float("nan")  # noqa: E731
    return UniformTest(M, chi_obs, df, chi_p, agree_obs, expected, agree_p, rep_states, inconsistent,
                       reps, bool(chi_p >= ALPHA and agree_p >= ALPHA),
                       rate(np.ones(M, bool)), float(np.mean(1.0 / k)) if M else float("nan"),
                       rate(ap == a), rate((ap != a) & (ap != NONE)))


def behavior_agreement(ds: Dataset, behavior: str, table: dict | None, cfg: GridConfig,
                       seed: int = 0, reps: int = 2000) -> BehaviorAgreement:
    """Agreement of ``behavior``'s logged agent moves with ``table`` (module doc)."""
    rng = np.random.default_rng(seed)
    mv = agent_moves(ds, behavior, cfg)
    G, M = len(mv.game_ids), len(mv.action)
    lut = table_lut(cfg, table) if table else None
    legal = _legal_of_states(cfg, mv.state)
    chance = float(np.mean(1.0 / legal.sum(axis=1))) if M else float("nan")
    if lut is None:
        ut = uniform_test(cfg, mv, None, rng, reps) if M else None
        return BehaviorAgreement(behavior, False, G, M, 0, [], chance, 0.0, "no-table", None, ut,
                                 [{"game": gid, "moves": int(np.sum(mv.game == i)), "agree": 0}
                                  for i, gid in enumerate(mv.game_ids)])
    ok = mv.action == lut[mv.state]
    agree_g = np.bincount(mv.game, weights=ok, minlength=G)
    moves_g = np.bincount(mv.game, minlength=G).astype(float)
    bad = [gid for i, gid in enumerate(mv.game_ids) if agree_g[i] < moves_g[i]]
    cp = change_point(mv.game_ids, agree_g, moves_g, rng)
    ut = uniform_test(cfg, mv, lut, rng, reps) if M else None
    agree = int(ok.sum())
    if agree == M:
        verdict, w = "table", 1.0
    elif ut is not None and ut.table_agree_p >= ALPHA:
        verdict, w = "not-table", 0.0
    else:
        verdict = "changed" if cp.significant else "partial"
        w = float(np.clip((agree / M - chance) / (1 - chance), 0.0, 1.0))
    per_game = [{"game": gid, "moves": int(moves_g[i]), "agree": int(agree_g[i])}
                for i, gid in enumerate(mv.game_ids)]
    return BehaviorAgreement(behavior, True, G, M, agree, bad, chance, w, verdict, cp, ut, per_game)


def agreement(ds: Dataset, tables: dict[str, dict], cfg: GridConfig | None = None,
              seed: int = 0, reps: int = 2000) -> list[BehaviorAgreement]:
    """:func:`behavior_agreement` for every behavior of ``ds`` (sorted by name)."""
    cfg = cfg or GridConfig()
    out = []
    for b in ds.behaviors():
        boards = {(g.n, g.bays) for g in ds.games if g.behavior == b and g.scored}
        c = cfg if len(boards) != 1 else cfg.with_(n=next(iter(boards))[0], bays=next(iter(boards))[1])
        out.append(behavior_agreement(ds, b, tables.get(b), c, seed, reps))
    return out


# ---- the played agent ------------------------------------------------------------------------

class PlayedPolicy(Policy):
    """The agent as its logs show it (module doc).  Plays the agent side only."""

    markov = True
    batch_independent = True

    def __init__(self, cfg: GridConfig, probs: np.ndarray, counts: np.ndarray, name: str = "played",
                 info: BehaviorAgreement | None = None):
        self.cfg, self.probs, self.counts, self.name, self.info = cfg, probs, counts, name, info
        self.side = AGENT

    def reset(self, cfg, side, batch, rng):
        if side != AGENT:
            raise PlayedError(f"{self.name} is an agent as played; it cannot play the human side")
        if (cfg.n, cfg.bays) != (self.cfg.n, self.cfg.bays):
            raise PlayedError(f"{self.name} was built for n={self.cfg.n} bays={self.cfg.bays}, "
                              f"not n={cfg.n} bays={cfg.bays}")
        super().reset(cfg, side, batch, rng)

    def action_probs(self, obs: Observation) -> np.ndarray:
        idx = state_index(self.cfg, obs.agent, obs.human, obs.agent_prev, obs.human_prev, velocity=True)
        p = self.probs[idx].copy()
        still = ~np.asarray(obs.active, bool) | (obs.agent == self.cfg.goal[AGENT])
        if still.any():
            p[still] = 0.0
            p[still, STAY] = 1.0
        return p

    def act(self, obs: Observation, rng: np.random.Generator) -> np.ndarray:
        p = self.action_probs(obs)
        if rng is None:
            if np.all(p.max(axis=1) == 1.0):
                return p.argmax(axis=1)
            raise PlayedError(f"{self.name} is stochastic in these states; it needs the game's generator")
        return sample_legal(obs.legal, p, rng)

    @property
    def observed_states(self) -> int:
        return int(np.sum(self.counts.sum(axis=1) > 0))

    def __repr__(self):
        return f"<PlayedPolicy {self.name}>"


def _classes(cfg: GridConfig, state: np.ndarray) -> np.ndarray:
    """Pooling class of each state: (legal-action set of the agent's cell) x (first move | stayed | moved)."""
    a, _, ap, _ = decode_index(cfg, state, velocity=True)
    legal = cfg.legal[AGENT, a].astype(np.int64)
    code = legal @ (1 << np.arange(N_ACTIONS))
    last = np.where(ap == NONE, 0, np.where(ap == a, 1, 2))
    return code * 3 + last


def pooled_probs(cfg: GridConfig, mv: Moves) -> np.ndarray:
    """(n_states, 4): the logged action frequencies pooled over the states of the same class (same legal
    actions, same last agent move: first / stayed / moved), one pseudo-count per legal action."""
    N = n_states(cfg, True)
    allc = _classes(cfg, np.arange(N))
    C = int(allc.max()) + 1
    cnt = np.bincount(_classes(cfg, mv.state) * N_ACTIONS + mv.action,
                      minlength=C * N_ACTIONS).reshape(C, N_ACTIONS).astype(float)
    legal = cfg.legal[AGENT, decode_index(cfg, np.arange(N), velocity=True)[0]]
    p = np.where(legal, cnt[allc] + 1.0, 0.0)
    tot = p.sum(axis=1, keepdims=True)
    p = np.where(tot > 0, p / np.maximum(tot, 1e-300), 0.0)
    p[tot[:, 0] == 0, STAY] = 1.0
    return p


def played_policy(ds: Dataset, behavior: str, table: dict | None, cfg: GridConfig | None = None,
                  name: str | None = None, info: BehaviorAgreement | None = None) -> PlayedPolicy:
    """Build the played agent of ``behavior`` from ``ds``'s logged moves and its ``table`` (module doc)."""
    cfg = cfg or GridConfig()
    if not any(g.behavior == behavior and g.scored for g in ds.games):
        have = ", ".join(ds.behaviors()) or "none"
        raise PlayedError(f"no scored games of behavior {behavior!r} (behaviors: {have})")
    info = info or behavior_agreement(ds, behavior, table, cfg, reps=200)
    mv = agent_moves(ds, behavior, cfg)
    N = n_states(cfg, True)
    counts = np.bincount(mv.state * N_ACTIONS + mv.action, minlength=N * N_ACTIONS).reshape(N, N_ACTIONS)
    counts = counts.astype(float)
    me = decode_index(cfg, np.arange(N), velocity=True)[0]
    legal = cfg.legal[AGENT, me].astype(float)
    nl = legal.sum(axis=1, keepdims=True)
    uni = np.where(nl > 0, legal / np.maximum(nl, 1), 0.0)
    uni[nl[:, 0] == 0, STAY] = 1.0
    fb = uni.copy() if (info.uniform is None or info.uniform.consistent or not mv.action.size) \
        else pooled_probs(cfg, mv)
    w = info.table_weight
    if table and w > 0:
        lut = table_lut(cfg, table)
        has = lut >= 0
        onehot = np.zeros((N, N_ACTIONS))
        onehot[np.flatnonzero(has), lut[has]] = 1.0
        fb[has] = w * onehot[has] + (1 - w) * fb[has]
    tot = counts.sum(axis=1, keepdims=True)
    probs = np.where(tot > 0, counts / np.maximum(tot, 1), fb)
    return PlayedPolicy(cfg, probs, counts, name=name or f"played:{behavior}", info=info)


# ---- the SPEC played:EXPORT#BEHAVIOR ----------------------------------------------------------------

@lru_cache(maxsize=8)
def _read_source(path: str, mtime: float, size: int, n: int, bays):
    cfg = GridConfig(n=n, bays=bays)
    if Path(path).suffix.lower() in (".jsonl", ".parquet"):
        return read_dataset(path), {}
    ex = read_export(path, cfg)
    return ex.dataset, ex.tables


def read_source(path, cfg: GridConfig | None = None) -> tuple[Dataset, dict]:
    """(dataset, tables) of a study export (or a .jsonl/.parquet dataset, which has no tables); cached
    on the file's path, modification time and size."""
    cfg = cfg or GridConfig()
    p = Path(path)
    if not p.is_file():
        raise PlayedError(f"{path}: no such file")
    st = os.stat(p)
    try:
        return _read_source(str(p.resolve()), st.st_mtime, st.st_size, cfg.n, cfg.bays)
    except (ExportError, DatasetError) as e:
        raise PlayedError(str(e)) from None


def played_agent(export, behavior: str, cfg: GridConfig | None = None) -> PlayedPolicy:
    """The played agent of ``behavior`` in the export (or dataset) at ``export``."""
    cfg = cfg or GridConfig()
    ds, tables = read_source(export, cfg)
    return played_policy(ds, behavior, tables.get(behavior), cfg, name=f"played:{behavior}")


def _from_spec(rest: str, cfg: GridConfig, **kw):
    if kw:
        raise TypeError(f"played: takes no options, got {sorted(kw)}")
    path, _, name = rest.rpartition("#")
    if not path or not name:
        raise PlayedError(f"played:{rest}: expected played:EXPORT#BEHAVIOR (e.g. played:export.json#randomBehavior)")
    return played_agent(path, name, cfg)


def _register():
    register_agent_prefix("played", "EXPORT#BEHAVIOR (the agent as its logged moves show it)")(_from_spec)


_register()

__all__ = ["PlayedPolicy", "PlayedError", "played_policy", "played_agent", "agreement", "behavior_agreement",
           "uniform_test", "change_point", "agent_moves", "table_lut", "read_source", "BehaviorAgreement"]
