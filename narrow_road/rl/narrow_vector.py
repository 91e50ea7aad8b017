"""Native vector envs of the continuous road on :class:`~narrow_road.scenario.batched.sim.BatchedScene`.

* :class:`NarrowRoadVectorEnv` - ``narrow_road/NarrowRoad-v0`` (and its preset ids) as a gymnasium
  ``VectorEnv``: ``gymnasium.make_vec("narrow_road/NarrowRoad-v0", num_envs=N,
  vectorization_mode="vector_entry_point", config={...})``.  The config is the single env's (it is parsed
  and checked by a :class:`~narrow_road.scenario.env.NarrowRoadEnv`, so the spaces and errors are its own);
  seeds ``seed + i``; autoreset on the next step (gymnasium's default) or in the same step
  (``autoreset_mode="same-step"``: ``info["final_obs"]`` / ``info["final_info"]``, what SB3 wants).
* :class:`PilotDecisionVectorEnv` - :class:`narrow_road.rl.narrow_env.PilotDecisionEnv` (the ego at the
  grid pilot's decision epochs, what ``ppo-narrowroad`` was trained on) for N envs: between two decisions
  of an env the scene is stepped with the pilot's held or automatic manoeuvre, env by env as the single
  env does, all envs at once.

Both give the single envs' observations, rewards and episode ends from the same seeds
(``tests/test_scenario_batched_vector.py``).  :func:`narrow_road.rl.vec.sb3_vec_env` wraps either for
stable-baselines3.

``engine``: ``"batched"`` (the numpy scene), ``"fast"`` (a loop over scalar fast-path envs,
:class:`~narrow_road.scenario.fast.FastRoadEnv` / ``PilotDecisionEnv(engine="fast")``: the same episodes) or
``"auto"`` (the default: fast up to :data:`FAST_MAX_ENVS` envs for NarrowRoad-v0 and
:func:`decision_fast_max_envs` for the decision env, where the numpy scene's fixed cost per step is not yet
shared by enough envs, batched above).

Placement: these are RL environments (gymnasium vector envs over the decision env and GridRoad-v0's
validators), so they live in :mod:`narrow_road.rl`; the simulation kernel they wrap stays a floor below in
:mod:`narrow_road.scenario.batched` (:mod:`~narrow_road.scenario.batched.sim`,
:func:`~narrow_road.scenario.batched.config.scene_from_config`), where ``drive`` / ``fidelity`` use it
without any RL.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector.utils import batch_space

from narrow_road.grid.rules import AGENT, HUMAN, N_ACTIONS, STAY
from narrow_road.rl.grid_env import GridEnvConfigError, check_beta
from narrow_road.rl.narrow_env import PilotDecisionEnv
from narrow_road.scenario import DEFAULT_DRIVER
from narrow_road.scenario.batched.config import scene_from_config
from narrow_road.scenario.batched.sim import FIRST_NAMES, OUT_COLLISION, OUT_PASSED, OUTCOME_CODES, BatchPilot
from narrow_road.scenario.drivers import DriverError
from narrow_road.scenario.fast import FastRoadEnv
from narrow_road.scenario.road import ScenarioConfigError

_OUTCOMES = np.array(OUTCOME_CODES, dtype=object)
_FIRST = np.array(FIRST_NAMES, dtype=object)

# up to this many envs NarrowRoad-v0's vector env loops over scalar fast-path envs ("auto"); measured per
# CPU-second on 2026-12-17 (load 6-9, mostly advancing): the batched scene at 0.16x the fast loop's rate at 4
# envs, 0.41x at 16, 0.86-0.88x at 64 (drivers mixed and grid:study)
FAST_MAX_ENVS = 96
# the decision env steps each env until its own next decision, so the batched scene runs part-full steps and
# the crossover is further out: batched / fast per CPU-second 0.18x at 16 envs, 0.64x at 96, 0.78x at 128,
# 1.02x at 192 and 1.47x at 512 with the scripted driver mixed; 0.41x at 96, 0.54x at 256, 0.88x at 512 and
# 1.14x at 1,024 with a grid driver (grid:study) - same day, load 6-9
DECISION_FAST_MAX_ENVS = {"scripted": 192, "grid": 768}
ENGINES = ("auto", "fast", "batched")


def decision_fast_max_envs(driver: str) -> int:
    """Up to how many envs the decision env's ``engine="auto"`` takes the fast path for ``driver``."""
    return DECISION_FAST_MAX_ENVS["grid" if str(driver).startswith("grid:") else "scripted"]


