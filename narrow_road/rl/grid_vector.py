"""GridRoad-v0's native vector env: N games as numpy arrays, the same episodes as N single envs.

``gymnasium.make_vec("narrow_road/GridRoad-v0", num_envs=N, vectorization_mode="vector_entry_point")``
gives :class:`GridRoadVectorEnv`.  The game state of every env is a column of int / float arrays; a step
is a handful of gathers from the single env's tabulated rules (:func:`narrow_road.rl.grid_env.step_table`
as arrays: one key per env, every result looked up at once), the human's move, the observation and the
info arrays.  It keeps gymnasium's vector contract (``autoreset_mode = NEXT_STEP``: the step after an
episode ends resets that env, ignoring its action, with reward 0) and returns, from ``reset(seed=s)``,
exactly what ``SyncVectorEnv`` over single :class:`~narrow_road.rl.grid_env.GridRoadEnv` envs seeded
``s + i`` returns - observations, rewards, terminations, truncations and infos (with ``participant``,
each env's drawn human batched as gymnasium batches a dict: a dict of arrays with their ``_key`` masks) -
step for step (``tests/test_rl_grid_vector.py``).  It takes the single env's arguments, ``config=`` too.

The human.  Each env keeps its own generator (gymnasium's PCG64 from ``s + i``), drawn exactly as the
single env draws it:

* a Markov human (tables, Laplace models, rules; :func:`narrow_road.rl.grid_env.human_table`) is played
  from the table for all envs at once; a stochastic one takes one uniform per move from each env's
  generator.  Uniforms are drawn ahead in blocks per env (:class:`RowStreams`: ``random(K)`` is the
  same numbers as K calls of ``random()``), so a step costs no Python call per env - the fast path
  (>= 5M steps/s at 1,024 envs, ``scripts/bench_rl.py``);
* the local uniform-random human likewise (one uniform per move);
* any other human (populations: a participant drawn per episode, with per-game state) plays each env's
  game through its own copy's batch-1 path (``act_index`` with that env's generator): the same games,
  one Python call per env and move.  :class:`RowStreams` hands the exact generator state to such calls
  (PCG64 ``advance`` past the uniforms already used), so draws of any kind interleave correctly.
"""
from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector.utils import batch_space

from narrow_road.grid import rules
from narrow_road.grid.rules import AGENT, HUMAN, N_ACTIONS, NONE, STAY
from narrow_road.policy import Observation, Policy
from narrow_road.rl.grid_env import GridEnvConfigError, GridRoadEnv, UniformRandomHuman, drawn_participant

BLOCK = 256          # uniforms drawn ahead per env


class RowStreams:
    """One numpy Generator per row, with uniforms drawn ahead in blocks (module doc).

    :meth:`uniform` takes the next uniform of each given row; :meth:`generator` returns row ``i``'s
    Generator positioned exactly after the uniforms taken so far (for draws of any other kind), and drops
    that row's block."""

    def __init__(self, gens: list[np.random.Generator], block: int = BLOCK):
        for g in gens:
            if not isinstance(g.bit_generator, np.random.PCG64):
                raise TypeError("RowStreams needs PCG64 generators (gymnasium's np_random)")
        self.gens = gens
        self.K = int(block)
        n = len(gens)
        self.buf = np.zeros((n, self.K))
        self._flat = self.buf.reshape(-1)
        self._base = np.arange(n) * self.K
        # ptr = K: no uniforms left in the block, and the generator itself is where the row's stream is
        self.ptr = np.full(n, self.K, np.int64)
        self.state = [None] * n                       # bit generator state at the block's first uniform

    def _fill(self, i: int) -> None:
        g = self.gens[i]
        self.state[i] = g.bit_generator.state
        self.buf[i] = g.random(self.K)
        self.ptr[i] = 0

    def uniform(self, rows: np.ndarray | None = None) -> np.ndarray:
        """The next uniform of each row of ``rows`` (None: every row)."""
        p = self.ptr if rows is None else self.ptr[rows]
        if p.max(initial=0) >= self.K:
            for i in (np.flatnonzero(p >= self.K) if rows is None else rows[p >= self.K]).tolist():
                if self.ptr[i] >= self.K:
                    self._fill(i)     # the block was used up: the generator is right after it
            p = self.ptr if rows is None else self.ptr[rows]
        if rows is None:
            u = self._flat[self._base + p]
            self.ptr += 1
        else:
            u = self._flat[self._base[rows] + p]
            self.ptr[rows] = p + 1
        return u

    def _sync(self, i: int) -> None:
        """Put row i's generator right after the uniforms taken from its block (and drop the block)."""
        bg = self.gens[i].bit_generator
        saved = self.state[i]
        bg.state = saved
        bg.advance(int(self.ptr[i]))
        st = bg.state                  # advance() drops the buffered 32-bit half; doubles never touch it
        st["has_uint32"], st["uinteger"] = saved["has_uint32"], saved["uinteger"]
        bg.state = st
        self.ptr[i] = self.K

    def generator(self, i: int) -> np.random.Generator:
        if self.ptr[i] < self.K:
            self._sync(i)
        return self.gens[i]


