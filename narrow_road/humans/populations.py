"""Populations of human-like participants: a mixture of scripted player types, one participant per game.

A :class:`Population` is a :class:`narrow_road.policy.Policy`.  At :meth:`Population.reset` every game
of the batch draws one participant from the ``rng``: a *component* by its mixture weight, then the
component's parameters from its distributions (see :func:`narrow_road.humans.players.sample_param`).
``act`` plays every type's games at once (:meth:`Population._act_fused`: the facts of the games' velocity
states gathered once, each type's intents on its rows of them, one mix and one inverse-CDF draw for the whole
batch - the same numbers and draws as each type's own vectorised ``act``, tested; no per-game Python loop);
``action_probs`` gives the drawn participant's exact move probabilities.

A population is serialisable as JSON (:meth:`Population.to_spec` / :meth:`Population.from_spec`)::

    {"name": "mixed", "description": "...",
     "components": [{"type": "yielder", "weight": 0.3,
                     "params": {"reach": {"uniform": [1, 3]}, "hesitation": {"beta": [2, 8]}, "eps": 0.05}},
                    ...],
     "meta": {...}}

Named populations shipped with the package (each a ``humans`` SPEC for ``narrow-road evaluate``;
:func:`describe` prints them):

* ``uniform-random`` - every move uniform over the legal moves (the floor of human-likeness).
* ``cautious``       - mostly yielders with a long reach, some theory-of-mind players with a low prior
  that the other yields, a few quick-to-yield pushers.
* ``assertive``      - mostly pushers with long patience, level-1/2 players whose level 0 goes, mirrors,
  a few hesitant short-reach yielders.
* ``mixed``          - every type in similar shares with broad parameter ranges.
* ``study-fit``      - calibrated by maximum likelihood on the study's human moves
  (:mod:`narrow_road.humans.calibrate`, ``scripts/calibrate_study_fit.py``); parameters only, stored in
  ``narrow_road/data/study-fit.json`` with the held-out log-likelihoods in its ``meta``.

Batch-1 fast path.  A gymnasium env plays one game at a time, where the batched code above pays numpy's
per-call overhead for a single row.  With ``batch == 1`` (and :attr:`Population.fastpath` on),
:meth:`Population.reset` draws the participant with the same Generator calls in the same order as the
batched code (one ``rng.random()`` for the component - what ``rng.choice(..., p=weights)`` does inside -
then the component's parameters, each by the scalar form of its :func:`sample_param` call), and the
participant plays through :class:`narrow_road.humans.players.OneGame` (plain-float arithmetic,
identical to the batched code, one ``rng.random()`` a move).  :meth:`Population.act_index` is the entry
for callers that hold the velocity state index (``GridRoadEnv``).  The batched state (``component``,
``participant_params``, the players' arrays) is built on first use from the drawn participant, so every
method behaves as after the general reset; ``tests/test_populations_fastpath.py`` checks that both paths
draw the same participants and play the same moves.

Other humans SPECs: ``pop:PATH`` loads a population JSON (e.g. written by ``narrow-road calibrate``);
``model:PATH`` is a fitted tabular human model (the planning team's LaplaceModel, itself a Policy for the
human side), so any fitted model is a population too; ``table:PATH#NAME`` plays a study table as the human.
"""
from __future__ import annotations

import copy
import json
from bisect import bisect_right
from pathlib import Path

import numpy as np

from narrow_road.files import write_atomic
from narrow_road.humans.players import (ONE_GAME, TYPES, NotFast, Param, PlayerSpecError, dist_mean,
                                             make_player, one_features, sample_param)
from narrow_road.humans.players import (FUSED_TYPES, LevelK, TabFeatures, Uniform, _Ctx, intents_to_actions,
                                        level0, mix_and_draw, state_tables)
from narrow_road.data import safejson
from narrow_road.grid.rules import AGENT, GridConfig
from narrow_road.grid.states import decode_index, velocity_index_fast
from narrow_road.policy import Observation, Policy
from narrow_road.registry import register_humans, register_humans_prefix

STUDY_FIT_PATH = Path(__file__).resolve().parents[1] / "data" / "study-fit.json"


def _sub_obs(obs: Observation, idx: np.ndarray) -> Observation:
    return Observation(obs.cfg, obs.side, obs.me[idx], obs.other[idx], obs.me_prev[idx],
                       obs.other_prev[idx], np.asarray(obs.t)[idx], np.asarray(obs.active)[idx])


