"""HumanSide-v0's native vector env: N games from the human's side as numpy arrays, the same episodes as N
single envs.

``gymnasium.make_vec("narrow_road/HumanSide-v0", num_envs=N, vectorization_mode="vector_entry_point")`` calls
:func:`human_side_vector_env`, which gives a :class:`HumanSideVectorEnv` when the agents can be played from
tables (below) and otherwise gymnasium's ``SyncVectorEnv`` over N :class:`~narrow_road.rl.human_env.
HumanSideEnv` (the same results, one Python env per game).  The board, the step tables, the per-env
generators and the action checks are GridRoad-v0's (:class:`narrow_road.rl.grid_vector.GridVectorBase`):
a step is a few gathers - the agent's move from its table, the next state, both score changes, the
outcome - and a finished game waits in the sentinel state for the next step, which restarts it
(``autoreset_mode = NEXT_STEP``, reward 0, its action ignored).  Unlike GridRoad-v0 nothing is played out
within a step: once the agent has arrived the learner drives on alone.  From ``reset(seed=s)`` it returns
exactly what ``SyncVectorEnv`` over single envs seeded ``s + i`` returns - observations, rewards,
terminations, truncations and infos - step for step (``tests/test_rl_human_vector.py``).

Agents played from tables (:class:`~narrow_road.rl.grid_vector.MarkovTable` over every reachable state,
an illegal move already replaced by stay as the single env replaces it):

* one Markov agent (a position rule, a study table, a solved MDP) whose ``reset`` draws nothing from the
  game's generator and whose ``act`` draws nothing (deterministic) or one uniform (stochastic: the env draws
  it from that env's generator, ahead in blocks);
* an :class:`~narrow_road.rl.human_env.AgentMixture` of such deterministic agents (the default: the study's
  four): each game's agent is drawn at reset by ``integers(M)`` from its generator - drawn ahead in blocks
  for all envs (``integers(M, size=K)`` is the same numbers as K calls), so a reset costs no Python call
  per env.

An anchor (``anchor_weight > 0``: a model of people whose log-probabilities are the likelihood bonus) or any
other agent takes the ``SyncVectorEnv`` path.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np

from narrow_road.experiments.tabulate import Tabulated, is_markov
from narrow_road.grid.rules import AGENT, HUMAN, STAY, TIMEOUT
from narrow_road.rl.grid_env import GridEnvConfigError
from narrow_road.rl.grid_vector import GridVectorBase, MarkovTable, check_num_envs, quiet, reward_column
from narrow_road.rl.human_env import AgentMixture, HumanSideEnv

class IntBlocks:
    """``integers(M, size=1)`` of each row's generator, drawn ahead in blocks of ``K`` (the same numbers, and
    the generator where K calls leave it), for generators that draw nothing else."""

    def __init__(self, gens: list[np.random.Generator], M: int, K: int = 64):
        self.gens, self.M, self.K = list(gens), int(M), int(K)
        self.buf = np.zeros((len(gens), self.K), np.int64)
        self.ptr = np.full(len(gens), self.K, np.int64)

    def follow(self, gens: list[np.random.Generator]) -> None:
        """Rows whose generator was replaced (a seeded reset) start afresh; the others keep their blocks."""
        for i, g in enumerate(gens):
            if g is not self.gens[i]:
                self.gens[i] = g
                self.ptr[i] = self.K

    def take(self, rows: np.ndarray) -> np.ndarray:
        p = self.ptr[rows]
        if p.max(initial=0) >= self.K:
            for i in rows[p >= self.K].tolist():
                self.buf[i] = self.gens[i].integers(self.M, size=self.K)
                self.ptr[i] = 0
            p = self.ptr[rows]
        self.ptr[rows] = p + 1
        return self.buf[rows, p]


class HumanSideVectorEnv(GridVectorBase):
    """``num_envs`` HumanSide-v0 games as arrays (module doc); ``kwargs`` are :class:`HumanSideEnv`'s.  Raises
    :class:`~narrow_road.rl.grid_env.GridEnvConfigError` for agents or an anchor it cannot play from tables
    (:func:`human_side_vector_env` then builds the ``SyncVectorEnv``)."""

    def __init__(self, num_envs: int = 1, **kwargs):
        N = check_num_envs(num_envs)
        kwargs.pop("render_mode", None)
        self.proto = env = HumanSideEnv(**kwargs)     # validates the arguments; spaces, the agents, the anchor
        self._board(N, env.cfg, env.observation_space, env.action_space)
        self.beta, self.agents_spec = env.beta, env.agents_spec
        why = self._plan(env.agent_policy) if env.anchor is None else "an anchor (likelihood bonus)"
        if why:
            raise GridEnvConfigError(f"HumanSide-v0's native vector env cannot play {why}")
        cfg, mv = self.cfg, self._mv
        S = mv.S
        self._reward = self.beta * mv.d_human + (1 - self.beta) * mv.d_agent + 0.0   # the single env's arithmetic
        self._obs_tab = np.stack([self._j_human, self._j_agent, self._j_human_prev1, self._j_agent_prev1],
                                 axis=1).astype(np.int64)
        legal = cfg.legal[HUMAN, self._j_human]                           # (S + 1, 4); the sentinel's unused
        self._mask_tab = legal.astype(np.int8)
        self._h_illegal = np.append(~legal[:S], np.zeros((1, 4), bool), axis=0).ravel()
        self._zeros = np.zeros(N)
        self._which = np.zeros(N, np.int64)
        self.ints = None
        self._lean = self._lean_tables()
        self._alloc()

    def _lean_tables(self) -> dict | None:
        """The tables of :meth:`_step_lean` (None: the general path), on compact states as GridRoad-v0's
        (:meth:`GridVectorBase._compact_states`).  Deterministic agents (one, or the mixture's members) are
        folded into the step tables: key ``((last * M + member) * R + r) * 4 + learner's action``; a stochastic
        agent's move is drawn (one uniform) and the key is ``(last * R + r) * 16 + 4 * agent's + learner's``."""
        mv = self._mv
        if not mv.fused:
            return None
        states, r_of_j = self._compact_states()
        R, S = len(states), mv.S
        if self._mode == "mixture":
            acts = self._mix_action.reshape(self._M, S + 1)
        elif self._atab.deterministic:
            acts = self._atab.action[None, :]
        else:
            acts = None
        if acts is not None:
            M = len(acts)
            L, m, r, ha = (x.ravel() for x in np.meshgrid(np.arange(2), np.arange(M), np.arange(R), np.arange(4),
                                                          indexing="ij"))
            k = L * mv.loff + states[r] * 16 + 4 * acts[m, states[r]] + ha
        else:
            M = 0
            L, r, a2 = (x.ravel() for x in np.meshgrid(np.arange(2), np.arange(R), np.arange(16), indexing="ij"))
            k, ha = L * mv.loff + states[r] * 16 + a2, a2 % 4
        to = r_of_j.take(mv.to.take(k))
        to[to < 0] = R - 1            # from where a game ends (never stepped from: it waits in the sentinel)
        tabs = {"to": to, "code": mv.code.take(k), "reward": self._reward.take(k),
                "illegal": self._h_illegal.take(states[r] * 4 + ha),
                "scores": np.stack([mv.d_agent.take(k), mv.d_human.take(k)], axis=1),
                "fold": M > 0, "stride": 4 if M else 16, "loff": (M * R * 4) if M else R * 16, "R": R,
                "r0": int(r_of_j[mv.j0]), "member": R * 4,
                "obs": self._obs_tab.take(states, axis=0), "mask": self._mask_tab.take(states, axis=0)}
        tabs["reward_col"] = reward_column(tabs["reward"], tabs["scores"])
        if not M:
            tabs["cumT"] = np.ascontiguousarray(self._atab.cum4[states, :3].T)    # (3, R): one gather a step
        return tabs

    def _alloc(self):
        super()._alloc()
        if getattr(self, "_lean", None) is not None:
            self._r = np.full(self.num_envs, self._lean["r0"], np.int64)    # each game's compact state
            self._woff = np.zeros(self.num_envs, np.int64)                   # its agent's block of keys
            self._mask_seen = self._lean["mask"].take(self._r, axis=0)

    def _step_lean(self, actions):
        """:meth:`step` on :meth:`_lean_tables` (GridRoad-v0's lean step, from the other side): gathers in
        ``mode="clip"``, no reductions, both scores one contiguous gather."""
        tb = self._lean
        pend = self._pending
        ha = self._actions(actions, pend)
        r, t = self._r, self.t
        k = r * tb["stride"]
        if tb["fold"]:
            if self._mode == "mixture":
                k += self._woff
        else:                                         # a stochastic agent: one uniform from each game
            u = self.streams.uniform()
            b = np.less(tb["cumT"].take(r, axis=1, mode="clip"), u).view(np.uint8)   # as GridRoad-v0's lean step
            h = b[0] + b[1]
            h += b[2]
            h <<= 2
            k += h
            if pend is not None:
                self.streams.unuse(pend)
        k += ha
        if self._tbound >= self._last_t:             # some game may be at the cap's last step
            last = t >= self._last_t
            if np.count_nonzero(last):
                k += last * tb["loff"]
            else:
                self._tbound = int(t.max())
        jn = tb["to"].take(k, mode="clip")
        sc = tb["scores"].take(k, axis=0, mode="clip")
        rc = tb["reward_col"]
        rew = sc[:, rc].copy() if rc is not None else tb["reward"].take(k, mode="clip")
        sc += self._sc
        oc = tb["code"].take(k, mode="clip")
        illegal = tb["illegal"].take(k, mode="clip")
        t = t + 1
        self._tbound += 1
        if pend is not None:                          # restarted from the sentinel: a new game
            sc.view(np.complex128).reshape(-1)[pend] = 0.0     # both scores of a row as one item: a 1-d store
            t[pend] = 0
            self._reset_rows(pend)
        term = self._terminal.take(oc, mode="clip")
        trunc = oc == TIMEOUT
        obs = tb["obs"].take(jn, axis=0, mode="clip")
        self._mask_seen = mask = tb["mask"].take(jn, axis=0, mode="clip")
        agent_score, human_score = sc[:, 0], sc[:, 1]
        self.t, self._sc, self.outcome = t, sc, oc
        self.agent_score, self.human_score = agent_score, human_score
        done = (term | trunc).nonzero()[0]
        if len(done):
            out = self._outcome_array(done, oc.take(done, mode="clip"))
            jn[done] = tb["R"] - 1
            self._pending = done
        else:
            out = self._outcome_array(None, None)
            self._pending = None
        self._r = jn
        T = self._true
        return obs, rew, term, trunc, {
            "action_mask": mask, "_action_mask": T, "illegal": illegal, "_illegal": T, "outcome": out,
            "_outcome": T, "agent_score": agent_score.copy(), "_agent_score": T,
            "human_score": human_score.copy(), "_human_score": T, "t": t.copy(), "_t": T,
            "anchor_loglik": self._zeros.copy(), "_anchor_loglik": T}

    # --- the agents ---------------------------------------------------------------------------
    def _plan(self, pol) -> str | None:
        """Tabulate the agents (module doc); a reason they cannot be, or None."""
        cfg = self.cfg
        reach = self._reachable()
        probes = [self._observation(AGENT, j, 0) for j in reach[:: max(len(reach) // 16, 1)]]

        def table(p, stochastic_ok: bool):
            if not is_markov(p):
                return None
            if not quiet(lambda g: p.reset(cfg, AGENT, 1, g)):
                return None
            tab = MarkovTable.of(Tabulated(p, cfg, AGENT))
            if not tab.known[reach].all():
                return None
            p.reset(cfg, AGENT, 1, np.random.default_rng(0))
            draws = 0 if tab.deterministic else 1
            if draws and not stochastic_ok:
                return None
            if not all(quiet(lambda g, o=o: p.act(o, g), draws) for o in probes):
                return None
            if tab.deterministic:                   # an illegal move is played as stay (the single env's rule)
                a = tab.action
                ok = cfg.legal[AGENT, self._j_agent, np.maximum(a, 0)]
                tab = MarkovTable(True, np.where(ok, a, STAY), None, tab.known)
            return tab

        if type(pol) is AgentMixture:
            tabs = [table(m, False) for m in pol.members]
            if any(t is None for t in tabs):
                return f"the agent mixture {getattr(pol, 'name', '')!r} (a member that is not a deterministic table)"
            self._mode, self._M = "mixture", len(tabs)
            self._mix_action = np.concatenate([t.action for t in tabs])
            return None
        tab = table(pol, True)
        if tab is None:
            return f"the agent {getattr(pol, 'name', type(pol).__name__)!r} (not a table)"
        self._mode, self._atab = "table", tab
        return None

    def _agent(self, j: np.ndarray, pend: np.ndarray | None) -> np.ndarray:
        if self._mode == "mixture":
            return self._mix_action.take(self._which * (self._mv.S + 1) + j)
        return self._atab.draw(self.streams, None, j, pend)

    # --- state --------------------------------------------------------------------------------
    def _reset_rows(self, rows: np.ndarray) -> None:
        if self._mode == "mixture":                         # AgentMixture.reset: integers(M, size=1)
            w = self.ints.take(rows)
            self._which[rows] = w
            if self._lean is not None:
                self._woff[rows] = w * self._lean["member"]

    def _infos(self, illegal, oc):
        t = self._true
        return {"action_mask": self._mask_tab.take(self._seen, axis=0),
                "_action_mask": t, "illegal": illegal, "_illegal": t,
                "outcome": self._outcomes(oc), "_outcome": t,
                "agent_score": self.agent_score.copy(), "_agent_score": t,
                "human_score": self.human_score.copy(), "_human_score": t, "t": self.t.copy(), "_t": t,
                "anchor_loglik": self._zeros.copy(), "_anchor_loglik": t}

    def action_masks(self) -> np.ndarray:
        """(num_envs, 4) bool: each learner's legal moves now."""
        if self._lean is not None:
            return self._mask_seen.astype(bool)
        return self._mask_tab.take(self._seen, axis=0).astype(bool)

    def _obs(self, j):
        return self._obs_tab.take(j, axis=0)

    # --- gymnasium API ------------------------------------------------------------------------
    def _seed_streams(self, seed) -> None:
        super()._seed_streams(seed)
        if self._mode == "mixture":
            if self.ints is None:
                self.ints = IntBlocks(self.streams.gens, self._M)
            else:
                self.ints.follow(self.streams.gens)

    def step(self, actions):
        if self._lean is not None:
            return self._step_lean(actions)
        pend = self._pending
        ha = self._actions(actions, pend)
        illegal = self._h_illegal.take(self.j * 4 + ha)
        a2 = self._agent(self.j, pend)
        a2 *= 4
        a2 += ha
        k, jn, rew, agent_score, human_score, oc, t = self._advance(a2, pend)
        term = self._terminal.take(oc)
        trunc = oc == TIMEOUT
        self._finish(jn, agent_score, human_score, oc, t, np.flatnonzero(term | trunc))
        return self._obs(jn), rew, term, trunc, self._infos(illegal, oc)


def human_side_vector_env(num_envs: int = 1, **kwargs) -> gym.vector.VectorEnv:
    """HumanSide-v0's vector entry point: :class:`HumanSideVectorEnv` when its agents can be played from
    tables, else ``SyncVectorEnv`` over single :class:`HumanSideEnv` (module doc)."""
    N = check_num_envs(num_envs)
    try:
        return HumanSideVectorEnv(N, **kwargs)
    except GridEnvConfigError as e:
        if "native vector env cannot play" not in str(e):
            raise
    kwargs.pop("render_mode", None)
    return gym.vector.SyncVectorEnv([lambda: HumanSideEnv(**kwargs) for _ in range(N)])


__all__ = ["HumanSideVectorEnv", "human_side_vector_env", "IntBlocks"]