def _engine(engine, n: int, fast_max: int = FAST_MAX_ENVS) -> str:
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if engine == "auto":
        return "fast" if n <= fast_max else "batched"
    return engine


class _Loop:
    """The vector-env core of a list of single envs (the fast path): reset and step them one after the
    other, stack observations and info values, autoreset as the vector env says."""

    def __init__(self, envs: list, info_keys: tuple, fill: dict | None = None):
        self.envs, self.keys, self.fill = envs, info_keys, fill or {}
        self.n = len(envs)
        self.obs: list = [None] * self.n
        self.infos: list = [None] * self.n

    def reset(self, seeds: list) -> None:
        for i, e in enumerate(self.envs):
            self.obs[i], self.infos[i] = e.reset(seed=seeds[i])

    def stacked_obs(self, dict_obs: bool = False):
        if dict_obs:
            return {k: np.stack([o[k] for o in self.obs]) for k in self.obs[0]}
        return np.stack(self.obs)

    def info(self) -> dict:
        infos, fill = self.infos, self.fill
        out = {}
        for k in self.keys:
            vals = [inf[k] for inf in infos]
            if k in fill:
                vals = [fill[k] if v is None else v for v in vals]
            if k in ("outcome", "first"):
                out[k] = np.array(vals, dtype=object)
            elif k.endswith("mask"):
                out[k] = np.stack(vals)
            else:
                out[k] = np.array(vals)
        true = np.ones(self.n, bool)
        out.update({"_" + k: true for k in self.keys})
        return out

    def step(self, actions, skip: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step every env not in ``skip`` (those are reset instead: next-step autoreset)."""
        rew = np.zeros(self.n)
        term = np.zeros(self.n, bool)
        trunc = np.zeros(self.n, bool)
        for i, e in enumerate(self.envs):
            if skip[i]:
                self.obs[i], self.infos[i] = e.reset()
                continue
            self.obs[i], rew[i], term[i], trunc[i], self.infos[i] = e.step(actions[i])
        return rew, term, trunc

    def reset_some(self, idx) -> None:
        for i in idx:
            self.obs[i], self.infos[i] = self.envs[i].reset()

    def vector_step(self, actions, autoreset, pending: np.ndarray, reset_info_keys=(), dict_obs: bool = False):
        """A vector env's ``step`` with its autoreset mode: (obs, rewards, terminated, truncated, info,
        pending) - ``pending`` (next-step mode) the envs to reset on the next call.  Same-step mode: finished
        envs are reset now, ``info["final_obs"]`` / ``info["final_info"]`` hold their last step, and the
        info keys ``reset_info_keys`` are the new episodes' (as the batched vector envs do)."""
        if autoreset == gym.vector.AutoresetMode.NEXT_STEP:
            rew, term, trunc = self.step(actions, pending)
            return self.stacked_obs(dict_obs), rew, term, trunc, self.info(), term | trunc
        rew, term, trunc = self.step(actions, np.zeros(self.n, bool))
        info = self.info()
        done = term | trunc
        if done.any():
            final_obs = self.stacked_obs(dict_obs)
            self.reset_some(np.flatnonzero(done).tolist())
            info["final_obs"] = final_obs
            info["final_info"] = {k: v.copy() for k, v in info.items() if not k.startswith("_")}
            info["_final_obs"] = info["_final_info"] = done
            if reset_info_keys:
                fresh = self.info()
                for k in reset_info_keys:
                    info[k] = fresh[k]
        return self.stacked_obs(dict_obs), rew, term, trunc, info, pending


def _check_num_envs(num_envs) -> int:
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
    return int(num_envs)


def _seeds(seed, n: int) -> list:
    if seed is None:
        return [None] * n
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return [int(seed) + i for i in range(n)]
    seeds = list(seed)
    if len(seeds) != n:
        raise ValueError(f"seed list of length {len(seeds)} for num_envs={n}")
    return seeds