class _NoPlan(Exception):
    """A distribution the batch-1 fast path does not draw itself (the general path then does, and reports
    any error in it)."""


def _finish(p: Param):
    """np.clip(v, lo, hi) (and np.round for integer parameters) of one finite float."""
    lo, hi = float(p.lo), float(p.hi)
    if p.integer:
        return lambda v: float(round(lo if v < lo else hi if v > hi else v))   # round half to even, as np.round
    return lambda v: lo if v < lo else hi if v > hi else v


def _inside(p: Param, lo: float, hi: float) -> bool:
    """Every float ``lo + (hi - lo) * u`` (0 <= u < 1) is within p's bounds: clipping is the identity."""
    return not p.integer and p.lo <= lo <= hi and hi + 1e-9 * max(1.0, abs(hi)) < p.hi


def _scalar_draw(dist, p: Param):
    """A function ``rng -> float`` drawing what ``sample_param(dist, p, 1, rng)[0]`` draws, with the same
    Generator consumption (checked in tests/test_populations_fastpath.py); _NoPlan for anything else."""
    fin = _finish(p)
    if isinstance(dist, (int, float)) and not isinstance(dist, bool):
        v = float(sample_param(dist, p, 1, None)[0])
        return lambda rng: v
    if not (isinstance(dist, dict) and len(set(dist) - {"p"}) == 1):
        raise _NoPlan
    kind = next(k for k in dist if k != "p")
    arg = dist[kind]
    try:
        if kind == "fixed":
            v = float(sample_param(dist, p, 1, None)[0])
            return lambda rng: v
        if kind == "uniform":
            lo, hi = map(float, arg)
            span = hi - lo                          # Generator.uniform: low + (high - low) * next_double
            if not np.isfinite(span) or span < 0:  # (Generator.uniform rejects high < low)
                raise _NoPlan
            if _inside(p, lo, hi):
                return lambda rng: lo + span * rng.random()
            return lambda rng: fin(lo + span * rng.random())
        if kind == "beta":
            a, b = map(float, arg)
            if not (a > 0 and b > 0 and np.isfinite(a) and np.isfinite(b)):
                raise _NoPlan
            plo, span = p.lo, p.hi - p.lo
            return lambda rng: fin(plo + span * rng.beta(a, b))
        if kind == "normal":
            mu, sd = map(float, arg)
            if not (np.isfinite(mu) and np.isfinite(sd) and sd >= 0):
                raise _NoPlan
            return lambda rng: fin(rng.normal(mu, sd))
        if kind == "choice":
            vals = np.asarray(arg, float)
            if vals.ndim != 1 or len(vals) == 0 or not np.all(np.isfinite(vals)):
                raise _NoPlan
            vl = vals.tolist()
            if dist.get("p") is None:               # Generator.choice: integers(0, len, dtype=int64)
                n = len(vl)
                return lambda rng: fin(vl[int(rng.integers(0, n, dtype=np.int64))])
            pr = np.asarray(dist["p"], float)
            if pr.shape != vals.shape or not np.all(np.isfinite(pr)) or np.any(pr < 0) or not pr.sum() > 0:
                raise _NoPlan
            pr = pr / pr.sum()
            if abs(pr.sum() - 1.0) > np.sqrt(np.finfo(np.float64).eps):
                raise _NoPlan
            cdf = pr.cumsum()                       # Generator.choice: cdf /= cdf[-1]; searchsorted(random())
            cdf /= cdf[-1]
            cl = cdf.tolist()
            return lambda rng: fin(vl[bisect_right(cl, rng.random())])
    except (TypeError, ValueError):
        raise _NoPlan from None
    raise _NoPlan


