"""Scripted human-like player types: batched, parametrised, usable on either side, with exact likelihoods.

Every type is a :class:`narrow_road.policy.Policy` over a batch of games, where each game has its own
*participant* parameters (arrays of shape ``(B,)``).  The parameters are drawn from distributions at
:meth:`Player.reset` (see :func:`sample_param`) or set explicitly with ``reset(..., params=...)``.
Everything is side-relative (``Observation.me/other/gap()``, actions ADVANCE/STAY/DOWN/UP), so a type
plays the human or the agent side alike.

How a type decides.  When the other player is *in the way* (on the road ahead of me, see
:func:`features`) a type chooses between three *intents*:

* ``GO``    - advance on the road, or come up from a pull-over cell;
* ``HOLD``  - stay where I am on the road;
* ``YIELD`` - pull over (down) where my column has a pull-over cell, else stay; in a bay, keep waiting.

When nobody is in the way every strategic type goes.  Intent probabilities map to action
probabilities, and every type then mixes in ``eps`` of uniform legal moves (its noise), so
:meth:`Player.action_probs` is the exact ``(B, 4)`` distribution of :meth:`Player.act`, zero on
illegal moves.  Thresholds are soft (logistic with slope :data:`SHARP`) so likelihoods are smooth in
the parameters and calibration (:mod:`narrow_road.humans.calibrate`) can use L-BFGS.

The types (``TYPES`` maps the names):

* ``uniform``  - uniform legal moves (no parameters).
* ``yielder``  - pulls over when the other is within ``reach`` columns, hesitating (holding instead)
  with probability ``hesitation``.
* ``pusher``   - holds the road (advances while there is room, stays at gap 1) and yields once the
  standoff (steps facing each other within 2 columns) has lasted ``patience`` steps.
* ``reactive`` - mirrors what the other just did (advance/up -> go, stay -> hold, down -> yield) with
  probability ``mirror``; otherwise (and at its first move) goes with probability ``p_go`` else yields.
* ``tom``      - theory of mind: a per-game belief that the other will yield (starting at ``prior``),
  Bayesian-updated from each of the other's moves made while in the way (likelihood tables
  :data:`TOM_LIK_YIELDER` / :data:`TOM_LIK_PUSHER`), best response by quantal response with temperature
  ``temp`` over intent utilities from a one-step look-ahead of the game's payoffs (:func:`utilities`).
* ``level-k``  - level 0 goes with probability ``l0_go`` and otherwise moves uniformly at random;
  level k >= 1 quantal-best-responds (``temp``) to the other being level k-1 (computed from both
  players' perspectives by recursion).

A batch of one game (a gymnasium env) is played by :class:`OneGame` in plain floats - the same numbers
and moves as the batched code (see the section "one game at a time").

Internal state (the ToM belief, the pusher's standoff count) is a deterministic function of the
observations: each call of :meth:`Player.action_probs` first folds in any new step (per game, keyed on
``obs.t``), so calling it along a logged trajectory gives the trajectory's likelihood, and calling
``act`` and ``action_probs`` on one observation does not update twice.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from narrow_road.grid.rules import ADVANCE, AGENT, DOWN, HUMAN, NONE, STAY, UP, GridConfig
from narrow_road.grid.states import decode_index, n_states, reachable_velocity_states, state_index
from narrow_road.policy import Observation, Policy, sample_legal

GO, HOLD, YIELD = 0, 1, 2
INTENT_NAMES = ("go", "hold", "yield")
SHARP = 6.0                      # slope of the soft thresholds (per column / per step)
STANDOFF_GAP = 2                 # facing each other within this many columns counts as a standoff
# P(the other's move | the other is a yielder / a pusher), indexed by ADVANCE, STAY, DOWN, UP
TOM_LIK_YIELDER = np.array([0.15, 0.35, 0.45, 0.05])
TOM_LIK_PUSHER = np.array([0.65, 0.20, 0.05, 0.10])
_TOM_LLR = np.log(TOM_LIK_YIELDER / TOM_LIK_PUSHER)
KMAX = 4


class PlayerSpecError(ValueError):
    """A bad parameter name or distribution in a player/population spec."""


@dataclass(frozen=True)
class Param:
    """One per-participant parameter: its bounds (also the calibration bounds) and default."""

    name: str
    lo: float
    hi: float
    default: float
    integer: bool = False
    doc: str = ""


def _sig(x):
    return 1.0 / (1.0 + np.exp(-x))


def _sel(x, rows):
    return x if rows is None else x[rows]


# ---- parameter distributions -------------------------------------------------------------

def sample_param(dist, p: Param, size: int, rng: np.random.Generator) -> np.ndarray:
    """Draw ``size`` values of parameter ``p`` from a JSON distribution spec, clipped to its bounds.

    Forms: a number (fixed); ``{"fixed": v}``; ``{"uniform": [lo, hi]}``; ``{"beta": [a, b]}`` (scaled to
    the bounds); ``{"normal": [mu, sd]}``; ``{"choice": [values], "p": [probs]}`` (p optional).
    """
    if isinstance(dist, (int, float)) and not isinstance(dist, bool):
        v = np.full(size, float(dist))
    elif isinstance(dist, dict) and len(set(dist) - {"p"}) == 1:
        kind = next(k for k in dist if k != "p")
        arg = dist[kind]
        try:
            if kind == "fixed":
                v = np.full(size, float(arg))
            elif kind == "uniform":
                lo, hi = map(float, arg)
                v = rng.uniform(lo, hi, size)
            elif kind == "beta":
                a, b = map(float, arg)
                v = p.lo + (p.hi - p.lo) * rng.beta(a, b, size)
            elif kind == "normal":
                mu, sd = map(float, arg)
                v = rng.normal(mu, sd, size)
            elif kind == "choice":
                vals = np.asarray(arg, float)
                pr = None if dist.get("p") is None else np.asarray(dist["p"], float)
                if pr is not None:
                    pr = pr / pr.sum()
                v = rng.choice(vals, size=size, p=pr)
            else:
                raise PlayerSpecError(
                    f"parameter {p.name!r}: unknown distribution {kind!r} "
                    "(expected fixed, uniform, beta, normal or choice)")
        except (TypeError, ValueError) as e:
            if isinstance(e, PlayerSpecError):
                raise
            raise PlayerSpecError(f"parameter {p.name!r}: bad {kind} distribution {arg!r}: {e}") from None
    else:
        raise PlayerSpecError(f"parameter {p.name!r}: distribution must be a number or a one-key dict, got {dist!r}")
    v = np.clip(v, p.lo, p.hi)
    return np.round(v) if p.integer else v


def _finite(x, what: str, p: Param) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise PlayerSpecError(f"parameter {p.name!r}: {what} must be a number, got {x!r:.40}")
    try:
        v = float(x)
    except OverflowError:
        v = float("inf")
    if not np.isfinite(v):
        raise PlayerSpecError(f"parameter {p.name!r}: {what} must be finite, got {x!r:.40}")
    return v


def _in_bounds(v: float, what: str, p: Param) -> None:
    if not p.lo <= v <= p.hi:
        raise PlayerSpecError(f"parameter {p.name!r}: {what} {v!r} is outside its range [{p.lo}, {p.hi}]")


def check_dist(dist, p: Param) -> None:
    """Validate a distribution spec at the door: finite numbers of the right kinds, fixed and choice
    values inside the parameter's range (``eps = 2.0`` or NaN is an error, not a silent clip), uniform
    bounds ordered and overlapping the range (draws are clipped to it), beta shapes > 0, normal sd >= 0,
    choice weights >= 0."""
    if not isinstance(dist, dict):
        _in_bounds(_finite(dist, "the value", p), "the value", p)
        return
    keys = set(dist) - {"p"}
    if len(keys) != 1 or not all(isinstance(k, str) for k in dist):
        raise PlayerSpecError(f"parameter {p.name!r}: distribution must be a number or a one-key dict, "
                              f"got {dist!r:.80}")
    kind = keys.pop()
    arg = dist[kind]
    pair = isinstance(arg, list) and len(arg) == 2
    if kind == "fixed":
        _in_bounds(_finite(arg, "fixed", p), "fixed", p)
    elif kind in ("uniform", "beta", "normal"):
        if not pair:
            raise PlayerSpecError(f"parameter {p.name!r}: {kind} takes a list of two numbers, got {arg!r:.60}")
        a, b = (_finite(x, kind, p) for x in arg)
        if kind == "uniform":
            if a > b:
                raise PlayerSpecError(f"parameter {p.name!r}: uniform [{a}, {b}] has lo > hi")
            if b < p.lo or a > p.hi:     # a range reaching past the bounds is clipped; one outside them is an error
                raise PlayerSpecError(f"parameter {p.name!r}: uniform [{a}, {b}] lies outside its range "
                                      f"[{p.lo}, {p.hi}]")
        elif kind == "beta" and (a <= 0 or b <= 0):
            raise PlayerSpecError(f"parameter {p.name!r}: beta shapes must be > 0, got {arg}")
        elif kind == "normal" and b < 0:
            raise PlayerSpecError(f"parameter {p.name!r}: normal sd must be >= 0, got {b}")
    elif kind == "choice":
        if not isinstance(arg, list) or not arg or len(arg) > 10_000:
            raise PlayerSpecError(f"parameter {p.name!r}: choice takes a non-empty list of values")
        for x in arg:
            _in_bounds(_finite(x, "choice value", p), "choice value", p)
        pr = dist.get("p")
        if pr is not None:
            if not isinstance(pr, list) or len(pr) != len(arg):
                raise PlayerSpecError(f"parameter {p.name!r}: choice p must list one weight per value")
            w = [_finite(x, "choice weight", p) for x in pr]
            if min(w) < 0 or sum(w) <= 0:
                raise PlayerSpecError(f"parameter {p.name!r}: choice weights must be >= 0 with a positive sum")
    else:
        raise PlayerSpecError(f"parameter {p.name!r}: unknown distribution {kind!r:.40} "
                              "(expected fixed, uniform, beta, normal or choice)")


def dist_mean(dist, p: Param) -> float:
    """Mean of a distribution spec (for descriptions)."""
    if isinstance(dist, (int, float)):
        return float(dist)
    kind = next(k for k in dist if k != "p")
    arg = dist[kind]
    if kind == "fixed":
        return float(arg)
    if kind == "uniform":
        return (float(arg[0]) + float(arg[1])) / 2
    if kind == "beta":
        a, b = map(float, arg)
        return p.lo + (p.hi - p.lo) * a / (a + b)
    if kind == "normal":
        return float(arg[0])
    vals = np.asarray(arg, float)
    pr = np.ones(len(vals)) if dist.get("p") is None else np.asarray(dist["p"], float)
    return float((vals * pr).sum() / pr.sum())


# ---- features of a position --------------------------------------------------------------

@lru_cache(maxsize=32)
def _tables(cfg: GridConfig, side: int) -> dict:
    """Per-cell lookup tables of one side (cached per grid)."""
    legal = cfg.legal[side]
    return {"can_down": legal[:, DOWN].copy(), "can_advance": legal[:, ADVANCE].copy(),
            "n_legal": legal.sum(axis=1).astype(float), "on_road": cfg.row == 0,
            "remaining": cfg.remaining[side].copy(), "legal_u": legal / np.maximum(legal.sum(axis=1), 1)[:, None]}


class Features:
    """Side-relative facts about each game of a batch (all (B,) arrays), computed on first use.

    on_road / can_down / can_advance / n_legal / remaining: mine; ``o_*``: the other's; gap: columns to
    the other along my direction; in_way: the other is on the road ahead of (or right above) me;
    prev_valid: there is a previous position; prev_in_way / prev_gap: the same at the previous
    position; other_move: the other's last move (side-relative for it) 0..3, -1 for none."""

    def __init__(self, obs: Observation):
        self.obs = obs
        self._t = _tables(obs.cfg, obs.side)
        self._o = _tables(obs.cfg, 1 - obs.side)

    def subset(self, idx) -> "Features":
        o = self.obs
        return Features(Observation(o.cfg, o.side, o.me[idx], o.other[idx], o.me_prev[idx], o.other_prev[idx],
                                    np.asarray(o.t)[idx], np.asarray(o.active)[idx]))

    on_road = cached_property(lambda self: self._t["on_road"][self.obs.me])
    can_down = cached_property(lambda self: self._t["can_down"][self.obs.me])
    can_advance = cached_property(lambda self: self._t["can_advance"][self.obs.me])
    n_legal = cached_property(lambda self: self._t["n_legal"][self.obs.me])
    legal_uniform = cached_property(lambda self: self._t["legal_u"][self.obs.me])
    remaining = cached_property(lambda self: self._t["remaining"][self.obs.me])
    o_on_road = cached_property(lambda self: self._o["on_road"][self.obs.other])
    o_can_down = cached_property(lambda self: self._o["can_down"][self.obs.other])
    o_n_legal = cached_property(lambda self: self._o["n_legal"][self.obs.other])
    o_remaining = cached_property(lambda self: self._o["remaining"][self.obs.other])
    gap = cached_property(lambda self: self.obs.gap())

    @cached_property
    def in_way(self):
        return self.o_on_road & ((self.gap > 0) | ((self.gap == 0) & ~self.on_road))

    @cached_property
    def _prev(self):
        o = self.obs
        cfg, side = o.cfg, o.side
        row, col = cfg.row, cfg.col
        mp, op = o.me_prev, o.other_prev
        pv = (mp >= 0) & (op >= 0)
        mp0, op0 = np.where(pv, mp, 0), np.where(pv, op, 0)
        cmp_, cop = col[mp0], col[op0]
        pgap = (cop - cmp_) if side == HUMAN else (cmp_ - cop)
        prev_in_way = pv & (row[op0] == 0) & ((pgap > 0) | ((pgap == 0) & (row[mp0] == 1)))
        dr = row[o.other] - row[op0]
        dc = col[o.other] - cop
        toward = (dc > 0) if side == AGENT else (dc < 0)    # the other's direction
        move = np.where(dr == 1, DOWN, np.where(dr == -1, UP, np.where(toward, ADVANCE, STAY)))
        return pv, prev_in_way, pgap, np.where(pv, move, -1)

    prev_valid = property(lambda self: self._prev[0])
    prev_in_way = property(lambda self: self._prev[1])
    prev_gap = property(lambda self: self._prev[2])
    other_move = property(lambda self: self._prev[3])