def _autoreset_mode(mode):
    m = getattr(mode, "value", mode)
    if m in ("next-step", "NextStep", "next_step"):
        return gym.vector.AutoresetMode.NEXT_STEP
    if m in ("same-step", "SameStep", "same_step"):
        return gym.vector.AutoresetMode.SAME_STEP
    raise ValueError(f"autoreset_mode must be 'next-step' or 'same-step', got {mode!r}")


class NarrowRoadVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` NarrowRoad-v0 episodes as one batched scene (see the module doc)."""

    RESET_INFO_KEYS = ()         # same-step autoreset: the info stays the finished episode's (as the batch)

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP, "render_modes": []}

    INFO_KEYS = ("agent_score", "human_score", "outcome", "first", "time", "action_mask", "executed_action",
                 "action_unavailable", "crashed", "min_gap")

    def __init__(self, num_envs: int = 1, config: dict | None = None, render_mode: str | None = None,
                 autoreset_mode="next-step", preset: str | None = None, engine: str = "auto"):
        if render_mode is not None:
            raise ValueError("NarrowRoadVectorEnv does not render; use the single env "
                             "(gymnasium.make_vec(..., vectorization_mode='sync')) to render")
        if preset is not None:   # a preset id's registration: the user's config keys win over it
            config = {"preset": preset, **(config if isinstance(config, dict) else {})} \
                if config is None or isinstance(config, dict) else config
        self.num_envs = _check_num_envs(num_envs)
        self.engine = _engine(engine, self.num_envs)
        self.scene, self.ref = scene_from_config(self.num_envs if self.engine == "batched" else 1, config)
        self.loop = None
        if self.engine == "fast":
            self.loop = _Loop([FastRoadEnv(reference=self.ref) for _ in range(self.num_envs)], self.INFO_KEYS,
                              {"executed_action": 1})
        self.autoreset = _autoreset_mode(autoreset_mode)
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset}
        self.single_observation_space = self.ref.observation_space
        self.single_action_space = self.ref.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._obs_kind = self.ref._obs_kind
        self._pending = np.zeros(self.num_envs, bool)
        self._started = False

    # -- helpers -----------------------------------------------------------------------------------
    def _obs(self):
        if self.loop is not None:
            return self.loop.stacked_obs(self._obs_kind == "dict")
        return self.scene.flat_obs() if self._obs_kind == "flat" else self.scene.dict_obs()

    def _info(self) -> dict:
        if self.loop is not None:
            return self.loop.info()
        sc = self.scene
        true = np.ones(self.num_envs, bool)
        out = {"agent_score": sc.scores[:, AGENT].copy(), "human_score": sc.scores[:, HUMAN].copy(),
               "outcome": _OUTCOMES[sc.outcome], "first": _FIRST[sc.first], "time": sc.time.copy(),
               "action_mask": sc.action_masks().astype(np.int8), "executed_action": sc.exec_ego.copy(),
               "action_unavailable": sc.unav_ego.copy(), "crashed": sc.crashed.copy(),
               "min_gap": sc.min_gap.copy()}
        for k in list(out):
            out["_" + k] = true
        return out

    def _check_actions(self, actions) -> np.ndarray:
        a = np.asarray(actions)
        if self.scene.action_kind == "manoeuvre":
            if a.shape != (self.num_envs,) or a.dtype.kind not in "iu" or ((a < 0) | (a >= N_ACTIONS)).any():
                raise ValueError(f"NarrowRoad-v0 vector actions must be {self.num_envs} integers in 0..3 "
                                 f"(advance, stay, pull over, return), got {actions!r}")
            return a.astype(np.int64)
        a = np.asarray(a, dtype=float)
        if a.shape != (self.num_envs, 2) or not np.isfinite(a).all():
            raise ValueError(f"NarrowRoad-v0 continuous vector actions must be finite, shape ({self.num_envs}, 2), "
                             f"got shape {a.shape}")
        return a

    # -- gym API -----------------------------------------------------------------------------------
    def action_masks(self) -> np.ndarray:
        """(num_envs, 4) bool: the ego's available manoeuvres in each env (MaskablePPO reads this)."""
        if self.loop is not None:
            return np.stack([e.action_masks() for e in self.loop.envs])
        return self.scene.action_masks()

    def reset(self, *, seed=None, options=None):
        seeds = _seeds(seed, self.num_envs)
        if self.loop is not None:
            self.loop.reset(seeds)
        else:
            self.scene.reset_envs(np.arange(self.num_envs), seeds)
        self._pending[:] = False
        self._started = True
        return self._obs(), self._info()

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = self._check_actions(actions)
        if self.loop is not None:
            return self._step_loop(a.tolist() if self.scene.action_kind == "manoeuvre" else a)
        sc = self.scene
        if self.autoreset == gym.vector.AutoresetMode.NEXT_STEP:
            again = self._pending.copy()
            if again.any():
                sc.reset_envs(np.flatnonzero(again))
            rew = sc.step(a, mask=~again)
            term, trunc = sc.last_term.copy(), sc.last_trunc.copy()
            self._pending = term | trunc
            return self._obs(), rew, term, trunc, self._info()
        rew = sc.step(a)
        term, trunc = sc.last_term.copy(), sc.last_trunc.copy()
        info = self._info()
        done = term | trunc
        if done.any():
            final_obs = self._obs()
            idx = np.flatnonzero(done)
            sc.reset_envs(idx)
            info["final_obs"] = final_obs
            info["final_info"] = {k: v.copy() for k, v in info.items() if not k.startswith("_")}
            info["_final_obs"] = info["_final_info"] = done
        return self._obs(), rew, term, trunc, info

    def _step_loop(self, a):
        obs, rew, term, trunc, info, self._pending = self.loop.vector_step(
            a, self.autoreset, self._pending, self.RESET_INFO_KEYS, self._obs_kind == "dict")
        return obs, rew, term, trunc, info

    def close(self, **kwargs):
        self.ref.close()


class PilotDecisionVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` :class:`~narrow_road.rl.narrow_env.PilotDecisionEnv` on one batched scene."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP, "render_modes": []}

    INFO_KEYS = PilotDecisionEnv.INFO_KEYS
    RESET_INFO_KEYS = ("action_mask", "_action_mask")   # same-step autoreset: the new episode's mask

    def __init__(self, num_envs: int = 1, preset: str = "passing-place", driver: str = DEFAULT_DRIVER,
                 driver_params: dict | None = None, beta: float = 1.0, scenario: dict | None = None,
                 autoreset_mode="next-step", render_mode: str | None = None, engine: str = "auto"):
        if render_mode is not None:
            raise ValueError("PilotDecisionVectorEnv does not render")
        self.num_envs = _check_num_envs(num_envs)
        self.beta = check_beta(beta)
        self.engine = _engine(engine, self.num_envs, decision_fast_max_envs(driver))
        config = {"preset": preset, "driver": driver, "driver_params": driver_params or {}, "scenario": scenario or {}}
        try:
            self.scene, self.ref = scene_from_config(self.num_envs if self.engine == "batched" else 1, config)
        except (ScenarioConfigError, DriverError) as e:
            raise GridEnvConfigError(f"NarrowRoad-v0 config: {e}") from e
        # the fast path: one scalar decision env per env, stepped one after the other; the vector env
        # reads their observation, mask and info values into its own arrays (no per-env info dicts)
        self.singles = None
        if self.engine == "fast":
            self.singles = [PilotDecisionEnv(preset, driver, driver_params, self.beta, scenario, engine="fast")
                            for _ in range(self.num_envs)]
        self.autoreset = _autoreset_mode(autoreset_mode)
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset}
        self.grid = self.scene.grid
        self.pilot = BatchPilot(self.scene, AGENT, None)
        c = self.grid.n_cells
        self.single_action_space = spaces.Discrete(N_ACTIONS)
        self.single_observation_space = spaces.MultiDiscrete([c, c, c + 1, c + 1])
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        N = self.num_envs
        self._outer: list = [None] * N          # each env's own np_random (PilotDecisionEnv's)
        self._obs = np.zeros((N, 4), np.int64)
        self._legal = np.ones((N, N_ACTIONS), bool)
        self._score = np.zeros(N)
        self.decisions = np.zeros(N, np.int64)
        self._pending = np.zeros(N, bool)
        self._illegal = np.zeros(N, bool)
        self._started = False

    # -- helpers -----------------------------------------------------------------------------------
    def _weighted(self) -> np.ndarray:
        sc = self.scene.scores
        return self.beta * sc[:, AGENT] + (1 - self.beta) * sc[:, HUMAN]

    def _env_step(self, actions: np.ndarray, mask: np.ndarray) -> np.ndarray:
        sc = self.scene
        before = self._score.copy()
        sc.step(actions, mask=mask)
        w = self._weighted()
        self._score = np.where(mask, w, self._score)
        ended = mask & sc.done
        if ended.any():
            idx = np.flatnonzero(ended)
            cur, prev = sc._state(sc.hist)
            self._obs[idx] = np.stack([cur[idx, AGENT], cur[idx, HUMAN], prev[idx, AGENT] + 1,
                                       prev[idx, HUMAN] + 1], axis=1)
            self._legal[idx] = self.grid.legal[AGENT, cur[idx, AGENT]]
        return np.where(mask, self._score - before, 0.0)

    def _advance(self, mask: np.ndarray) -> np.ndarray:
        """Step the envs in ``mask`` with held / automatic manoeuvres until each asks for a decision or
        ends; returns each env's summed reward."""
        sc = self.scene
        total = np.zeros(self.num_envs)
        active = mask & ~sc.done
        while active.any():
            act, epoch, key = self.pilot.pending(active)
            if epoch.any():
                self.pilot.commit(epoch, key, np.full(int(epoch.sum()), STAY))
                idx = np.flatnonzero(epoch)
                me, other, me_p, other_p, _ = sc.grid_obs(AGENT, idx)
                self._obs[idx] = np.stack([me, other, me_p + 1, other_p + 1], axis=1)
                self._legal[idx] = self.grid.legal[AGENT, me]
            go = active & ~epoch
            if not go.any():
                break
            total += self._env_step(np.where(go, act, STAY), go)
            active = go & ~sc.done
        return total

    def _start(self, idx: np.ndarray, seeds: list) -> None:
        from gymnasium.utils import seeding  # gymnasium is heavy to import: loaded only when used
        sc = self.scene
        inner = []
        for i, s in zip(idx.tolist(), seeds):
            if s is not None or self._outer[i] is None:
                self._outer[i], _ = seeding.np_random(s)
            inner.append(int(s) if s is not None else int(self._outer[i].integers(2 ** 31)))
        sc.reset_envs(idx, inner)
        self.pilot.reset_envs(idx, None)
        m = np.zeros(self.num_envs, bool)
        m[idx] = True
        self._score = np.where(m, self._weighted(), self._score)
        self.decisions[idx] = 0
        self._illegal[idx] = False
        self._advance(m)

    def _info(self) -> dict:
        sc = self.scene
        true = np.ones(self.num_envs, bool)
        out = {"action_mask": self._legal.astype(np.int8), "illegal": self._illegal.copy(),
               "controller_mask": sc.action_masks().astype(np.int8), "action_unavailable": sc.unav_ego.copy(),
               "outcome": _OUTCOMES[sc.outcome], "agent_score": sc.scores[:, AGENT].copy(),
               "human_score": sc.scores[:, HUMAN].copy(), "time": sc.time.copy(), "first": _FIRST[sc.first],
               "decisions": self.decisions.copy()}
        for k in list(out):
            out["_" + k] = true
        return out

    # -- gym API -----------------------------------------------------------------------------------
    def action_masks(self) -> np.ndarray:
        return self._legal.copy()

    def reset(self, *, seed=None, options=None):
        seeds = _seeds(seed, self.num_envs)
        self._pending[:] = False
        self._started = True
        if self.singles is not None:
            for e, s in zip(self.singles, seeds):
                e._begin(s)
            self._gather()
            return self._obs.copy(), self._singles_info()
        self._start(np.arange(self.num_envs), seeds)
        return self._obs.copy(), self._info()

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions)
        if a.shape != (self.num_envs,) or a.dtype.kind not in "iu" or ((a < 0) | (a >= N_ACTIONS)).any():
            raise ValueError(f"actions must be {self.num_envs} integers in 0..3 (advance, stay, pull over, "
                             f"return), got {actions!r}")
        a = a.astype(np.int64)
        if self.singles is not None:
            return self._step_singles(a.tolist())
        sc = self.scene
        nxt = self.autoreset == gym.vector.AutoresetMode.NEXT_STEP
        again = self._pending.copy() if nxt else np.zeros(self.num_envs, bool)
        go = ~again
        illegal = go & ~self._legal[np.arange(self.num_envs), a]
        a = np.where(illegal, STAY, a)
        self.pilot.action[go] = a[go]                    # the pilot holds the learner's manoeuvre
        self.decisions[go] += 1
        self._illegal = illegal
        r = self._env_step(a, go)
        more = go & ~sc.done
        if more.any():
            r = np.where(more, r + self._advance(more), r)
        ended = go & sc.done
        term = ended & ((sc.outcome == OUT_PASSED) | (sc.outcome == OUT_COLLISION))
        trunc = ended & ~term
        if again.any():
            self._start(np.flatnonzero(again), [None] * int(again.sum()))
        info = self._info()
        done = term | trunc
        if nxt:
            self._pending = done
        elif done.any():
            self._keep_finals(info, done)
            self._start(np.flatnonzero(done), [None] * int(done.sum()))
            info.update({k: v for k, v in self._info().items() if k in ("action_mask", "_action_mask")})
        return self._obs.copy(), r.astype(np.float64), term, trunc, info

    def close(self, **kwargs):
        self.ref.close()
        for e in self.singles or ():
            e.close()

    def _keep_finals(self, info: dict, done: np.ndarray) -> None:
        """Same-step autoreset: the ended episodes' last observation and info, before they restart."""
        info["final_obs"] = self._obs.copy()
        info["final_info"] = {k: v.copy() for k, v in info.items() if not k.startswith("_")}
        info["_final_obs"] = info["_final_info"] = done

    # -- the fast path (engine "fast") -------------------------------------------------------------
    def _gather(self, idx=None) -> None:
        """Copy the single envs' (all, or those in ``idx``) observations and legal masks into the arrays."""
        envs = self.singles
        for i in range(self.num_envs) if idx is None else idx:
            self._obs[i] = envs[i]._obs
            self._legal[i] = envs[i]._legal

    def _singles_info(self) -> dict:
        """The vector info of the single envs: their :meth:`PilotDecisionEnv._info_values` as columns."""
        cols = list(zip(*[e._info_values() for e in self.singles]))
        out = {}
        for k, col in zip(self.INFO_KEYS, cols):
            if k == "action_mask":
                out[k] = self._legal.astype(np.int8)
            elif k in ("outcome", "first"):
                out[k] = np.array(col, dtype=object)
            else:
                out[k] = np.array(col)
        true = np.ones(self.num_envs, bool)
        out.update({"_" + k: true for k in self.INFO_KEYS})
        return out

    def _step_singles(self, actions: list):
        n, envs = self.num_envs, self.singles
        nxt = self.autoreset == gym.vector.AutoresetMode.NEXT_STEP
        again = self._pending.tolist() if nxt else [False] * n
        rew, term, trunc = [0.0] * n, [False] * n, [False] * n
        for i, e in enumerate(envs):
            if again[i]:
                e._begin(None)                           # next-step autoreset: this step resets it
            else:
                rew[i], term[i], trunc[i] = e._act(actions[i])
        self._gather()
        info = self._singles_info()
        term, trunc = np.array(term), np.array(trunc)
        done = term | trunc
        if nxt:
            self._pending = done
        elif done.any():
            self._keep_finals(info, done)
            idx = np.flatnonzero(done).tolist()
            for i in idx:
                envs[i]._begin(None)
            self._gather(idx)
            info["action_mask"] = self._legal.astype(np.int8)   # the new episodes' (RESET_INFO_KEYS)
        return self._obs.copy(), np.array(rew), term, trunc, info


__all__ = ["NarrowRoadVectorEnv", "PilotDecisionVectorEnv", "FAST_MAX_ENVS", "DECISION_FAST_MAX_ENVS",
           "decision_fast_max_envs", "ENGINES"]