def _fits(arr, v) -> bool:
    """Whether ``v`` goes into ``arr`` as gymnasium's ``_add_info`` would have made it (same dtype rule)."""
    if not isinstance(arr, np.ndarray) or isinstance(v, (dict, np.ndarray)):
        return False
    if type(v) in (int, float, bool) or isinstance(v, np.number):
        return arr.dtype == np.dtype(type(v))
    return arr.dtype == object


def _copy_info(d: dict) -> dict:
    """A batched info dict with its arrays copied (each step hands out its own)."""
    return {k: _copy_info(v) if isinstance(v, dict) else v.copy() for k, v in d.items()}


class GridRoadVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` GridRoad-v0 games as arrays (module doc); ``kwargs`` are :class:`GridRoadEnv`'s."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, **kwargs):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise GridEnvConfigError(f"num_envs must be a positive integer, got {num_envs!r}")
        N = self.num_envs = int(num_envs)
        kwargs.pop("render_mode", None)
        self.proto = env = GridRoadEnv(**kwargs)         # validates the arguments; spaces, tables, the human
        self.cfg, self.beta, self.obs_type = env.cfg, env.beta, env.obs_type
        self.humans_spec = env.humans_spec
        self.single_observation_space, self.single_action_space = env.observation_space, env.action_space
        self.observation_space = batch_space(self.single_observation_space, N)
        self.action_space = batch_space(self.single_action_space, N)
        self.render_mode = None
        cfg = self.cfg
        c = cfg.n_cells
        tb = env._table
        self._a_to, self._h_to = np.array(tb.a_to, np.int64), np.array(tb.h_to, np.int64)
        self._da, self._dh = np.array(tb.d_agent), np.array(tb.d_human)
        self._outc, self._home_to = np.array(tb.outcome, np.int64), np.array(tb.home, bool)
        self._illegal = np.array(tb.illegal, bool)
        self._legal = np.stack([cfg.legal[AGENT, x].astype(np.int8) for x in range(c)])
        self._masks = np.concatenate([self._legal, np.array([[0, 1, 0, 0]], np.int8)])   # row c: parked
        self._c1 = c + 1
        self._beta_a, self._beta_h = self.beta, 1.0 - self.beta
        # the human
        ht = env._htab
        self._mode = "uniform" if env._uniform else "table" if ht is not None else "each"
        if self._mode == "table":
            self._det = ht.deterministic
            if self._det:
                self._hact = np.array(ht.action, np.int64)
            else:
                self._cum = np.array([ht.c0, ht.c1, ht.c2, ht.c3])
                self._last = np.array(ht.last, np.int64)
            self._known = np.array(ht.known, bool)
        elif self._mode == "uniform":
            hl = [cfg.legal_actions(HUMAN, x) for x in range(c)]
            self._nlegal = np.array([max(len(x), 1) for x in hl], np.int64)
            self._hlegal = np.array([(x + [STAY] * 4)[:4] for x in hl], np.int64)
        humans = env.config.get("humans")      # as given (kwargs or config=): a Policy object is copied per env
        # per-env copies of the human for the per-env path (and the rare table fallback)
        self._pols = [env.human_policy] + [copy.deepcopy(env.human_policy) if isinstance(humans, Policy) or
                                           self._mode == "each" else env.human_policy for _ in range(N - 1)]
        self._act_index = [None] * N
        self._pols_ready = False
        # info["participant"]: each env's drawn human (as the single env's info), batched by gymnasium's rule
        self._participants: list[dict] = [{"type": self.humans_spec}] * N
        self._participant_info: dict | None = None
        self._outcome_names = np.array(rules.OUTCOME_NAMES, dtype=object)
        self._humans_arr = np.empty(N, dtype=object)
        self._humans_arr[:] = [self.humans_spec] * N
        self._true = np.ones(N, bool)
        self._rows = np.arange(N)
        self.streams = None
        self._alloc()

    # --- state ------------------------------------------------------------------------------
    def _alloc(self):
        N = self.num_envs
        a0, h0 = self.cfg.start
        self.agent, self.human = np.full(N, a0, np.int64), np.full(N, h0, np.int64)
        self.agent_prev, self.human_prev = np.full(N, NONE, np.int64), np.full(N, NONE, np.int64)
        self.t = np.zeros(N, np.int64)
        self.home = np.zeros(N, bool)
        self.outcome = np.zeros(N, np.int64)
        self.agent_score, self.human_score = np.zeros(N), np.zeros(N)
        self._autoreset = np.zeros(N, bool)

    def _reset_rows(self, rows: np.ndarray):
        a0, h0 = self.cfg.start
        self.agent[rows], self.human[rows] = a0, h0
        self.agent_prev[rows] = self.human_prev[rows] = NONE
        self.t[rows] = 0
        self.home[rows] = False
        self.outcome[rows] = rules.RUNNING
        self.agent_score[rows] = self.human_score[rows] = 0.0
        if self._mode != "each":     # a Markov or uniform human draws nothing at reset
            if not self._pols_ready:
                for p in {id(p): p for p in self._pols}.values():
                    p.reset(self.cfg, HUMAN, 1, np.random.default_rng(0))
                self._pols_ready = True
                for i in range(self.num_envs):     # a Markov human is the same participant in every game
                    self._participants[i] = drawn_participant(self._pols[i], self.humans_spec)
        else:                        # the single env resets its human with its generator
            for i in rows.tolist():
                p = self._pols[i]
                p.reset(self.cfg, HUMAN, 1, self.streams.generator(i))
                self._act_index[i] = getattr(p, "act_index", None)
                self._participants[i] = drawn_participant(p, self.humans_spec)
            self._update_participants(rows)

    def _update_participants(self, rows: np.ndarray) -> None:
        """Write the new participants of ``rows`` into the batched info in place (what gymnasium's
        ``_add_info`` over all envs gives, without a Python pass over every env at each reset); a key or a
        kind of value the batched info has no array for yet rebuilds it from scratch."""
        sub = self._participant_info
        if sub is None:
            return
        for i in rows.tolist():
            d = self._participants[i]
            for k, v in d.items():
                arr = sub.get(k)
                if arr is None or not _fits(arr, v):
                    self._participant_info = None        # rebuilt by the next _infos
                    return
            for k in sub:
                if not k.startswith("_") and k not in d:   # a key this participant has not: masked off
                    sub[k][i] = None if sub[k].dtype == object else 0
                    sub["_" + k][i] = False
            for k, v in d.items():
                sub[k][i] = v
                sub["_" + k][i] = True
        for k in [k for k in sub if not k.startswith("_") and not sub["_" + k].any()]:
            del sub[k], sub["_" + k]              # no env has this key any more: as a fresh batch

    def _index(self, rows=None):
        c1 = self._c1
        if rows is None:
            a, h, ap, hp = self.agent, self.human, self.agent_prev, self.human_prev
        else:
            a, h, ap, hp = self.agent[rows], self.human[rows], self.agent_prev[rows], self.human_prev[rows]
        j = a * (c1 - 1)
        j += h
        j *= c1
        j += ap
        j += 1
        j *= c1
        j += hp
        j += 1
        return j

    def _obs(self):
        if self.obs_type == "cells":
            return np.stack([self.agent, self.human, self.agent_prev + 1, self.human_prev + 1], axis=1)
        return self._index()

    def _infos(self, illegal):
        parked = self.home | (self.outcome != rules.RUNNING)
        mrow = np.where(parked, self._masks.shape[0] - 1, self.agent)
        info = {"action_mask": self._masks[mrow], "illegal": illegal,
                "outcome": self._outcome_names[self.outcome], "agent_score": self.agent_score.copy(),
                "human_score": self.human_score.copy(), "t": self.t.copy(), "humans": self._humans_arr.copy()}
        for k in list(info):
            info["_" + k] = self._true.copy()
        if self._participant_info is None:   # rebuilt only when a participant changed (a game restarted)
            sub: dict = {}
            for i, d in enumerate(self._participants):
                sub = self._add_info(sub, d, i)
            self._participant_info = sub
        info["participant"], info["_participant"] = _copy_info(self._participant_info), self._true.copy()
        return info

    def action_masks(self) -> np.ndarray:
        """(num_envs, 4) bool legal actions of every game now."""
        parked = self.home | (self.outcome != rules.RUNNING)
        return self._masks[np.where(parked, self._masks.shape[0] - 1, self.agent)].astype(bool)

    # --- the human ---------------------------------------------------------------------------
    def _human(self, rows: np.ndarray | None) -> np.ndarray:
        """The human's move in the games ``rows`` (None: all)."""
        mode = self._mode
        if mode == "table":
            j = self._index(rows)
            if self._det:
                ha = self._hact[j]
                miss = ha < 0
            else:
                known = self._known[j]
                if known.all():
                    u = self.streams.uniform(rows)

                    c = self._cum
                    ha = (c[0, j] < u).view(np.int8).astype(np.int64)
                    ha += c[1, j] < u
                    ha += c[2, j] < u
                    ha += c[3, j] < u
                    np.minimum(ha, self._last[j], out=ha)
                    return ha
                rows = self._rows if rows is None else rows
                ha = np.full(len(rows), -1, np.int64)
                kr = np.flatnonzero(known)
                if len(kr):
                    jk = j[kr]
                    u = self.streams.uniform(rows[kr])
                    c = self._cum
                    a = (c[0, jk] < u).astype(np.int64) + (c[1, jk] < u) + (c[2, jk] < u) + (c[3, jk] < u)
                    ha[kr] = np.minimum(a, self._last[jk])
                miss = ~known
            if miss.any():
                rows = self._rows if rows is None else rows
                ha = ha.copy()
                for r in np.flatnonzero(miss).tolist():
                    ha[r] = self._policy_act(int(rows[r]))
            return ha
        if mode == "uniform":
            u = self.streams.uniform(rows)
            h = self.human if rows is None else self.human[rows]
            return self._hlegal[h, (u * self._nlegal[h]).astype(np.int64)]
        rows = self._rows if rows is None else rows
        j = self._index(rows).tolist()
        out = np.empty(len(rows), np.int64)
        for r, i in enumerate(rows.tolist()):
            f = self._act_index[i]
            g = self.streams.generator(i)
            out[r] = f(j[r], int(self.t[i]), g) if f is not None else self._policy_act(i)
        return out

    def _policy_act(self, i: int) -> int:
        """The single env's last resort: the human policy's batched ``act`` on a batch of one."""
        obs = Observation(self.cfg, HUMAN, self.human[i:i + 1].copy(), self.agent[i:i + 1].copy(),
                          self.human_prev[i:i + 1].copy(), self.agent_prev[i:i + 1].copy(), self.t[i:i + 1].copy(),
                          np.ones(1, bool))
        return int(self._pols[i].act(obs, self.streams.generator(i))[0])

    # --- stepping ------------------------------------------------------------------------------
    def _advance(self, rows: np.ndarray | None, aa: np.ndarray):
        """One step of the games ``rows`` (None: all; agent actions ``aa``): (reward, illegal) per row."""
        ha = self._human(rows)
        if rows is None:
            a, h, home, t = self.agent, self.human, self.home, self.t
        else:
            a, h, home, t = self.agent[rows], self.human[rows], self.home[rows], self.t[rows]
        c = self.cfg.n_cells
        k = a * c
        k += h
        k *= 2
        k += home
        k *= N_ACTIONS
        k += aa
        k *= N_ACTIONS
        k += ha
        k *= 2
        k += t >= self.cfg.max_steps - 1          # the last step of the cap
        da, dh = self._da[k], self._dh[k]
        if rows is None:
            self.agent_prev, self.human_prev = a, h
            self.agent, self.human = self._a_to[k], self._h_to[k]
            self.t = t + 1
            self.agent_score += da
            self.human_score += dh
            self.outcome = self._outc[k]
            self.home = self._home_to[k]
        else:
            self.agent_prev[rows], self.human_prev[rows] = a, h
            self.agent[rows], self.human[rows] = self._a_to[k], self._h_to[k]
            self.t[rows] = t + 1
            self.agent_score[rows] += da
            self.human_score[rows] += dh
            self.outcome[rows] = self._outc[k]
            self.home[rows] = self._home_to[k]
        r = self._beta_a * da
        r += self._beta_h * dh
        return r, self._illegal[k]

    def reset(self, *, seed=None, options=None):
        N = self.num_envs
        if seed is None:
            seeds = [None] * N
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(N)]
        else:
            seeds = list(seed)
        if len(seeds) != N:
            raise ValueError(f"seed list of length {len(seeds)} for num_envs={N}")
        if self.streams is None or any(s is not None for s in seeds):
            old = self.streams
            gens = [seeding.np_random(s)[0] if s is not None or old is None else old.generator(i)
                    for i, s in enumerate(seeds)]
            self.streams = RowStreams(gens)
        self._alloc()
        self._reset_rows(self._rows)
        return self._obs(), self._infos(np.zeros(N, bool))

    def step(self, actions):
        N = self.num_envs
        acts = np.asarray(actions)
        if acts.size != N:
            raise ValueError(f"expected {N} actions, got shape {acts.shape}")
        acts = acts.reshape(N)
        if acts.dtype.kind not in "iu":
            if acts.dtype.kind == "f" and np.all(acts == np.floor(acts)):
                acts = acts.astype(np.int64)
            else:
                raise ValueError(f"actions must be integers in 0..3 (advance, stay, down, up), got {actions!r}")
        acts = acts.astype(np.int64)
        ar = self._autoreset
        if ar.any():
            live = np.flatnonzero(~ar)
            reset_rows = np.flatnonzero(ar)
        else:
            live, reset_rows = None, None
        aa = acts if live is None else acts[live]
        bad = (aa < 0) | (aa >= N_ACTIONS)
        if bad.any():
            env = int(np.flatnonzero(bad)[0] if live is None else live[bad][0])
            raise ValueError(f"action must be in 0..3 (advance, stay, down, up), got {aa[bad][0]!r} for env {env}")
        if live is None:
            rew, illegal = self._advance(None, aa)
            park = np.flatnonzero(self.home & (self.outcome == rules.RUNNING))
        else:
            rew = np.zeros(N)
            illegal = np.zeros(N, bool)
            if len(live):
                r, ill = self._advance(live, aa)
                rew[live] = r
                illegal[live] = ill
            park = live[self.home[live] & (self.outcome[live] == rules.RUNNING)]
        if len(park):
            stay = np.full(len(park), STAY, np.int64)
            while len(park):                      # parked: play out the human's drive within this step
                r, _ = self._advance(park, stay[:len(park)])
                rew[park] += r
                park = park[self.home[park] & (self.outcome[park] == rules.RUNNING)]
        if reset_rows is not None:
            self._reset_rows(reset_rows)
        out = self.outcome
        term = (out == rules.ARRIVED) | (out == rules.COLLISION)
        trunc = out == rules.TIMEOUT
        if reset_rows is not None:
            term[reset_rows] = trunc[reset_rows] = False
        self._autoreset = term | trunc
        return self._obs(), rew, term, trunc, self._infos(illegal)

    def close_extras(self, **kwargs):
        self.proto.close()


__all__ = ["GridRoadVectorEnv", "RowStreams", "BLOCK"]