def features(obs: Observation) -> Features:
    return Features(obs)


# every :class:`Features` fact is a function of the velocity state (me, other, me_prev, other_prev) alone;
# :func:`state_tables` evaluates them once per grid and side over every velocity state index, and
# :class:`TabFeatures` gathers them by index: the same values (the same elementwise operations), one
# gather per fact instead of the lookups and arithmetic per step.
STATE_FACTS = ("on_road", "can_down", "can_advance", "n_legal", "legal_uniform", "remaining", "o_on_road",
               "o_can_down", "o_n_legal", "o_remaining", "gap", "in_way", "prev_valid", "prev_in_way",
               "prev_gap", "other_move")
_PREV_FACTS = frozenset({"prev_valid", "prev_in_way", "prev_gap", "other_move"})   # read the previous cells
STATE_TABLES_MAX = 500_000       # velocity states above which no tables are built (~200 bytes a state)


@lru_cache(maxsize=16)
def state_tables(cfg: GridConfig, side: int) -> dict | None:
    """Fact name -> array over every velocity state index (plus ``go``: the (n, 4) action probabilities
    of the GO intent), for :class:`TabFeatures`; None on a grid with too many states."""
    n = n_states(cfg, velocity=True)
    if n > STATE_TABLES_MAX:
        return None
    # the states in index order (decode_index of 0..n-1, built without its divisions): the (agent, human)
    # pairs, each repeated over its r previous-cell pairs (agent_prev, human_prev), NONE first
    c = cfg.n_cells
    r = (c + 1) * (c + 1)
    pa, ph = np.repeat(np.arange(c, dtype=np.int64), c), np.tile(np.arange(c, dtype=np.int64), c)
    a, h = np.repeat(pa, r), np.repeat(ph, r)
    ap = np.tile(np.repeat(np.arange(-1, c, dtype=np.int64), c + 1), c * c)
    hp = np.tile(np.arange(-1, c, dtype=np.int64), c * c * (c + 1))
    me, other, mp, op = (a, h, ap, hp) if side == AGENT else (h, a, hp, ap)
    f = Features(Observation(cfg, side, me, other, mp, op, np.zeros(n, np.int64), np.ones(n, bool)))
    # the facts of the current cells alone (all but the prev_* / other_move ones) on the c * c pairs, each
    # row then repeated r times: the same operations on the same values as over every state
    pm, po = (pa, ph) if side == AGENT else (ph, pa)
    none = np.full(c * c, -1, np.int64)
    fp = Features(Observation(cfg, side, pm, po, none, none, np.zeros(c * c, np.int64), np.ones(c * c, bool)))
    tab = {}
    for name in STATE_FACTS:
        if name in _PREV_FACTS:
            tab[name] = np.ascontiguousarray(getattr(f, name))
        else:
            tab[name] = np.repeat(getattr(fp, name), r, axis=0)
    go = intents_to_actions(np.broadcast_to(np.array([1.0, 0.0, 0.0]), (c * c, 3)), fp.on_road, fp.can_down,
                            fp.can_advance)
    tab["go"] = np.repeat(go, r, axis=0)
    tab["legal_uniform_T"] = np.repeat(np.ascontiguousarray(fp.legal_uniform.T), r, axis=1)
    tab["go_T"] = np.repeat(np.ascontiguousarray(go.T), r, axis=1)
    # the state updates' per-state parts (Pusher._update, TheoryOfMind._update)
    tab["standoff_step"] = f.prev_in_way & (f.prev_gap <= STANDOFF_GAP)
    tab["tom_llr"] = np.where(f.prev_in_way & (f.other_move >= 0), _TOM_LLR[np.maximum(f.other_move, 0)], 0.0)
    for v in tab.values():
        v.flags.writeable = False
    return tab


