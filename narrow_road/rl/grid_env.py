"""The grid game as a single-agent gymnasium environment (``narrow_road/GridRoad-v0``): the agent's side.

The human is a batched :class:`narrow_road.policy.Policy` (a population draws a participant at every
reset); the rules are :mod:`narrow_road.grid.rules`.  For speed, the env tabulates one call of
:func:`narrow_road.grid.rules.advance` over every (cell, cell, parked, action, action, last step)
combination at construction and then steps by table lookup, so a step costs a few list reads plus
the human's decision; ``tests/test_rl_grid_env.py`` checks the table against ``advance`` itself.

A human declared Markov (tables, Laplace models, position rules, solved policies; see
:mod:`narrow_road.experiments.tabulate`) is played from the engine's :class:`~narrow_road.experiments.
tabulate.Tabulated` table as plain Python lists: one index and, when it is stochastic, one uniform
draw from the env's generator with ``sample_legal``'s cumulative sums - the same actions from the same
draws as the policy's own ``act`` (``tests/test_rl_grid_speed.py``).  A human with an ``act_index(j, t,
rng)`` method (populations: their batch-1 fast path, :mod:`narrow_road.humans.populations`) is
asked with the velocity state index; other humans through their batched ``act`` each step.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from narrow_road.grid import rules
from narrow_road.grid.rules import AGENT, HUMAN, N_ACTIONS, NONE, STAY, GridConfig
from narrow_road.experiments.tabulate import Tabulated, is_markov
from narrow_road.grid.states import n_states, state_index
from narrow_road.humans.players import UniformRandomHuman
from narrow_road.policy import Observation, Policy, as_action, sample_legal
from narrow_road.registry import SpecError, human_names, make_humans

DEFAULT_HUMANS = "study"     # the validated model of the study's people (narrow_road/humans/study.json)
OBS_TYPES = ("cells", "index")
# GridRoadEnv's config keys (``config=`` / ``configure``) and defaults; the same names as its kwargs
GRID_CONFIG_DEFAULTS = {"n": 6, "bays": None, "max_steps": 50, "humans": None, "beta": 1.0, "obs_type": "cells"}


class GridEnvConfigError(ValueError):
    """A bad GridRoadEnv configuration; the message names the field and the valid values."""


def check_beta(beta) -> float:
    try:
        b = float(beta)
    except (TypeError, ValueError):
        raise GridEnvConfigError(f"beta must be a number in [0, 1], got {beta!r}") from None
    if not 0.0 <= b <= 1.0 or not np.isfinite(b):
        raise GridEnvConfigError(
            f"beta must be in [0, 1] (1 = selfish, 0.5 = social, 0 = the human's score only), got {beta!r}")
    return b


def resolve_humans(humans, cfg: GridConfig) -> tuple[Policy, str]:
    """A humans SPEC (or a Policy, or None for the default) -> (Policy, description)."""
    if isinstance(humans, Policy):
        return humans, getattr(humans, "name", type(humans).__name__)
    if humans is None:
        if DEFAULT_HUMANS in human_names():
            return make_humans(DEFAULT_HUMANS, cfg), DEFAULT_HUMANS
        return UniformRandomHuman(), UniformRandomHuman.name
    if not isinstance(humans, str):
        raise GridEnvConfigError(f"humans must be a humans SPEC string or a Policy, got {type(humans).__name__}")
    if humans in ("uniform-random(local)", "local-uniform"):
        return UniformRandomHuman(), UniformRandomHuman.name
    try:
        return make_humans(humans, cfg), humans
    except SpecError:
        raise
    except Exception as e:  # a provider failed to build it: say which SPEC
        raise GridEnvConfigError(f"humans SPEC {humans!r} could not be built: {e}") from e


def merge_config(env_name: str, kwargs: dict, config: dict | None) -> dict:
    """``kwargs`` (an env's keyword arguments) updated by ``config`` (the same keys as a dict, the way
    NarrowRoad-v0 is configured); unknown keys raise naming the valid ones."""
    if config is None:
        return dict(kwargs)
    if not isinstance(config, dict):
        raise GridEnvConfigError(f"{env_name} config must be a dict, got {type(config).__name__}")
    unknown = sorted((k for k in config if k not in kwargs), key=str)
    if unknown:
        raise GridEnvConfigError(f"{env_name} config has unknown key(s) {unknown}; valid: {', '.join(kwargs)}")
    return {**kwargs, **config}


def drawn_participant(policy: Policy, spec: str) -> dict:
    """The human drawn for the current game (batch 1) as a dict: ``{"type", ...parameters}`` when the
    policy says (populations: ``participant_types()``, with the mixture ``component``), else
    ``{"type": spec}`` (a fixed human)."""
    cur = getattr(policy, "current_participant", None)     # populations: without leaving their fast path
    if callable(cur):
        try:
            return dict(cur())
        except Exception:  # noqa: BLE001 - optional metadata never breaks an episode
            pass
    f = getattr(policy, "participant_types", None)
    if callable(f):
        try:
            v = f()
            first = v[0] if len(v) else None
        except Exception:  # noqa: BLE001 - optional metadata never breaks an episode
            first = None
        if isinstance(first, dict):
            return dict(first)
        if first is not None:
            return {"type": str(first)}
    return {"type": spec}


@dataclass(frozen=True)
class HumanTable:
    """A Markov human's choices as lists over the dense velocity-state index (see module doc).

    ``action[j]`` (deterministic; -1 = not tabulated) or ``c0..c3[j]`` cumulative probabilities
    (2.0 = not tabulated) and ``last[j]`` the last legal action."""

    deterministic: bool
    action: list | None
    c0: list | None
    c1: list | None
    c2: list | None
    c3: list | None
    last: list | None
    known: list


def human_table(policy: Policy, cfg: GridConfig) -> HumanTable | None:
    """The :class:`HumanTable` of ``policy`` on the human side if it is declared Markov, else None."""
    if not is_markov(policy):
        return None
    tab = Tabulated(policy, cfg, HUMAN)
    if tab.deterministic:
        return HumanTable(True, tab.action.tolist(), None, None, None, None, None, tab.known.tolist())
    c = tab.cum
    return HumanTable(False, None, c[0].tolist(), c[1].tolist(), c[2].tolist(), c[3].tolist(),
                      tab.last_legal.tolist(), tab.known.tolist())


@dataclass(frozen=True)
class StepTable:
    """Tabulated :func:`rules.advance` for one config.  Index ``key(a, h, home, aa, ha, last)``."""

    a_to: list
    h_to: list
    d_agent: list
    d_human: list
    outcome: list
    home: list
    illegal: list
    n_cells: int

    def key(self, a, h, home, aa, ha, last):
        c = self.n_cells
        return (((((a * c + h) * 2 + home) * N_ACTIONS + aa) * N_ACTIONS + ha) * 2 + last)


@lru_cache(maxsize=32)
def step_table(cfg: GridConfig) -> StepTable:
    c = cfg.n_cells
    grid = np.indices((c, c, 2, N_ACTIONS, N_ACTIONS, 2)).reshape(6, -1)
    a, h, home, aa, ha, last = grid
    B = a.size
    s = rules.initial_state(cfg, B)
    s.agent, s.human = a.copy(), h.copy()
    s.agent_home = home.astype(bool)
    s.t = np.where(last == 1, cfg.max_steps - 1, 0).astype(np.int64)
    # cells that do not exist never occur; park them on an existing cell so advance is happy
    exists = cfg.exists
    s.agent = np.where(exists[s.agent], s.agent, 0)
    s.human = np.where(exists[s.human], s.human, 0)
    out = rules.advance(cfg, s, aa, ha, illegal="stay")
    illegal_agent = ~cfg.legal[AGENT, s.agent, aa] & ~s.agent_home
    return StepTable(
        a_to=out.agent.tolist(), h_to=out.human.tolist(),
        d_agent=(out.agent_score - s.agent_score).tolist(),
        d_human=(out.human_score - s.human_score).tolist(),
        outcome=out.outcome.tolist(), home=out.agent_home.tolist(),
        illegal=illegal_agent.tolist(), n_cells=c)


class GridRoadEnv(gym.Env):
    """The single track road grid game from the agent's (blue's) side.

    ## Description
    A 2 x n grid: the road (row ``a``, cells 0..n-1) and pull-over cells (row ``b``, cells n..2n-1,
    only in bay columns).  The agent starts at ``a<n>`` and drives left to ``a1``; the human starts at
    ``a1`` and drives right to ``a<n>``.  Both move at once; ending in one cell or swapping head-on on
    the road is a collision.  A human is drawn from the ``humans`` population at every reset.
    Rules and scores: :mod:`narrow_road.grid.rules` (the study's web game).

    ## Action Space
    ``Discrete(4)``, side-relative: 0 advance (left), 1 stay, 2 down (into a bay), 3 up (back to the road).
    An action illegal in the current cell is executed as stay and flagged ``info["illegal"] = True``;
    ``info["action_mask"]`` and :meth:`action_masks` give the legal actions (MaskablePPO uses them).

    ## Observation Space
    ``obs_type="cells"`` (default): ``MultiDiscrete([2n, 2n, 2n+1, 2n+1])`` =
    (agent cell, human cell, agent previous cell + 1, human previous cell + 1); a previous cell of 0
    means "no previous cell" (before the first move).  ``obs_type="index"``: ``Discrete(N)``, the dense
    velocity-state index of :func:`narrow_road.grid.states.state_index` (for tabular methods).

    ## Rewards
    The per-step change of ``beta * agent_score + (1 - beta) * human_score`` in the game's units
    (step -1, arrival +30, collision -100 each).  ``beta=1`` (default) is the agent's own score.
    The episode return equals the weighted final game score.

    ## Episode End
    Terminated on a collision, or when the game is over: the human has arrived, or the agent has arrived
    (the agent is then parked and the rest of the human's drive is played out within that step, so its
    reward includes the human's remaining score when ``beta < 1``).  Truncated at ``max_steps`` (timeout).

    ## Info
    ``action_mask`` (4,) int8, ``illegal`` (the action just taken was illegal), ``outcome``
    (running | arrived | collision | timeout), ``agent_score``, ``human_score``, ``t``, ``humans`` (the
    SPEC) and ``participant``: the human drawn at this reset - ``{"type": ..., parameters}`` for a
    population (e.g. ``{"component": 1, "type": "pusher", "patience": 2.39, "eps": 0.12}``), else
    ``{"type": SPEC}`` - so results can be split by human type.

    ## Arguments
    ``n=6, bays=None`` (study columns with a bay, None = all), ``max_steps=50``, ``humans=None`` (a humans
    SPEC such as ``"mixed"`` or ``"model:PATH"``, or a Policy; None = ``"study"`` when registered, else a
    local uniform-random human), ``beta=1.0``, ``obs_type="cells"``, ``cfg`` (a GridConfig overriding n,
    bays and max_steps), ``render_mode`` None | ``"ansi"`` | ``"rgb_array"``.  The same keys (but ``cfg``)
    as a dict: ``config={"humans": "cautious", "beta": 0.5}`` (over the kwargs), or later
    ``env.unwrapped.configure({...})`` (then ``reset()``), as ``NarrowRoad-v0`` is configured.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(self, n: int = 6, bays=None, max_steps: int = 50, humans=None, beta: float = 1.0,
                 obs_type: str = "cells", cfg: GridConfig | None = None, render_mode: str | None = None,
                 config: dict | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise GridEnvConfigError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.config = self.default_config()
        self.config.update(n=n, bays=bays, max_steps=max_steps, humans=humans, beta=beta, obs_type=obs_type)
        self._cfg_given = cfg
        self.configure(config)

    @classmethod
    def default_config(cls) -> dict:
        """The keys ``config=`` / :meth:`configure` accept, with their defaults."""
        return dict(GRID_CONFIG_DEFAULTS)

    def configure(self, config: dict | None = None) -> None:
        """Update the env's config (keys of :meth:`default_config`; unknown keys raise naming the valid
        ones) and rebuild it; the game restarts, so call ``reset()`` before stepping again.  ``n``,
        ``bays`` or ``max_steps`` given here replace a ``cfg=`` passed at construction."""
        if config:
            if not isinstance(config, dict):
                raise GridEnvConfigError(f"GridRoadEnv config must be a dict, got {type(config).__name__}")
            unknown = sorted((k for k in config if k not in GRID_CONFIG_DEFAULTS), key=str)
            if unknown:
                raise GridEnvConfigError(f"GridRoadEnv config has unknown key(s) {unknown}; valid: "
                                         f"{', '.join(GRID_CONFIG_DEFAULTS)}")
            if {"n", "bays", "max_steps"} & set(config):
                self._cfg_given = None
            self.config.update(config)
        self._build()

    def _build(self) -> None:
        c_ = self.config
        bays, obs_type = c_["bays"], c_["obs_type"]
        self.cfg = self._cfg_given if self._cfg_given is not None else GridConfig(
            n=c_["n"], bays=tuple(bays) if bays is not None else None, max_steps=c_["max_steps"])
        self.beta = check_beta(c_["beta"])
        if obs_type not in OBS_TYPES:
            raise GridEnvConfigError(f"obs_type must be one of {', '.join(OBS_TYPES)}, got {obs_type!r}")
        self.obs_type = obs_type
        self.human_policy, self.humans_spec = resolve_humans(c_["humans"], self.cfg)
        self._table = step_table(self.cfg)
        c = self.cfg.n_cells
        self.action_space = spaces.Discrete(N_ACTIONS)
        if obs_type == "cells":
            self.observation_space = spaces.MultiDiscrete([c, c, c + 1, c + 1])
        else:
            self.observation_space = spaces.Discrete(n_states(self.cfg, velocity=True))
        self._legal = [self.cfg.legal[AGENT, x].astype(np.int8) for x in range(c)]
        self._parked_mask = np.array([0, 1, 0, 0], dtype=np.int8)
        self._uniform = isinstance(self.human_policy, UniformRandomHuman)
        self._human_legal = [self.cfg.legal_actions(HUMAN, x) for x in range(c)]
        self._htab = None if self._uniform else human_table(self.human_policy, self.cfg)
        self._act_index = None if (self._uniform or self._htab is not None) else \
            getattr(self.human_policy, "act_index", None)
        self._c1 = c + 1
        self.participant = {"type": self.humans_spec}
        self._reset_state()

    # --- state ------------------------------------------------------------------------------
    def _reset_state(self):
        self.agent, self.human = self.cfg.start
        self.agent_prev = self.human_prev = NONE
        self.t, self.home, self.outcome = 0, False, rules.RUNNING
        self.agent_score = self.human_score = 0.0
        self._ones = np.ones(1, bool)

    def _obs(self):
        if self.obs_type == "cells":
            return np.array([self.agent, self.human, self.agent_prev + 1, self.human_prev + 1], dtype=np.int64)
        return int(state_index(self.cfg, self.agent, self.human, self.agent_prev, self.human_prev, velocity=True))

    def action_masks(self) -> np.ndarray:
        """(4,) bool: the agent's legal actions now (only stay once parked or after the game)."""
        return self._mask().astype(bool)  # a new array

    def _mask(self):
        if self.home or self.outcome != rules.RUNNING:
            return self._parked_mask
        return self._legal[self.agent]

    def _info(self, illegal=False):
        return {"action_mask": self._mask().copy(), "illegal": illegal, "outcome": rules.OUTCOME_NAMES[self.outcome],
                "agent_score": self.agent_score, "human_score": self.human_score, "t": self.t,
                "humans": self.humans_spec, "participant": dict(self.participant)}

    def _human_action(self) -> int:
        if self._uniform:
            legal = self._human_legal[self.human]
            return legal[int(self.np_random.random() * len(legal))]
        ht = self._htab
        if ht is not None or self._act_index is not None:
            c1 = self._c1
            j = ((self.agent * (c1 - 1) + self.human) * c1 + self.agent_prev + 1) * c1 + self.human_prev + 1
            if ht is None:
                return self._act_index(j, self.t, self.np_random)
            if ht.deterministic:
                a = ht.action[j]
                if a >= 0:
                    return a
            elif ht.known[j]:
                u = self.np_random.random()
                a = (ht.c0[j] < u) + (ht.c1[j] < u) + (ht.c2[j] < u) + (ht.c3[j] < u)
                last = ht.last[j]
                return a if a < last else last
        obs = Observation(self.cfg, HUMAN, np.array([self.human]), np.array([self.agent]),
                          np.array([self.human_prev]), np.array([self.agent_prev]),
                          np.array([self.t]), self._ones)
        return int(self.human_policy.act(obs, self.np_random)[0])

    # --- gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._reset_state()
        self.human_policy.reset(self.cfg, HUMAN, 1, self.np_random)
        if self._act_index is not None:   # a population's batch-1 participant, called directly
            self._act_index = self.human_policy.act_index
        self.participant = drawn_participant(self.human_policy, self.humans_spec)
        return self._obs(), self._info()

    def _advance(self, aa: int) -> tuple[float, bool]:
        tb = self._table
        last = 1 if self.t + 1 >= self.cfg.max_steps else 0
        k = tb.key(self.agent, self.human, int(self.home), aa, self._human_action(), last)
        self.agent_prev, self.human_prev = self.agent, self.human
        self.agent, self.human = tb.a_to[k], tb.h_to[k]
        self.t += 1
        da, dh = tb.d_agent[k], tb.d_human[k]
        self.agent_score += da
        self.human_score += dh
        self.outcome, self.home = tb.outcome[k], tb.home[k]
        return self.beta * da + (1.0 - self.beta) * dh, tb.illegal[k]

    def step(self, action):
        if self.outcome != rules.RUNNING:
            raise RuntimeError("GridRoadEnv.step called after the episode ended; call reset()")
        aa = as_action(action, N_ACTIONS)
        reward, illegal = self._advance(aa)
        while self.home and self.outcome == rules.RUNNING:  # parked: play out the human's drive
            r, _ = self._advance(STAY)
            reward += r
        terminated = self.outcome in (rules.ARRIVED, rules.COLLISION)
        truncated = self.outcome == rules.TIMEOUT
        return self._obs(), float(reward), terminated, truncated, self._info(illegal)

    def render(self):
        if self.render_mode == "rgb_array":
            return self._rgb()
        if self.render_mode != "ansi":
            return None
        n = self.cfg.n
        rows = []
        for row in (0, 1):
            line = []
            for col in range(n):
                c = row * n + col
                ch = "A" if c == self.agent else "H" if c == self.human else ("." if self.cfg.exists[c] else "#")
                if c == self.agent and c == self.human:
                    ch = "X"
                line.append(ch)
            rows.append(" ".join(line))
        return "\n".join(rows) + f"\nt={self.t} agent={self.agent_score:g} human={self.human_score:g}\n"

    def _rgb(self, px: int = 32) -> np.ndarray:
        return grid_rgb(self.cfg, self.agent, self.human, px)


def grid_rgb(cfg: GridConfig, agent: int, human: int, px: int = 32) -> np.ndarray:
    """(2*px, n*px, 3) uint8 frame of a grid position: road grey, bays light grey, no cell black, agent
    blue, human red, both in one cell yellow."""
    n = cfg.n
    img = np.zeros((2 * px, n * px, 3), dtype=np.uint8)
    for c in range(cfg.n_cells):
        r, col = divmod(c, n)
        color = (0, 0, 0) if not cfg.exists[c] else (110, 110, 110) if r == 0 else (170, 170, 170)
        if c == human:
            color = (220, 40, 40)
        if c == agent:
            color = (40, 80, 220) if c != human else (255, 200, 0)
        img[r * px + 1:(r + 1) * px - 1, col * px + 1:(col + 1) * px - 1] = color
    return img


class GridRoadLoopVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` :class:`GridRoadEnv` games behind gymnasium's vector API, one Python env per game
    (the previous vector form, kept as the reference and for ``scripts/bench_rl.py``; the registered
    vector form is :class:`narrow_road.rl.grid_vector.GridRoadVectorEnv`, the games as arrays).

    The same results as ``gymnasium.make_vec("narrow_road/GridRoad-v0", num_envs, vectorization_mode=
    "sync", **kwargs)`` - observations, rewards, terminations, truncations, the info arrays and their
    ``_key`` masks, autoreset on the next step, the seeds ``seed + i`` - but the infos are built as one
    array per key instead of key by key per game (``SyncVectorEnv._add_info``), which costs more than
    the game itself.  ``kwargs`` are :class:`GridRoadEnv`'s; a humans Policy object is copied per game.
    """

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP, "render_modes": []}
    INFO_KEYS = ("action_mask", "illegal", "outcome", "agent_score", "human_score", "t", "humans")
    _OBJECT = {"outcome", "humans"}
    _NESTED = ("participant",)   # dict-valued: batched by gymnasium's own rule (a dict of arrays + masks)
    _DTYPES = {"illegal": np.bool_, "agent_score": np.float64, "human_score": np.float64, "t": np.int64}

    def __init__(self, num_envs: int = 1, **kwargs):
        import copy
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise GridEnvConfigError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.num_envs = int(num_envs)
        humans = kwargs.pop("humans", None)
        config = kwargs.pop("config", None)

        def own(h):  # a humans Policy object is copied per game
            return copy.deepcopy(h) if isinstance(h, Policy) else h
        self.envs = [GridRoadEnv(humans=own(humans), **kwargs,
                                 config={k: own(v) for k, v in config.items()} if isinstance(config, dict) else config)
                     for _ in range(self.num_envs)]
        from gymnasium.vector.utils import batch_space  # gymnasium is heavy to import: loaded only when used
        self.single_observation_space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._autoreset = [False] * self.num_envs
        self._cells = self.envs[0].obs_type == "cells"
        self._true = np.ones(self.num_envs, bool)

    def _infos(self, infos: list[dict]) -> dict:
        out = {}
        for k in self.INFO_KEYS:
            vals = [d[k] for d in infos]
            if k == "action_mask":
                arr = np.stack(vals)
            elif k in self._OBJECT:
                arr = np.empty(self.num_envs, dtype=object)
                arr[:] = vals
            else:
                arr = np.array(vals, dtype=self._DTYPES[k])
            out[k] = arr
            out["_" + k] = self._true.copy()
        for k in self._NESTED:
            sub: dict = {}
            for i, d in enumerate(infos):
                sub = self._add_info(sub, d[k], i)
            out[k], out["_" + k] = sub, self._true.copy()
        return out

    def _batch(self, obs: list):
        return np.array(obs, dtype=np.int64)

    def reset(self, *, seed=None, options=None):
        if seed is None:
            seed = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seed = [int(seed) + i for i in range(self.num_envs)]
        if len(seed) != self.num_envs:
            raise ValueError(f"seed list of length {len(seed)} for num_envs={self.num_envs}")
        obs, infos = zip(*(e.reset(seed=s, options=options) for e, s in zip(self.envs, seed)))
        self._autoreset = [False] * self.num_envs
        return self._batch(obs), self._infos(list(infos))

    def step(self, actions):
        actions = np.asarray(actions).reshape(self.num_envs).tolist()
        obs, rew, term, trunc, infos = [], [], [], [], []
        for i, (e, a) in enumerate(zip(self.envs, actions)):
            if self._autoreset[i]:
                o, inf = e.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, inf = e.step(a)
            self._autoreset[i] = te or tr
            obs.append(o)
            rew.append(r)
            term.append(te)
            trunc.append(tr)
            infos.append(inf)
        return (self._batch(obs), np.array(rew, dtype=np.float64), np.array(term, dtype=np.bool_),
                np.array(trunc, dtype=np.bool_), self._infos(infos))

    def action_masks(self) -> np.ndarray:
        """(num_envs, 4) bool legal actions of every game now."""
        return np.stack([e.action_masks() for e in self.envs])

    def close_extras(self, **kwargs):
        for e in self.envs:
            e.close()


__all__ = ["GridRoadEnv", "GridRoadLoopVectorEnv", "HumanTable", "human_table", "GridEnvConfigError",
           "UniformRandomHuman", "resolve_humans", "check_beta", "step_table", "DEFAULT_HUMANS",
           "GRID_CONFIG_DEFAULTS", "drawn_participant", "merge_config", "grid_rgb"]