class Population(Policy):
    """A mixture of participant types.  ``components``: list of dicts ``{"type", "weight", "params"}``.

    ``fastpath`` (default True): play batches of one through the scalar path (module doc); set it to
    False on an instance (or the class) to force the batched path.  ``state_tables`` (default True): the
    batched ``act`` gathers the players' position facts from per-velocity-state tables
    (:func:`narrow_road.humans.players.state_tables`; the same values and draws, faster); False
    computes them from the observation (:class:`narrow_road.humans.players.Features`)."""

    fastpath = True
    state_tables = True
    reads_velocity_index = True

    def __init__(self, components: list[dict], name: str = "population", description: str = "",
                 meta: dict | None = None):
        if not components:
            raise PlayerSpecError(f"population {name!r} has no components")
        self.components = []
        for i, c in enumerate(components):
            if not isinstance(c, dict) or "type" not in c:
                raise PlayerSpecError(f"population {name!r}: component {i} needs a 'type' (got {c!r})")
            w = c.get("weight", 1.0)
            try:
                ok = isinstance(w, (int, float, np.number)) and not isinstance(w, bool) and np.isfinite(w) and w >= 0
            except OverflowError:
                ok = False
            if not ok:
                raise PlayerSpecError(f"population {name!r}: component {i} has a bad weight {w!r:.40} "
                                      f"(a finite number >= 0)")
            w = float(w)
            params = c.get("params", {})
            if not isinstance(params, dict):
                raise PlayerSpecError(f"population {name!r}: component {i} params must be an object, got "
                                      f"{params!r:.40}")
            params = dict(params)
            if not isinstance(c["type"], str):
                raise PlayerSpecError(f"population {name!r}: component {i} type must be a string")
            make_player(c["type"], **params)  # validates type and parameter names
            self.components.append({"type": c["type"], "weight": w, "params": params})
        wsum = sum(c["weight"] for c in self.components)
        if wsum <= 0:
            raise PlayerSpecError(f"population {name!r}: weights sum to zero")
        self.weights = np.array([c["weight"] for c in self.components]) / wsum
        self.name, self.description, self.meta = name, description, dict(meta or {})
        self._types = sorted({c["type"] for c in self.components}, key=list(TYPES).index)
        self._players = {t: make_player(t) for t in self._types}
        self._one = None          # the batch-1 participant (OneGame) while the batched state is not built
        self._plan_built = False
        self._one_cfg = self._one_side = None

    # ---- the batch-1 fast path
    def _fast_plan(self):
        """Per component: (OneGame class, [(param name, scalar draw)], shared memo or None); None if some
        distribution is not handled (then every reset takes the general path)."""
        if not self._plan_built:
            self._plan_built = True
            self._plan = None
            try:
                plan = []
                for c in self.components:
                    cls = TYPES[c["type"]]
                    proto = make_player(c["type"], **c["params"])
                    draws = [(p.name, _scalar_draw(proto.dists[p.name], p)) for p in cls.params()]
                    fixed = all(isinstance(proto.dists[p.name], (int, float)) or "fixed" in proto.dists[p.name]
                                for p in cls.params())
                    # participants with identical parameters share a memo
                    plan.append((ONE_GAME[c["type"]], draws, {} if fixed else None))
            except _NoPlan:
                return None
            cdf = self.weights.cumsum()             # Generator.choice(len, p=weights): cdf, then random()
            cdf /= cdf[-1]
            self._cdf = cdf.tolist()
            self._plan = plan
        return self._plan

    def _reset_one(self, cfg: GridConfig, side: int, rng: np.random.Generator, plan) -> None:
        ci = bisect_right(self._cdf, rng.random())
        cls, draws, _ = plan[ci]
        params = {}
        for name, draw in draws:                    # in Player.params() order, as the batched reset
            params[name] = draw(rng)
        if cfg is not self._one_cfg or side != self._one_side:   # per grid and side: features, shared memos
            self._one_cfg, self._one_side = cfg, side
            self._one_feats = one_features(cfg, side)
            self._one_memos = [None if sh is None else sh.setdefault((cfg, side), {}) for _, _, sh in plan]
        one = self._one = cls(cfg, side, params, self._one_memos[ci], self._one_feats)
        one.fallback = self._declined
        self._one_ci = ci
        self.act_index = one.act                    # callers holding act_index call the participant directly

    def _materialise(self) -> None:
        """Build the batched state (players' arrays) of the batch-1 participant, as the general reset
        would have, with its current internal state; the batched path plays from here on."""
        one = self._one
        if one is None:
            return
        self._retire()
        ci = self._one_ci
        t = self.components[ci]["type"]
        self._component = np.array([ci])
        self._type_index = np.array([self._types.index(t)])
        self.__dict__["_idx"] = {}
        for ti, tt in enumerate(self._types):
            idx = np.flatnonzero(self._type_index == ti)
            self.__dict__["_idx"][tt] = idx
            player = self._players[tt]
            params = {p.name: np.full(len(idx), one.params[p.name]) if tt == t else np.empty(0)
                      for p in player.params()}
            player.reset(self.cfg, self.side, len(idx), None, params=params)
            if tt == t:
                player._seen_t[0] = one.seen_t
                for name, v in one.state().items():
                    getattr(player, name)[0] = v

    @property
    def component(self) -> np.ndarray:
        self._materialise()
        return self._component

    @component.setter
    def component(self, v):
        self._component = v

    @property
    def type_index(self) -> np.ndarray:
        self._materialise()
        return self._type_index

    @type_index.setter
    def type_index(self, v):
        self._type_index = v

    @property
    def _idx(self) -> dict:
        self._materialise()
        return self.__dict__["_idx"]

    @_idx.setter
    def _idx(self, v):
        self.__dict__["_idx"] = v

    def __getstate__(self):
        """Pickle / deepcopy: the batched state (built from a batch-1 participant first); the fast path's
        plan (closures) and caches are rebuilt on the next reset."""
        self._materialise()
        d = self.__dict__.copy()
        for k in ("_plan", "_cdf", "_one_feats", "_one_memos", "act_index", "_one_ci", "_tab", "_tab_key",
                  "_fused"):
            d.pop(k, None)
        d["_plan_built"], d["_one_cfg"], d["_one_side"] = False, None, None
        return d

    def _retire(self) -> None:
        """Drop the batch-1 participant: a caller still holding its ``act`` is sent to :meth:`_declined`."""
        one = self._one
        if one is not None:
            one.retire()
            self._one = None
        self.__dict__.pop("act_index", None)

    def act_index(self, j: int, t: int, rng: np.random.Generator) -> int:
        """One move of a batch-of-one game given its velocity state index ``j``
        (:func:`narrow_road.grid.states.state_index` of agent, human, agent_prev, human_prev) and step
        ``t``: the same move as ``act`` on that observation.  After a batch-1 reset this attribute is
        the participant's own :meth:`OneGame.act` (fetch it again after every reset)."""
        one = self._one
        if one is not None:
            return one.act(j, t, rng)
        return self._declined(j, t, rng)

    def _declined(self, j: int, t: int, rng: np.random.Generator) -> int:
        """The batched path for a move the participant declined (or after it was retired)."""
        self._materialise()
        return int(self.act(self._obs_of_index(j, t), rng)[0])

    def _obs_of_index(self, j: int, t: int) -> Observation:
        a, h, ap, hp = (np.array([int(x)]) for x in decode_index(self.cfg, j, velocity=True))
        me, other, mp, op = (a, h, ap, hp) if self.side == AGENT else (h, a, hp, ap)
        return Observation(self.cfg, self.side, me, other, mp, op, np.array([t]), np.ones(1, bool))

    def _index_of_obs(self, obs: Observation) -> int:
        c = self.cfg.n_cells
        return ((int(obs.agent[0]) * c + int(obs.human[0])) * (c + 1) + int(obs.agent_prev[0]) + 1) * (c + 1) \
            + int(obs.human_prev[0]) + 1

    # ---- serialisation
    def to_spec(self) -> dict:
        return {"name": self.name, "description": self.description,
                "components": copy.deepcopy(self.components), "meta": copy.deepcopy(self.meta)}

    @classmethod
    def from_spec(cls, spec: dict) -> "Population":
        if not isinstance(spec, dict) or not isinstance(spec.get("components"), list):
            raise PlayerSpecError("a population spec is a JSON object with a 'components' list")
        for k in ("name", "description"):
            if k in spec and not isinstance(spec[k], str):
                raise PlayerSpecError(f"a population spec's {k!r} must be a string, got {spec[k]!r:.40}")
        if spec.get("meta") is not None and not isinstance(spec["meta"], dict):
            raise PlayerSpecError("a population spec's 'meta' must be an object")
        return cls(spec["components"], spec.get("name", "population"), spec.get("description", ""),
                   spec.get("meta"))

    @classmethod
    def load(cls, path) -> "Population":
        try:
            spec = safejson.load_file(path, "population JSON file")
        except safejson.JSONFileError as e:
            raise PlayerSpecError(f"population file {e}") from None
        return cls.from_spec(spec)

    def save(self, path) -> Path:
        return write_atomic(path, json.dumps(self.to_spec(), indent=2) + "\n")

    # ---- Policy
    def reset(self, cfg: GridConfig, side: int, batch: int, rng: np.random.Generator) -> None:
        super().reset(cfg, side, batch, rng)
        if self._one is not None:
            self._retire()
        if batch == 1 and self.fastpath and rng is not None:
            plan = self._plan if self._plan_built else self._fast_plan()
            if plan is not None:
                return self._reset_one(cfg, side, rng, plan)
        self.__dict__.pop("act_index", None)
        comp = rng.choice(len(self.components), size=batch, p=self.weights)
        self.component = comp
        types = np.array([self._types.index(c["type"]) for c in self.components])[comp]
        self.type_index = types
        self._idx = {}
        for ti, t in enumerate(self._types):
            idx = np.flatnonzero(types == ti)
            self._idx[t] = idx
            player = self._players[t]
            # draw each game's parameters from its own component's distributions
            params = {p.name: np.empty(len(idx)) for p in player.params()}
            sub = comp[idx]
            for ci, c in enumerate(self.components):
                if c["type"] != t:
                    continue
                m = sub == ci
                if not m.any():
                    continue
                proto = make_player(t, **c["params"])
                for p in player.params():
                    params[p.name][m] = sample_param(proto.dists[p.name], p, int(m.sum()), rng)
            player.reset(cfg, side, len(idx), rng, params=params)

    def participant_params(self) -> list[dict]:
        """The drawn participant of each game: component index, type and parameter values."""
        out = [None] * self.batch
        for t, idx in self._idx.items():
            pl = self._players[t]
            for j, i in enumerate(idx):
                out[i] = {"component": int(self.component[i]), "type": t,
                          **{k: float(v[j]) for k, v in pl.p.items()}}
        return out

    def current_participant(self) -> dict:
        """The participant of a batch-of-one game (as :meth:`participant_params` gives it) without leaving
        the batch-1 fast path (``GridRoad-v0`` puts it in every ``info``)."""
        one = self._one
        if one is not None:
            ci = self._one_ci
            t = self.components[ci]["type"]
            names = [p.name for p in self._players[t].params()]
            if names and list(one.params) == names:
                return {"component": int(ci), "type": t, **{k: float(one.params[k]) for k in names}}
            if not names and not one.params:   # a type that draws nothing (uniform): its fixed values
                fixed = self.__dict__.setdefault("_fixed_participants", {})
                if (ci, cfg_key := (self.cfg, self.side)) not in fixed:
                    proto = make_player(t, **self.components[ci]["params"])
                    proto.reset(self.cfg, self.side, 1, None, params={})
                    fixed[ci, cfg_key] = {k: float(v[0]) for k, v in proto.p.items()}
                return {"component": int(ci), "type": t, **fixed[ci, cfg_key]}
        return self.participant_params()[0]

    def participant_types(self) -> list[dict]:
        """Per-game participant (for the engine's records): see :meth:`participant_params`."""
        return self.participant_params()

    def compact(self, keep: np.ndarray) -> None:
        """Keep only the games ``keep`` (sorted indices into the current batch)."""
        keep = np.asarray(keep)
        new_pos = np.full(self.batch, -1, dtype=np.int64)
        new_pos[keep] = np.arange(len(keep))
        fused = self._fused_order(self.batch) if "_fused" in self.__dict__ else None
        for t, idx in self._idx.items():
            kept = new_pos[idx] >= 0
            self._players[t].compact(np.flatnonzero(kept))
            self._idx[t] = new_pos[idx[kept]]
        self.component = self.component[keep]
        self.type_index = self.type_index[keep]
        self.batch = len(keep)
        if fused is not None:    # the fused step's arrays, kept row for row (what _fused_order would rebuild)
            self._keep_fused(fused, new_pos)

    def _keep_fused(self, fused, new_pos) -> None:
        order, e, ome, blocks, intents, r0, l0, uni = fused
        pos = new_pos[order]
        kf = pos >= 0                                # the kept games, in the fused order
        at = np.cumsum(kf) - 1                       # old position in the fused order -> new one
        ends = np.cumsum(kf)
        kept_blocks = []
        for pl, lo, hi in blocks:
            a, b = (int(ends[lo - 1]) if lo else 0), int(ends[hi - 1])
            if b > a:
                kept_blocks.append((pl, a, b))
        if intents is not None:
            intents = intents[kf]
            intents = None if intents.all() else intents
        k0, ku = kf[r0], kf[uni]
        out = (pos[kf], e[kf], ome[kf], kept_blocks, intents, at[r0[k0]], l0[k0], at[uni[ku]])
        players = [self._players[t] for t in self._idx]
        self.__dict__["_fused"] = (list(self._idx.values()), [pl.p["eps"] if pl.MIXES else None for pl in players],
                                   out)

    def action_probs(self, obs: Observation) -> np.ndarray:
        one = self._one
        if one is not None and len(obs.me) == 1:
            try:
                return np.array([one.probs(self._index_of_obs(obs), int(np.asarray(obs.t).reshape(-1)[0]))])
            except NotFast:
                pass
        p = np.empty((len(obs.me), 4))
        for t, idx in self._idx.items():
            if len(idx):
                p[idx] = self._players[t].action_probs(_sub_obs(obs, idx))
        return p

    def act(self, obs: Observation, rng: np.random.Generator) -> np.ndarray:
        one = self._one
        if one is not None and len(obs.me) == 1:
            try:
                return np.array([one.act(self._index_of_obs(obs), int(np.asarray(obs.t).reshape(-1)[0]), rng)],
                                dtype=np.int64)
            except NotFast:
                pass
        j = self._state_index(obs)
        if j is not None:        # every fact from the per-state tables (same values, same draws)
            tab, steps = self._tab, np.asarray(obs.t)
            if len(self._idx) == 1:
                (t,) = self._idx
                return self._players[t].act_tab(TabFeatures(tab, j), steps, rng)
            fused = self._fused_order(len(j))
            if fused is not None:
                return self._act_fused(tab, j, steps, rng, *fused)
            a = np.empty(len(j), dtype=np.int64)
            for t, idx in self._idx.items():
                if len(idx):
                    a[idx] = self._players[t].act_tab(TabFeatures(tab, j.take(idx)), steps.take(idx), rng)
            return a
        a = np.empty(len(obs.me), dtype=np.int64)
        if len(self._idx) == 1:
            (t,) = self._idx
            return self._players[t].act(obs, rng)
        for t, idx in self._idx.items():
            if len(idx):
                a[idx] = self._players[t].act(_sub_obs(obs, idx), rng)
        return a

    def _fused_order(self, batch: int):
        """What :meth:`_act_fused` needs of the games' types, kept until a reset or a compaction replaces the
        index or parameter arrays: ``order`` (the games type by type, each type's in its order: the order in
        which the per-type :meth:`Player.act_tab` calls draw), the ``eps`` each game's rows are mixed with (0
        for a type that does not mix: ``c * 1 + 0 * u`` is ``c``) and ``1 - eps``, the types' blocks
        ``(player, start, end)`` in ``order``, ``intents`` (which games play intents when the other is in
        the way: all but uniform and level-0 games; None when all do), the level-0 games' positions and
        ``l0_go``, the uniform games' positions.  None where a type plays its own ``act_tab`` or the types
        do not cover the batch."""
        idxs = list(self._idx.values())
        players = [self._players[t] for t in self._idx]
        eps = [pl.p["eps"] if pl.MIXES else None for pl in players]
        c = self.__dict__.get("_fused")
        if (c is not None and len(c[0]) == len(idxs) and all(x is y for x, y in zip(c[0], idxs))
                and all(x is y for x, y in zip(c[1], eps))):
            return c[2]
        out = None
        if all(type(pl) in FUSED_TYPES for pl in players) and sum(len(i) for i in idxs) == batch:
            order = np.concatenate(idxs) if idxs else np.empty(0, np.int64)
            e = np.concatenate([np.asarray(x, float) if x is not None else np.zeros(len(i))
                                for x, i in zip(eps, idxs)]) if idxs else np.empty(0)
            blocks, plays, r0, l0, uni, off = [], [], [], [], [], 0
            for pl, i in zip(players, idxs):
                n = len(i)
                if n:
                    blocks.append((pl, off, off + n))
                    if isinstance(pl, Uniform):
                        plays.append(np.zeros(n, bool))
                        uni.append(off + np.arange(n))
                    elif isinstance(pl, LevelK):
                        k = pl.p["k"].astype(np.int64)
                        plays.append(k >= 1)
                        r = np.flatnonzero(k < 1)
                        r0.append(off + r)
                        l0.append(pl.p["l0_go"].take(r))
                    else:
                        plays.append(np.ones(n, bool))
                off += n
            intents = np.concatenate(plays) if plays else np.ones(0, bool)
            cat = (lambda xs, dt: np.concatenate(xs) if xs else np.empty(0, dt))
            out = (order, e, 1.0 - e, blocks, None if intents.all() else intents, cat(r0, np.int64),
                   cat(l0, float)[:, None], cat(uni, np.int64))
        self.__dict__["_fused"] = (idxs, eps, out)
        return out

    def _act_fused(self, tab, j, steps, rng, order, eps, ome, blocks, intents, r0, l0, uni):
        """The per-type :meth:`Player.act_tab` calls in one pass over every game, type by type (``order``):
        each type folds in its new steps, then GO's rows of every game, the intents of the games in the way
        (each type's :meth:`Player._fused_intents` on its rows of one set of gathered facts) turned into
        moves at once, the level-0 and uniform games' rows, the ``eps`` mix, the cumulative sums and the
        inverse-CDF draw on one ``rng.random`` of the whole batch in the order the per-type calls drew theirs
        - the same operations per game as ``act_tab``'s, so the same moves."""
        B = len(j)
        jo, so = j.take(order), steps.take(order)
        for pl, lo, hi in blocks:
            pl._fold_steps(TabFeatures(tab, jo[lo:hi]), so[lo:hi])
        q = tab["go"].take(jo, axis=0)
        lu = tab["legal_uniform"].take(jo, axis=0)
        way = tab["in_way"].take(jo)
        if intents is not None:
            way &= intents
        rows = np.flatnonzero(way)
        if len(rows):
            f = TabFeatures(tab, jo.take(rows))
            ip = np.empty((len(rows), 3))
            ctx = _Ctx(self.cfg, self.side)
            cut = np.searchsorted(rows, [b[1] for b in blocks] + [B]).tolist()
            for (pl, lo, _), a, b in zip(blocks, cut, cut[1:]):
                if b > a:
                    ip[a:b] = pl._fused_intents(ctx, f.rows(a, b), rows[a:b] - lo)
            q[rows] = intents_to_actions(ip, f.on_road, f.can_down, f.can_advance)
        if len(r0):         # level 0: l0 * go + (1 - l0) * legal_uniform
            q[r0] = level0(l0, q.take(r0, axis=0), lu.take(r0, axis=0))
        if len(uni):
            q[uni] = lu.take(uni, axis=0)
        d = mix_and_draw(q.T, eps, ome, lu.T, rng)
        a = np.empty(B, dtype=np.int64)
        a[order] = d
        return a

    def _state_index(self, obs: Observation):
        """Velocity state index of every game of ``obs`` for the :func:`state_tables` path, or None
        (no tables for this grid, or a position outside the grid)."""
        if not self.state_tables:
            return None
        cfg, side = obs.cfg, obs.side
        if getattr(self, "_tab_key", None) != (cfg, side):
            self._tab, self._tab_key = state_tables(cfg, side), (cfg, side)
        if self._tab is None:
            return None
        t = np.asarray(obs.t)
        if t.shape != (len(obs.me),):
            return None
        j = obs.velocity_index
        if j is not None:       # the engine's: positions of its own game states
            return j
        c = cfg.n_cells
        a, h, ap, hp = obs.agent, obs.human, obs.agent_prev, obs.human_prev
        if not all(getattr(x, "dtype", None) == np.int64 for x in (a, h, ap, hp)):
            return None
        if (min(a.min(), h.min()) < 0 or max(a.max(), h.max()) >= c or min(ap.min(), hp.min()) < -1
                or max(ap.max(), hp.max()) >= c):
            return None
        return velocity_index_fast(c, a, h, ap, hp)

    # ---- description
    def describe(self) -> dict:
        comps = []
        for c, w in zip(self.components, self.weights):
            cls = TYPES[c["type"]]
            proto = make_player(c["type"], **c["params"])
            comps.append({"type": c["type"], "weight": float(w),
                          "params": {p.name: proto.dists[p.name] for p in cls.params()},
                          "means": {p.name: round(dist_mean(proto.dists[p.name], p), 3) for p in cls.params()}})
        return {"name": self.name, "description": self.description, "components": comps,
                "meta": self.meta}