class TabFeatures:
    """:class:`Features` of the games with velocity state indices ``j``, gathered from
    :func:`state_tables` ``tab`` on first use of each fact."""

    def __init__(self, tab: dict, j: np.ndarray):
        self._tab, self.j = tab, j

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            col = self._tab[name]
        except KeyError:
            raise AttributeError(name) from None
        v = col.take(self.j, axis=0)
        self.__dict__[name] = v
        return v

    def subset(self, idx) -> "TabFeatures":
        return TabFeatures(self._tab, self.j.take(idx))

    def rows(self, lo: int, hi: int) -> "TabFeatures":
        """The games ``lo:hi``: their facts are views of this one's (each gathered once for all the games)."""
        return _RowsFeatures(self, lo, hi)


class _RowsFeatures(TabFeatures):
    """:meth:`TabFeatures.rows`: the facts of games ``lo:hi`` of ``parent`` as views of its gathered ones."""

    def __init__(self, parent: TabFeatures, lo: int, hi: int):
        self._tab, self.j, self._parent, self._lo, self._hi = parent._tab, parent.j[lo:hi], parent, lo, hi

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        v = getattr(self._parent, name)[self._lo:self._hi]
        self.__dict__[name] = v
        return v


class _Ctx:
    """What :meth:`Player._probs` needs of an observation besides the features: the grid and side."""

    __slots__ = ("cfg", "side")

    def __init__(self, cfg, side):
        self.cfg, self.side = cfg, side


def intents_to_actions(ip: np.ndarray, on_road: np.ndarray, can_down: np.ndarray,
                       can_advance: np.ndarray) -> np.ndarray:
    """(B, 3) intent probabilities -> (B, 4) action probabilities (see module doc)."""
    B = len(ip)
    p = np.zeros((B, 4))
    go_adv = on_road & can_advance
    p[:, ADVANCE] = np.where(go_adv, ip[:, GO], 0.0)
    p[:, UP] = np.where(on_road, 0.0, ip[:, GO])
    down = ip[:, YIELD] * can_down
    p[:, DOWN] = down
    p[:, STAY] = 1.0 - p[:, ADVANCE] - p[:, UP] - down
    return p


def utilities(cfg: GridConfig, b, gap, remaining, on_road, can_down) -> np.ndarray:
    """(B, 3) payoff of GO / HOLD / YIELD when the other yields with probability ``b``.

    One-step look-ahead in the game's own payoffs: going past a yielder costs my remaining path;
    going (within 2 columns) or holding (at 1 column) against a pusher collides; otherwise a pusher
    makes me wait (``gap + 2`` steps on the road, ``gap + 1`` in a bay) before I can finish.
    Impossible intents (yield on a road cell without pull-over, hold in a bay) get -inf.
    """
    A, C, s = cfg.arrival, cfg.collision, -cfg.step
    g = np.maximum(gap, 0)
    R = remaining
    wait = g + np.where(on_road, 2, 1)
    finish = A - s * R
    late = A - s * (R + wait)
    u = np.empty((len(g), 3))
    u[:, GO] = b * finish + (1 - b) * np.where(g <= 2, C, late)
    u[:, HOLD] = np.where(on_road, b * (finish - s) + (1 - b) * np.where(g <= 1, C, late - s), -np.inf)
    u[:, YIELD] = np.where(on_road & ~can_down, -np.inf, late)
    return u


def level0(l0, go, legal_uniform):
    """A level-0 player's move probabilities: ``l0 * go + (1 - l0) * legal_uniform`` (``l0`` its chance of
    going, broadcast against the rows ``go`` and ``legal_uniform``)."""
    return l0 * go + (1 - l0) * legal_uniform


def quantal(u: np.ndarray, temp, go_only: bool = False) -> np.ndarray:
    """Softmax of utilities ``u`` (B, 3) at temperature ``temp`` (B,) (-inf entries get 0); ``go_only``: its GO
    column alone (the same numbers, without dividing the other two)."""
    inv = 1.0 / np.maximum(np.asarray(temp, float), 1e-6)
    m = np.maximum(np.maximum(u[:, 0], u[:, 1]), u[:, 2])
    # exp((u - m) * inv) / sum, column by column (no per-row broadcasting loop; the same operations)
    d = np.empty((3, len(u)))
    for k in range(3):
        np.subtract(u[:, k], m, out=d[k])
        d[k] *= inv
    np.exp(d, out=d)
    tot = d[0] + d[1]
    tot += d[2]
    if go_only:
        return np.divide(d[GO], tot)
    e = np.empty((len(u), 3))
    for k in range(3):
        np.divide(d[k], tot, out=e[:, k])
    return e


# ---- the player base ---------------------------------------------------------------------

class Player(Policy):
    """Base of the scripted types.  ``dists`` maps parameter names to distribution specs
    (missing ones take the parameter's default).  Subclasses implement :meth:`_intents` (and
    :meth:`_update` when they keep state)."""

    type_name = "player"
    PARAMS: tuple[Param, ...] = ()
    EPS = Param("eps", 0.0, 1.0, 0.05, doc="noise: probability of a uniform legal move")

    def __init__(self, **dists):
        names = {p.name for p in self.params()}
        bad = sorted(set(dists) - names)
        if bad:
            raise PlayerSpecError(
                f"{self.type_name}: unknown parameter(s) {bad}; valid: {sorted(names)}")
        for prm in self.params():
            if prm.name in dists:
                check_dist(dists[prm.name], prm)
        self.dists = {p.name: dists.get(p.name, p.default) for p in self.params()}
        self.name = self.type_name

    @classmethod
    def params(cls) -> tuple[Param, ...]:
        return cls.PARAMS + (cls.EPS,)

    # -- episode state
    def reset(self, cfg: GridConfig, side: int, batch: int, rng: np.random.Generator | None = None,
              params: dict | None = None) -> None:
        super().reset(cfg, side, batch, rng)
        self.p = {}
        for prm in self.params():
            if params is not None and prm.name in params:
                v = np.broadcast_to(np.asarray(params[prm.name], float), (batch,)).copy()
                self.p[prm.name] = np.clip(v, prm.lo, prm.hi)
            else:
                if rng is None:
                    raise PlayerSpecError(f"{self.type_name}.reset needs an rng to draw {prm.name!r}")
                self.p[prm.name] = sample_param(self.dists[prm.name], prm, batch, rng)
        self._seen_t = np.full(batch, -1, dtype=np.int64)
        self._init_state(batch)

    STATE: tuple[str, ...] = ()      # names of per-game state arrays (kept by :meth:`compact`)

    def _init_state(self, batch: int) -> None:
        pass

    def compact(self, keep: np.ndarray) -> None:
        """Keep only the games ``keep`` (indices) of the batch: parameters and state."""
        self.p = {k: v[keep] for k, v in self.p.items()}
        self._seen_t = self._seen_t[keep]
        for name in self.STATE:
            setattr(self, name, getattr(self, name)[keep])
        self.batch = len(self._seen_t)

    def _update(self, f: Features, new: np.ndarray) -> None:
        """Fold the step just observed into the state of the games in mask ``new``."""

    def _intents(self, obs: Observation, f: Features, rows=None) -> np.ndarray:  # pragma: no cover
        """(B, 3) intent probabilities; ``rows``: the games of ``f`` among the batch (None: all)."""
        raise NotImplementedError

    # -- Policy
    def action_probs(self, obs: Observation) -> np.ndarray:
        f = features(obs)
        t = np.asarray(obs.t)
        new = t != self._seen_t
        if new.any():
            self._update(f, new)
            self._seen_t = np.where(new, t, self._seen_t)
        return self._probs(obs, f)

    def _probs(self, obs: Observation, f: Features) -> np.ndarray:
        return self._mix_eps(self._unmixed(obs, f), f)

    MIXES = True    # _probs is _unmixed mixed with eps of uniform legal moves (act_tab fuses the two)

    def _unmixed(self, obs: Observation, f: Features) -> np.ndarray:
        """(B, 4) action probabilities before the ``eps`` noise (a fresh array)."""
        p = self._action_level(obs, f)
        if p is None:
            tab = getattr(f, "_tab", None)
            rows = None
            if tab is not None:    # TabFeatures: intents only where the other is in the way, GO elsewhere
                iw = f.in_way
                rows = np.flatnonzero(iw)
                if len(rows) == len(iw):
                    rows = None
            if rows is None:
                ip = self._intents(obs, f)
                ip = np.where(f.in_way[:, None], ip, np.array([1.0, 0.0, 0.0]))
                p = intents_to_actions(ip, f.on_road, f.can_down, f.can_advance)
            else:
                p = tab["go"].take(f.j, axis=0)
                if len(rows):
                    fs = f.subset(rows)
                    p[rows] = intents_to_actions(self._intents(obs, fs, rows), fs.on_road, fs.can_down,
                                                 fs.can_advance)
        return p

    def _unmixed_into(self, obs, f: "TabFeatures", out: np.ndarray) -> None:
        """:meth:`_unmixed` on the table path, written into ``out`` (an (n, 4) C-contiguous block): GO's row
        of every game gathered in one take, then the intents' rows where the other is in the way."""
        if type(self)._unmixed is not Player._unmixed or self._action_level(obs, f) is not None:
            out[...] = self._unmixed(obs, f)
            return
        np.take(f._tab["go"], f.j, axis=0, out=out, mode="clip")   # j is in range: "clip" only skips a buffer
        rows = np.flatnonzero(f.in_way)
        if len(rows):        # intents where the other is in the way, GO elsewhere (as _unmixed)
            fs = f.subset(rows)
            out[rows] = intents_to_actions(self._intents(obs, fs, rows), fs.on_road, fs.can_down, fs.can_advance)

    def _mix_eps(self, p, f):
        """(1 - eps) * p + eps * legal_uniform (in place on ``p``, a fresh array, on the table path)."""
        eps = self.p["eps"][:, None]
        tab = getattr(f, "_tab", None)
        if tab is None:
            return (1.0 - eps) * p + eps * f.legal_uniform
        eps, ome, j, luT = eps[:, 0], 1.0 - eps[:, 0], f.j, tab["legal_uniform_T"]
        for k in range(4):          # column by column: no per-row broadcasting loop
            c = p[:, k]
            np.multiply(c, ome, out=c)
            c += eps * luT[k].take(j)
        return p

    def _action_level(self, obs, f):
        return None

    def act_tab(self, f: "TabFeatures", t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """:meth:`act` on the games of :class:`TabFeatures` ``f`` at steps ``t`` (the same moves and draws)."""
        self._fold_steps(f, t)
        if not self.MIXES:
            return self._draw(self._probs(_Ctx(self.cfg, self.side), f), rng)
        # _mix_eps and _draw fused: the same operations in the same order
        q = np.empty((len(f.j), 4))
        self._unmixed_into(_Ctx(self.cfg, self.side), f, q)
        eps = self.p["eps"]
        return mix_and_draw(q.T, eps, 1.0 - eps, f._tab["legal_uniform"].take(f.j, axis=0).T, rng)

    def _fused_intents(self, obs, fs, rows) -> np.ndarray:
        """(len(rows), 3) intents of the games ``rows`` (of this type's batch; their features ``fs``) that play
        intents - the other in the way - for the population's fused step (:meth:`_unmixed_into`'s rows)."""
        return self._intents(obs, fs, rows)

    def _fold_steps(self, f: "TabFeatures", t: np.ndarray) -> None:
        """The per-game state updates of the games of ``f`` whose step ``t`` is new (:meth:`_update`)."""
        if type(self)._update is Player._update:    # no per-game state: nothing to fold
            return
        new = t != self._seen_t
        if new.any():
            self._update(f, new)
            self._seen_t = t.copy()      # = np.where(new, t, self._seen_t): equal where not new

    def act(self, obs: Observation, rng: np.random.Generator) -> np.ndarray:
        return self._draw(self.action_probs(obs), rng)

    @staticmethod
    def _draw(p, rng):
        # inverse CDF on u * total: an action of probability exactly 0 is never drawn
        c0 = p[:, 0]
        c1 = c0 + p[:, 1]
        c2 = c1 + p[:, 2]
        v = rng.random(len(p)) * (c2 + p[:, 3])
        return (v >= c0).astype(np.int64) + (v >= c1) + (v >= c2)


def mix_and_draw(q, eps, ome, lu, rng: np.random.Generator) -> np.ndarray:
    """The moves drawn from the four unmixed probability columns ``q[0..3]`` (arrays or views, changed in
    place; e.g. the transpose of an (n, 4) block): each column mixed with the legal-uniform one ``lu[k]``
    (``ome * q + eps * lu``, ``ome = 1 - eps``), then the inverse-CDF draw on one ``rng.random`` of every game
    (an action of probability exactly 0 is never drawn).  :meth:`Player.act_tab` and the population's fused
    step draw here."""
    for k in range(4):
        c = q[k]
        c *= ome
        c += eps * lu[k]
    q[1] += q[0]
    q[2] += q[1]
    q[3] += q[2]
    v = rng.random(len(q[0]))
    v *= q[3]
    a = (v >= q[0]).astype(np.int64)
    a += v >= q[1]
    a += v >= q[2]
    return a


class Uniform(Player):
    type_name = "uniform"
    EPS = Param("eps", 1.0, 1.0, 1.0, doc="always 1: every move is uniform")

    @classmethod
    def params(cls):
        return ()

    def reset(self, cfg, side, batch, rng=None, params=None):
        super().reset(cfg, side, batch, rng, params)
        self.p["eps"] = np.ones(batch)

    MIXES = False

    def _probs(self, obs, f):
        return f.legal_uniform


class Yielder(Player):
    type_name = "yielder"
    PARAMS = (Param("reach", 0.0, 6.0, 2.0, doc="pulls over when the other is within this many columns"),
              Param("hesitation", 0.0, 1.0, 0.1, doc="probability of holding instead of pulling over"))

    def _intents(self, obs, f, rows=None):
        y = _sig(SHARP * (_sel(self.p["reach"], rows) - f.gap + 0.5))
        h = _sel(self.p["hesitation"], rows)
        return np.stack([1 - y, y * h, y * (1 - h)], axis=1)


class Pusher(Player):
    type_name = "pusher"
    PARAMS = (Param("patience", 0.0, 20.0, 3.0, doc="standoff steps it holds before yielding"),)

    STATE = ("standoff",)

    def _init_state(self, batch):
        self.standoff = np.zeros(batch)

    def _update(self, f, new):
        tab = getattr(f, "_tab", None)
        if tab is not None:
            hit = new & tab["standoff_step"][f.j]
        else:
            hit = new & f.prev_in_way & (f.prev_gap <= STANDOFF_GAP)
        self.standoff = self.standoff + hit

    def _intents(self, obs, f, rows=None):
        y = _sig(SHARP * (_sel(self.standoff, rows) - _sel(self.p["patience"], rows) + 0.5))
        close = f.gap <= 1
        return np.stack([(1 - y) * ~close, (1 - y) * close, y], axis=1)


class Reactive(Player):
    type_name = "reactive"
    PARAMS = (Param("mirror", 0.0, 1.0, 0.8, doc="probability of copying the other's last move"),
              Param("p_go", 0.0, 1.0, 0.5, doc="probability of going otherwise (else yield)"))

    _MIRROR = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0, 0]], float)  # ADVANCE STAY DOWN UP

    def _intents(self, obs, f, rows=None):
        pg = _sel(self.p["p_go"], rows)
        base = np.stack([pg, np.zeros_like(pg), 1 - pg], axis=1)
        m = np.where(f.other_move >= 0, _sel(self.p["mirror"], rows), 0.0)[:, None]
        return m * self._MIRROR[np.maximum(f.other_move, 0)] + (1 - m) * base