# ---- the named populations ---------------------------------------------------------------

NAMED: dict[str, dict] = {
    "uniform-random": {
        "description": "every move uniform over the legal moves",
        "components": [{"type": "uniform", "weight": 1.0, "params": {}}],
    },
    "cautious": {
        "description": "mostly long-reach yielders; low-prior theory-of-mind players; quick-to-yield pushers",
        "components": [
            {"type": "yielder", "weight": 0.6,
             "params": {"reach": {"uniform": [2.0, 4.0]}, "hesitation": {"beta": [1, 9]}, "eps": 0.03}},
            {"type": "tom", "weight": 0.25,
             "params": {"prior": {"uniform": [0.1, 0.4]}, "temp": {"uniform": [2.0, 8.0]}, "eps": 0.03}},
            {"type": "pusher", "weight": 0.15,
             "params": {"patience": {"uniform": [0.0, 1.5]}, "eps": 0.03}},
        ],
    },
    "assertive": {
        "description": "mostly patient pushers; level-1/2 players whose level 0 goes; mirrors; a few "
                       "hesitant short-reach yielders",
        "components": [
            {"type": "pusher", "weight": 0.5,
             "params": {"patience": {"uniform": [2.0, 8.0]}, "eps": 0.05}},
            {"type": "level-k", "weight": 0.25,
             "params": {"k": {"choice": [1, 2], "p": [0.6, 0.4]}, "temp": {"uniform": [2.0, 10.0]},
                        "l0_go": 0.9, "eps": 0.05}},
            {"type": "reactive", "weight": 0.15,
             "params": {"mirror": {"uniform": [0.6, 1.0]}, "p_go": {"uniform": [0.6, 0.9]}, "eps": 0.05}},
            {"type": "yielder", "weight": 0.1,
             "params": {"reach": {"uniform": [0.5, 1.5]}, "hesitation": {"beta": [3, 3]}, "eps": 0.05}},
        ],
    },
    "mixed": {
        "description": "every type in similar shares with broad parameter ranges",
        "components": [
            {"type": "yielder", "weight": 0.2,
             "params": {"reach": {"uniform": [0.5, 4.0]}, "hesitation": {"beta": [1, 4]},
                        "eps": {"uniform": [0.0, 0.15]}}},
            {"type": "pusher", "weight": 0.2,
             "params": {"patience": {"uniform": [0.0, 8.0]}, "eps": {"uniform": [0.0, 0.15]}}},
            {"type": "reactive", "weight": 0.15,
             "params": {"mirror": {"uniform": [0.3, 1.0]}, "p_go": {"uniform": [0.2, 0.8]},
                        "eps": {"uniform": [0.0, 0.15]}}},
            {"type": "tom", "weight": 0.2,
             "params": {"prior": {"uniform": [0.2, 0.8]}, "temp": {"uniform": [1.0, 20.0]},
                        "eps": {"uniform": [0.0, 0.15]}}},
            {"type": "level-k", "weight": 0.2,
             "params": {"k": {"choice": [0, 1, 2, 3]}, "temp": {"uniform": [1.0, 20.0]},
                        "l0_go": {"uniform": [0.0, 1.0]}, "eps": {"uniform": [0.0, 0.15]}}},
            {"type": "uniform", "weight": 0.05, "params": {}},
        ],
    },
}