class TheoryOfMind(Player):
    type_name = "tom"
    PARAMS = (Param("prior", 0.01, 0.99, 0.5, doc="initial belief that the other will yield"),
              Param("temp", 0.1, 100.0, 10.0, doc="rationality temperature of the quantal response"))

    STATE = ("logit",)

    def _init_state(self, batch):
        p = self.p["prior"]
        self.logit = np.log(p / (1 - p))

    def _update(self, f, new):
        tab = getattr(f, "_tab", None)
        if tab is not None:
            self.logit = self.logit + np.where(new, tab["tom_llr"][f.j], 0.0)
            return
        inf = new & f.prev_in_way & (f.other_move >= 0)
        self.logit = self.logit + np.where(inf, _TOM_LLR[np.maximum(f.other_move, 0)], 0.0)

    @property
    def belief(self) -> np.ndarray:
        """Current P(the other yields) per game."""
        return _sig(self.logit)

    def _intents(self, obs, f, rows=None):
        u = utilities(obs.cfg, _sig(_sel(self.logit, rows)), f.gap, f.remaining, f.on_road, f.can_down)
        return quantal(u, _sel(self.p["temp"], rows))


class LevelK(Player):
    type_name = "level-k"
    PARAMS = (Param("k", 0, KMAX, 1, integer=True, doc="reasoning level (0 = non-strategic)"),
              Param("temp", 0.1, 100.0, 10.0, doc="rationality temperature of the quantal response"),
              Param("l0_go", 0.0, 1.0, 0.5, doc="level 0 goes with this probability, else uniform"))

    def level_go(self, obs, f, kmax: int):
        """P(go) of each level 0..kmax from my perspective and from the other's: two (kmax+1, B) arrays."""
        return self._level_go(obs.cfg, f, self.p, kmax)

    @staticmethod
    def _level_go(cfg, f, prm, kmax: int):
        l0 = prm["l0_go"]
        me = np.empty((kmax + 1, len(l0)))
        ot = np.empty_like(me)
        me[0] = l0 + (1 - l0) / f.n_legal
        ot[0] = l0 + (1 - l0) / np.maximum(f.o_n_legal, 1)
        temp = prm["temp"]
        for j in range(1, kmax + 1):
            um = utilities(cfg, 1 - ot[j - 1], f.gap, f.remaining, f.on_road, f.can_down)
            uo = utilities(cfg, 1 - me[j - 1], f.gap, f.o_remaining, f.o_on_road, f.o_can_down)
            me[j] = quantal(um, temp)[:, GO]
            ot[j] = quantal(uo, temp)[:, GO]
        return me, ot

    @staticmethod
    def _chain_go(cfg, f, l0, temp, ks):
        """``ot[k - 1]`` of :meth:`_level_go` for each game's own level ``k`` (>= 1), computing only the
        chain it depends on (ot[k-1] <- me[k-2] <- ot[k-3] ...): the same operations per game."""
        x = np.where((ks - 1) % 2 == 0, l0 + (1 - l0) / np.maximum(f.o_n_legal, 1), l0 + (1 - l0) / f.n_legal)
        for j in range(1, int(ks.max())):
            act = np.flatnonzero(ks > j)
            mine = (ks[act] - 1 - j) % 2 == 1          # level j of the chain is from my perspective
            u = utilities(cfg, 1 - x[act], f.gap[act], np.where(mine, f.remaining[act], f.o_remaining[act]),
                          np.where(mine, f.on_road[act], f.o_on_road[act]),
                          np.where(mine, f.can_down[act], f.o_can_down[act]))
            x[act] = quantal(u, temp[act], go_only=True)
        return x

    def _unmixed(self, obs, f):
        k = self.p["k"].astype(np.int64)
        kmax = int(k.max()) if len(k) else 0
        l0 = self.p["l0_go"][:, None]
        tab = getattr(f, "_tab", None)
        strat = np.flatnonzero((k >= 1) & f.in_way)
        if tab is not None:       # level 0: l0 * go + (1 - l0) * legal_uniform, column by column
            p = tab["go"].take(f.j, axis=0)
            r0 = np.flatnonzero(k < 1)
            if len(r0):
                l0r = l0[r0, 0]
                ol, jr, luT = 1 - l0r, f.j[r0], tab["legal_uniform_T"]
                for c in range(4):
                    p[r0, c] = l0r * p[r0, c] + ol * luT[c].take(jr)
        else:
            go = intents_to_actions(np.broadcast_to(np.array([1.0, 0.0, 0.0]), (len(k), 3)), f.on_road,
                                    f.can_down, f.can_advance)
            if kmax >= 1:
                # strategic levels off the conflict just go; in it they quantal-best-respond
                lev0 = k < 1
                p = np.where(lev0[:, None], level0(l0, go, f.legal_uniform), go) if lev0.any() else go
            else:
                p = level0(l0, go, f.legal_uniform)
        if len(strat):
            p[strat] = self._strategic(obs, f, k, strat)
        return p

    def _strategic(self, obs, f, k, strat):
        """(len(strat), 4) action probabilities of the strategic games ``strat`` (level >= 1, in the way)."""
        fs = f.subset(strat)
        return intents_to_actions(self._strategic_intents(obs, fs, k, strat), fs.on_road, fs.can_down,
                                  fs.can_advance)

    def _strategic_intents(self, obs, fs, k, strat):
        """(len(strat), 3) intents of the strategic games ``strat`` (their features ``fs``): the quantal best
        response to the other being one level below."""
        ks = k[strat]
        temp = self.p["temp"][strat]
        b = 1 - self._chain_go(obs.cfg, fs, self.p["l0_go"][strat], temp, ks)
        u = utilities(obs.cfg, b, fs.gap, fs.remaining, fs.on_road, fs.can_down)
        return quantal(u, temp)

    def _fused_intents(self, obs, fs, rows):
        return self._strategic_intents(obs, fs, self.p["k"].astype(np.int64), rows)

    def _unmixed_into(self, obs, f, out):
        """:meth:`_unmixed` on the table path, written into the (n, 4) block ``out`` (the same values)."""
        tab, j = f._tab, f.j
        k = self.p["k"].astype(np.int64)
        strat = np.flatnonzero((k >= 1) & f.in_way)
        np.take(tab["go"], j, axis=0, out=out, mode="clip")
        r0 = np.flatnonzero(k < 1)
        if len(r0):               # level 0: l0 * go + (1 - l0) * legal_uniform
            l0r = self.p["l0_go"].take(r0)[:, None]
            out[r0] = level0(l0r, out.take(r0, axis=0), tab["legal_uniform"].take(j.take(r0), axis=0))
        if len(strat):
            out[strat] = self._strategic(obs, f, k, strat)


# the types whose games a population's fused step plays itself, all types in one pass (as these very classes
# define them; a subclass plays its own act_tab)
FUSED_TYPES = (Uniform, Yielder, Pusher, Reactive, TheoryOfMind, LevelK)


# ---- one game at a time: the batch-1 fast path ---------------------------------------------
#
# A gymnasium env plays ONE game, so the batched numpy code above pays its per-call overhead
# (~0.1 ms a move) for a single row.  :class:`OneGame` plays one participant in one game with
# Python floats, doing exactly the arithmetic of the batched code (the same IEEE operations in the
# same order, numpy's own ``exp``/``log`` for the transcendental ones - numpy's SIMD exp differs from
# ``math.exp`` in the last bit on AVX-512 machines) and the same single ``rng.random()`` draw per move,
# so it returns the same probabilities and the same actions as :meth:`Player.act` on a batch of one.
# The per-state facts (gap, in the way, legal moves, ...) come from :class:`Features` itself, computed
# once per grid and side over the reachable velocity states (:func:`one_features`).  Each participant
# memoises its move distribution keyed on exactly the facts its type's move depends on (e.g. a yielder:
# my cell, and the gap when the other is in the way), so a repeated situation costs a dict lookup.
# ``tests/test_populations_fastpath.py`` checks the equality over long random runs.

_np_exp, _np_log = np.exp, np.log
_NEG_INF = float("-inf")


def _exp1(x: float) -> float:
    """``np.exp`` of one float (bit-identical to the batched ufunc; exp(0) = 1 and exp(-inf) = 0 exactly)."""
    if x == 0.0:
        return 1.0
    if x == _NEG_INF:
        return 0.0
    return float(_np_exp(x))


def _sig1(x: float) -> float:
    return 1.0 / (1.0 + _exp1(-x))


def _intent_probs(sf, go: float, yld: float) -> tuple:
    """(advance, stay, down, up) probabilities of one game from its go / yield intents - the scalar
    :func:`intents_to_actions` (same operations, same order, so the same floats)."""
    adv = go if sf.go_adv else 0.0
    up = 0.0 if sf.on_road else go
    down = yld * sf.can_down
    return adv, 1.0 - adv - up - down, down, up


class NotFast(Exception):
    """Raised by :class:`OneGame` (before any draw or state change) for a state it does not handle;
    the caller then plays the move through the batched path."""


class StateFeatures:
    """The :class:`Features` of one velocity state as Python scalars (see :func:`one_features`)."""

    __slots__ = ("ok", "in_way", "gap", "on_road", "can_down", "go_adv", "lu", "n_legal", "remaining",
                 "o_on_road", "o_can_down", "o_n_legal", "o_remaining", "prev_in_way", "prev_gap",
                 "other_move", "go", "util", "o_util", "keys")


def _build_features(cfg: GridConfig, side: int, js: np.ndarray) -> list:
    js = np.asarray(js, np.int64)
    a, h, ap, hp = decode_index(cfg, js, velocity=True)
    me, other, mp, op = (a, h, ap, hp) if side == AGENT else (h, a, hp, ap)
    K = len(js)
    f = Features(Observation(cfg, side, me, other, mp, op, np.zeros(K, np.int64), np.ones(K, bool)))
    go = intents_to_actions(np.broadcast_to(np.array([1.0, 0.0, 0.0]), (K, 3)), f.on_road, f.can_down,
                            f.can_advance)
    # memo keys: the facts each type's move depends on (besides its parameters and internal state)
    n, c = cfg.n, cfg.n_cells
    iw = f.in_way
    keys = np.stack([me,                                                  # my cell (uniform, level 0)
                     me * (2 * n + 1) + np.where(iw, f.gap + n, 0),        # + gap when in the way (yielder...)
                     me * 6 + np.where(iw, f.other_move + 2, 0),           # + the other's move (reactive)
                     me * (c + 1) + np.where(iw, other + 1, 0)], axis=1)   # + the other's cell (level-k)
    cols = dict(keys=[tuple(r) for r in keys.tolist()], ok=(f.n_legal > 0).tolist(), in_way=iw.tolist(),
                gap=f.gap.tolist(), on_road=f.on_road.tolist(), can_down=f.can_down.tolist(),
                go_adv=(f.on_road & f.can_advance).tolist(), lu=[tuple(r) for r in f.legal_uniform.tolist()],
                n_legal=f.n_legal.tolist(), remaining=f.remaining.tolist(), o_on_road=f.o_on_road.tolist(),
                o_can_down=f.o_can_down.tolist(), o_n_legal=f.o_n_legal.tolist(),
                o_remaining=f.o_remaining.tolist(), prev_in_way=f.prev_in_way.tolist(),
                prev_gap=f.prev_gap.tolist(), other_move=f.other_move.tolist(),
                go=[tuple(r) for r in go.tolist()])
    out = []
    for i in range(K):
        sf = StateFeatures()
        for k, v in cols.items():
            setattr(sf, k, v[i])
        sf.util = _util_consts(cfg, sf.gap, sf.remaining, sf.on_road, sf.can_down)
        sf.o_util = _util_consts(cfg, sf.gap, sf.o_remaining, sf.o_on_road, sf.o_can_down)
        out.append(sf)
    return out