def named_spec(name: str) -> dict:
    """The JSON spec of a shipped population (``study-fit`` is read from the package data)."""
    if name == "study-fit":
        if not STUDY_FIT_PATH.is_file():
            raise PlayerSpecError(
                f"{STUDY_FIT_PATH} is missing; regenerate it with scripts/calibrate_study_fit.py")
        spec = json.loads(STUDY_FIT_PATH.read_text())
        spec.setdefault("name", "study-fit")
        return spec
    if name not in NAMED:
        raise PlayerSpecError(f"unknown population {name!r}; shipped: {', '.join(population_names())}")
    return {"name": name, **copy.deepcopy(NAMED[name])}


def population_names() -> list[str]:
    return list(NAMED) + ["study-fit"]


def named(name: str) -> Population:
    return Population.from_spec(named_spec(name))


def describe(name: str | None = None) -> list[dict] | dict:
    """Description (components, weights, parameter distributions and means) of one or every shipped population."""
    if name is not None:
        return named(name).describe()
    out = []
    for n in population_names():
        try:
            out.append(named(n).describe())
        except PlayerSpecError as e:
            out.append({"name": n, "description": f"unavailable: {e}", "components": [], "meta": {}})
    return out


def _factory(name):
    def make(cfg, **kw):
        return named(name)
    return make


for _n in population_names():
    register_humans(_n, (NAMED.get(_n) or {}).get("description", "calibrated on the study export"))(_factory(_n))


@register_humans_prefix("pop", "PATH (a population JSON)")
def _pop_file(rest, cfg, **kw):
    return Population.load(rest)


__all__ = ["Population", "NAMED", "named", "named_spec", "population_names", "describe", "STUDY_FIT_PATH"]