def _util_consts(cfg: GridConfig, gap: int, R, on_road: bool, can_down: bool) -> tuple:
    """The belief-free parts of :func:`utilities` of one game: (finish, go-vs-pusher, finish - s,
    hold-vs-pusher, hold possible, yield) - the same operations as the batched code."""
    A, C, s = cfg.arrival, cfg.collision, -cfg.step
    g = gap if gap > 0 else 0
    wait = g + (2 if on_road else 1)
    finish = A - s * R
    late = A - s * (R + wait)
    return (finish, C if g <= 2 else late, finish - s, C if g <= 1 else late - s, bool(on_road),
            _NEG_INF if (on_road and not can_down) else late)


def _qgo(b: float, uc: tuple, inv: float) -> tuple:
    """quantal(utilities(b, ...), temp)[GO, YIELD] of one game from :func:`_util_consts` ``uc``."""
    finish, x_go, finish1, x_hold, hold_ok, u2 = uc
    nb = 1 - b
    u0 = b * finish + nb * x_go
    u1 = b * finish1 + nb * x_hold if hold_ok else _NEG_INF
    m = u0 if u0 >= u1 else u1
    if u2 > m:
        m = u2
    d = (u0 - m) * inv
    e0 = 1.0 if d == 0.0 else 0.0 if d == _NEG_INF else float(_np_exp(d))
    d = (u1 - m) * inv
    e1 = 1.0 if d == 0.0 else 0.0 if d == _NEG_INF else float(_np_exp(d))
    d = (u2 - m) * inv
    e2 = 1.0 if d == 0.0 else 0.0 if d == _NEG_INF else float(_np_exp(d))
    tot = e0 + e1 + e2
    return e0 / tot, e2 / tot


class FeatureTable:
    """Velocity state index -> :class:`StateFeatures` for one grid and side: the reachable states are
    built at once, any other valid state on first use."""

    def __init__(self, cfg: GridConfig, side: int):
        self.cfg, self.side, self.n = cfg, side, n_states(cfg, velocity=True)
        self.table: dict[int, StateFeatures] = {}
        a, h, ap, hp = reachable_velocity_states(cfg, include_parked=True)
        js = np.unique(state_index(cfg, a, h, ap, hp, velocity=True))
        self.table.update((j, sf) for j, sf in zip(js.tolist(), _build_features(cfg, side, js)) if sf.ok)

    def get(self, j: int) -> StateFeatures:
        """The features of state ``j``; NotFast for an index out of range or a state without legal moves."""
        sf = self.table.get(j)
        return sf if sf is not None else self.miss(j)

    def miss(self, j: int) -> StateFeatures:
        if not 0 <= j < self.n:
            raise NotFast(f"velocity state index {j} outside 0..{self.n - 1}")
        sf = _build_features(self.cfg, self.side, np.array([j]))[0]
        if not sf.ok:
            raise NotFast(f"state {j}: no legal move")
        self.table[j] = sf
        return sf


class _Retired:
    def miss(self, j):
        raise NotFast("this participant was retired")


_RETIRED = _Retired()


@lru_cache(maxsize=32)
def one_features(cfg: GridConfig, side: int) -> FeatureTable:
    """The (cached) :class:`FeatureTable` of a grid and side."""
    return FeatureTable(cfg, side)


class OneGame:
    """One participant of a :class:`Player` type in one game (see the section comment above).

    ``params`` are the participant's parameter values (floats, as :meth:`Player.reset` holds them);
    ``memo`` (optional, may be shared by participants with identical parameters) caches the move
    distribution per state; ``feats`` is :func:`one_features` of the grid and side (looked up if not
    given).  :meth:`act` / :meth:`probs` take the dense velocity state index ``j``
    (:func:`narrow_road.grid.states.state_index`) and the step ``t`` (state updates are keyed on it,
    as in :meth:`Player.action_probs`).  A memo entry is ``(c0, c1, c2, total, p0, p1, p2, p3)``:
    the cumulative sums :meth:`Player.act` compares its draw with, and the probabilities."""

    type_name = "player"
    STATEFUL = False
    MEMO_MAX = 200_000
    KEY = 0          # which of StateFeatures.keys the move depends on (see _build_features)
    fallback = None  # (j, t, rng) -> action for a state :meth:`act` declines

    def retire(self) -> None:
        """From now on every :meth:`act` goes to the fallback (its owner has moved on)."""
        self._ftab, self.feats = {}, _RETIRED

    def __init__(self, cfg: GridConfig, side: int, params: dict, memo: dict | None = None,
                 feats: FeatureTable | None = None):
        self.cfg, self.side, self.params = cfg, side, params
        self.feats = one_features(cfg, side) if feats is None else feats
        self._ftab = self.feats.table
        self.memo = {} if memo is None else memo
        self.seen_t = -1
        eps = params.get("eps", 1.0)
        self.eps, self.keep = eps, 1.0 - eps
        self._init_state()

    def _init_state(self):
        pass

    def _update(self, sf: StateFeatures) -> None:
        pass

    def _raw(self, sf: StateFeatures) -> tuple:  # pragma: no cover
        raise NotImplementedError

    def _fill(self, key, sf: StateFeatures) -> tuple:
        p0, p1, p2, p3 = self._raw(sf)
        eps = self.eps
        if eps is not None:                          # (1 - eps) * p + eps * legal_uniform
            keep, lu = self.keep, sf.lu
            p0, p1, p2, p3 = (keep * p0 + eps * lu[0], keep * p1 + eps * lu[1],
                              keep * p2 + eps * lu[2], keep * p3 + eps * lu[3])
        c1 = p0 + p1
        c2 = c1 + p2
        e = (p0, c1, c2, c2 + p3, p0, p1, p2, p3)
        memo = self.memo
        if len(memo) >= self.MEMO_MAX:
            memo.clear()
        memo[key] = e
        return e

    def _entry(self, j: int, t: int) -> tuple:
        """The memo entry of state ``j`` (Markov types: ``t`` does not matter)."""
        sf = self._ftab.get(j) or self.feats.miss(j)         # NotFast: nothing changed
        key = sf.keys[self.KEY]
        e = self.memo.get(key)
        if e is None:
            e = self._fill(key, sf)
        return e

    def probs(self, j: int, t: int) -> tuple:
        """The four action probabilities (as :meth:`Player.action_probs` of a batch of one)."""
        return self._entry(j, t)[4:]

    def act(self, j: int, t: int, rng: np.random.Generator) -> int:
        """One move, drawn as :meth:`Player.act` does (inverse CDF on one ``rng.random()``).  A state it
        declines (NotFast) goes to ``self.fallback(j, t, rng)`` when one is set."""
        sf = self._ftab.get(j)
        if sf is None:
            try:
                sf = self.feats.miss(j)
            except NotFast:
                if self.fallback is None:
                    raise
                return self.fallback(j, t, rng)
        key = sf.keys[self.KEY]
        e = self.memo.get(key)
        if e is None:
            e = self._fill(key, sf)
        v = rng.random() * e[3]
        return (v >= e[0]) + (v >= e[1]) + (v >= e[2])

    def state(self) -> dict:
        """Internal state (name -> float) in :attr:`Player.STATE` terms."""
        return {}


class _StatefulOne(OneGame):
    """A type with internal state (standoff count, belief): the memo is keyed on (facts, internal state)
    and ``t`` folds in a step (:meth:`_update`) once, as :meth:`Player.action_probs` does."""

    STATEFUL = True
    KEY = 1

    def _entry(self, j, t):
        sf = self._ftab.get(j) or self.feats.miss(j)   # may raise NotFast: nothing changed yet
        if t != self.seen_t:
            self._update(sf)
            self.seen_t = t
        key = (sf.keys[1], self._state_key())
        e = self.memo.get(key)
        if e is None:
            e = self._fill(key, sf)
        return e

    def act(self, j, t, rng):
        try:
            e = self._entry(j, t)
        except NotFast:
            if self.fallback is None:
                raise
            return self.fallback(j, t, rng)
        v = rng.random() * e[3]
        return (v >= e[0]) + (v >= e[1]) + (v >= e[2])


class _UniformOne(OneGame):
    type_name = "uniform"

    def _init_state(self):
        self.eps = None                              # Uniform._probs: legal_uniform as is

    def _raw(self, sf):
        return sf.lu


class _YielderOne(OneGame):
    type_name = "yielder"
    KEY = 1

    def _init_state(self):
        self._y = {}

    def _raw(self, sf):
        if not sf.in_way:
            return sf.go
        y = self._y.get(sf.gap)
        if y is None:
            y = self._y[sf.gap] = _sig1(SHARP * (self.params["reach"] - sf.gap + 0.5))
        h = self.params["hesitation"]
        go, yld = 1 - y, y * (1 - h)
        return _intent_probs(sf, go, yld)


class _PusherOne(_StatefulOne):
    type_name = "pusher"

    def _init_state(self):
        self.standoff = 0.0

    def _update(self, sf):
        if sf.prev_in_way and sf.prev_gap <= STANDOFF_GAP:
            self.standoff = self.standoff + 1.0

    def _state_key(self):
        return self.standoff

    def _raw(self, sf):
        if not sf.in_way:
            return sf.go
        y = _sig1(SHARP * (self.standoff - self.params["patience"] + 0.5))
        go = (1 - y) * (not sf.gap <= 1)
        return _intent_probs(sf, go, y)

    def state(self):
        return {"standoff": self.standoff}


class _ReactiveOne(OneGame):
    type_name = "reactive"
    KEY = 2
    _MIRROR = Reactive._MIRROR.tolist()

    def _raw(self, sf):
        if not sf.in_way:
            return sf.go
        pg = self.params["p_go"]
        om = sf.other_move
        m = self.params["mirror"] if om >= 0 else 0.0
        mr = self._MIRROR[om if om > 0 else 0]
        go, yld = m * mr[0] + (1 - m) * pg, m * mr[2] + (1 - m) * (1 - pg)
        return _intent_probs(sf, go, yld)


class _TomOne(_StatefulOne):
    type_name = "tom"
    _LLR = _TOM_LLR.tolist()

    def _init_state(self):
        p = self.params["prior"]
        self.logit = float(_np_log(p / (1 - p)))
        self._inv = 1.0 / max(self.params["temp"], 1e-6)
        self._b_at = None

    def _update(self, sf):
        om = sf.other_move
        self.logit = self.logit + (self._LLR[om if om > 0 else 0] if (sf.prev_in_way and om >= 0) else 0.0)

    def _state_key(self):
        return self.logit

    def _raw(self, sf):
        if not sf.in_way:
            return sf.go
        if self._b_at != self.logit:
            self._b, self._b_at = _sig1(self.logit), self.logit
        go, yld = _qgo(self._b, sf.util, self._inv)
        return _intent_probs(sf, go, yld)

    def state(self):
        return {"logit": self.logit}


class _LevelKOne(OneGame):
    type_name = "level-k"

    def _init_state(self):
        self.k = int(self.params["k"])
        self._inv = 1.0 / max(self.params["temp"], 1e-6)
        self.KEY = 0 if self.k < 1 else 3               # level 0: my cell only

    def _go_me(self, j, sf):
        """P(go) of level ``j`` from my perspective (LevelK._level_go's ``me[j]``)."""
        if j == 0:
            l0 = self.params["l0_go"]
            return l0 + (1 - l0) / sf.n_legal
        return _qgo(1 - self._go_ot(j - 1, sf), sf.util, self._inv)[0]

    def _go_ot(self, j, sf):
        """... and from the other's (``ot[j]``; the gap is mine, as in the batched code)."""
        if j == 0:
            l0 = self.params["l0_go"]
            return l0 + (1 - l0) / max(sf.o_n_legal, 1.0)
        return _qgo(1 - self._go_me(j - 1, sf), sf.o_util, self._inv)[0]

    def _raw(self, sf):
        k = self.k
        if k < 1:
            l0 = self.params["l0_go"]
            go, lu = sf.go, sf.lu
            return (l0 * go[0] + (1 - l0) * lu[0], l0 * go[1] + (1 - l0) * lu[1],
                    l0 * go[2] + (1 - l0) * lu[2], l0 * go[3] + (1 - l0) * lu[3])
        if not sf.in_way:
            return sf.go
        go, yld = _qgo(1 - self._go_ot(k - 1, sf), sf.util, self._inv)
        return _intent_probs(sf, go, yld)


ONE_GAME: dict[str, type[OneGame]] = {c.type_name: c for c in
                                      (_UniformOne, _YielderOne, _PusherOne, _ReactiveOne, _TomOne, _LevelKOne)}


TYPES: dict[str, type[Player]] = {c.type_name: c for c in (Uniform, Yielder, Pusher, Reactive, TheoryOfMind, LevelK)}


def make_player(type_name: str, **dists) -> Player:
    try:
        cls = TYPES[type_name]
    except KeyError:
        raise PlayerSpecError(f"unknown player type {type_name!r}; valid: {', '.join(TYPES)}") from None
    return cls(**dists)


class UniformRandomHuman(Policy):
    """A human that picks a legal action uniformly at random each step (the local fallback
    population while no population named ``mixed`` is registered)."""

    name = "uniform-random(local)"

    def act(self, obs: Observation, rng: np.random.Generator) -> np.ndarray:
        return sample_legal(obs.legal, None, rng)

    def action_probs(self, obs: Observation) -> np.ndarray:
        legal = obs.legal.astype(float)
        return legal / legal.sum(axis=1, keepdims=True)


__all__ = ["GO", "HOLD", "YIELD", "Param", "Player", "Uniform", "Yielder", "Pusher", "Reactive",
           "TheoryOfMind", "LevelK", "TYPES", "make_player", "features", "utilities", "quantal",
           "sample_param", "PlayerSpecError", "AGENT", "HUMAN", "NONE", "OneGame", "ONE_GAME", "NotFast",
           "one_features", "UniformRandomHuman"]
