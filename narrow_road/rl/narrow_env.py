"""``NarrowRoad-v0`` at the grid pilot's decision epochs: the continuous scenario as an env whose
policies drive through the same path as SARL (``narrow-road drive --agent sb3:NAME``).

:class:`PilotDecisionEnv` wraps :class:`narrow_road.scenario.env.NarrowRoadEnv` (manoeuvre actions)
and asks the learner for a manoeuvre exactly when the scenario's
:class:`~narrow_road.scenario.pilot.GridPilot` would ask a grid policy: at a decision epoch (the
abstraction's cells or the controller's mode changed, the held manoeuvre became unavailable, or one
grid step of simulated time passed).  Between epochs the manoeuvre is held, and in the goal column
the car drives out by itself - both done by a real ``GridPilot`` whose policy is the learner.  So a
model trained here is a plain grid :class:`~narrow_road.rl.policies.SB3Policy` on the road's grid
(e.g. ``n=6, bays=(4,)`` for ``passing-place``) and drives identically in ``scenario.evaluate.drive``.
Registered as ``narrow_road/NarrowRoadDecision-v0`` (``gym.make(..., preset="shoulder", driver="tom")`` or
``config={...}`` with the same keys); ``ppo-narrowroad`` was trained on it.

* observation: the abstraction's grid state as ``GridRoad-v0``'s ``cells`` observation,
  ``MultiDiscrete([2n, 2n, 2n + 1, 2n + 1])`` = (my cell, other's cell, my previous + 1, other's
  previous + 1) - what ``GridPilot`` hands a grid policy (no kinematics: the pilot gives none);
* actions: ``Discrete(4)`` manoeuvres (advance, stay, pull over, return); ``action_masks()`` /
  ``info["action_mask"]`` is the grid-legal mask of that observation (what the policy sees when it
  drives); the controller's own availability is ``info["controller_mask"]`` - an unavailable
  manoeuvre is executed as stay by the scenario and flagged ``info["action_unavailable"]``;
* reward: the change, over the held steps, of ``beta * ego score + (1 - beta) * oncoming score``
  (the scenario's units: -1 per grid step of time, +30 on arrival, -100 collision).

``engine="fast"`` (the default) runs the scenario on the scalar fast path
(:class:`~narrow_road.scenario.fast.FastRoadEnv`: the same episodes from the same seeds - the same decisions,
cells and outcomes, states to 1e-5 (a car braking to a stop stands below 1e-6 m/s) - several times faster,
see scripts/bench_scenario.py); ``engine="highway"`` on the highway-env :class:`~narrow_road.scenario.env.NarrowRoadEnv`.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from narrow_road.grid.rules import AGENT, N_ACTIONS, STAY
from narrow_road.policy import Policy, as_action
from narrow_road.rl.grid_env import GridEnvConfigError, check_beta, merge_config
from narrow_road.scenario import DEFAULT_DRIVER
from narrow_road.scenario.drivers import DriverError
from narrow_road.scenario.evaluate import make_env     # (highway-env loads only when make_env builds the env)
from narrow_road.scenario.pilot import GridPilot
from narrow_road.scenario.road import ScenarioConfigError


class _Ask(Policy):
    """The pilot's policy inside the env: records that a decision is wanted, answers a placeholder that
    the env replaces by the learner's manoeuvre before the scenario steps."""

    name = "learner"
    batch_independent = True

    def __init__(self):
        self.asked, self.cells = False, None

    def act(self, obs, rng):     # (the pilot calls act_cells; a plain Policy's act for any other caller)
        self.act_cells(int(obs.me[0]), int(obs.other[0]), int(obs.me_prev[0]), int(obs.other_prev[0]), rng)
        return np.array([STAY], dtype=np.int64)

    def act_cells(self, me, other, me_prev, other_prev, rng) -> int:
        self.asked, self.cells = True, (me, other, me_prev, other_prev)
        return STAY


class PilotDecisionEnv(gym.Env):
    """The ego's side of the continuous scenario at grid decision epochs (see module doc)."""

    metadata = {"render_modes": []}

    ENGINES = ("fast", "highway")

    def __init__(self, preset: str = "passing-place", driver: str = DEFAULT_DRIVER, driver_params: dict | None = None,
                 beta: float = 1.0, scenario: dict | None = None, config: dict | None = None, engine: str = "fast"):
        if config is not None:   # the same keys as a dict, as NarrowRoad-v0 is configured
            kw = merge_config("NarrowRoadDecision-v0", dict(preset=preset, driver=driver, driver_params=driver_params,
                                                            beta=beta, scenario=scenario, engine=engine), config)
            preset, driver, driver_params, beta, scenario, engine = (
                kw["preset"], kw["driver"], kw["driver_params"], kw["beta"], kw["scenario"], kw["engine"])
        self.beta = check_beta(beta)
        self.preset, self.driver_spec = preset, driver
        if engine not in self.ENGINES:
            raise GridEnvConfigError(f"NarrowRoadDecision-v0 engine must be one of {', '.join(self.ENGINES)}, "
                                     f"got {engine!r}")
        self.engine = engine
        self._fast = engine == "fast"
        try:
            if engine == "fast":
                from narrow_road.scenario.fast import FastRoadEnv  # loads highway-env (heavy): only when used
                self.env = FastRoadEnv(config={"preset": preset, "driver": driver,
                                               "driver_params": driver_params or {}, "scenario": scenario or {}},
                                       observe=False)
            else:
                self.env = make_env(preset, driver, driver_params, scenario)
        except (ScenarioConfigError, DriverError) as e:
            raise GridEnvConfigError(f"NarrowRoadDecision-v0 config: {e}") from e
        self.grid = self.env.grid
        self._ask = _Ask()
        self.pilot = GridPilot(self._ask, AGENT, "learner")
        c = self.grid.n_cells
        self.action_space = spaces.Discrete(N_ACTIONS)
        self.observation_space = spaces.MultiDiscrete([c, c, c + 1, c + 1])
        self._obs, self._legal, self._done, self._last_info = None, np.ones(N_ACTIONS, bool), True, {}
        self._illegal = False
        self.decisions = 0

    # -- helpers -----------------------------------------------------------------------------------
    def _weighted(self, info) -> float:
        return self.beta * float(info["agent_score"]) + (1 - self.beta) * float(info["human_score"])

    @property
    def _info(self) -> dict:
        """The scenario's info after its last step (or reset).  On the fast path it is built from the env
        when read (the env steps without building infos, and nothing changes it between two steps)."""
        return self.env._info() if self._fast else self._last_info

    def _advance(self) -> tuple[float, bool, bool]:
        """Step the scenario with the pilot's held / automatic manoeuvres until it asks for a decision
        or the episode ends; returns (reward, terminated, truncated)."""
        if self._fast:
            return self._advance_fast()
        env, total = self.env, 0.0
        while True:
            self._ask.asked = False
            a, _ = self.pilot.decide(env, self._rng)
            if self._ask.asked:
                me, other, me_p, other_p = self._ask.cells
                self._obs = np.array([me, other, me_p + 1, other_p + 1], dtype=np.int64)
                self._legal = self.grid.legal[AGENT, me]        # a row of the grid's table: read only
                return total, False, False
            r, term, trunc = self._env_step(a)
            total += r
            if term or trunc:
                return total, term, trunc

    def _advance_fast(self) -> tuple[float, bool, bool]:
        """:meth:`_advance` on the fast path: the same steps through ``FastRoadEnv.manoeuvre_step`` (no
        observation, reward or info per step) and the same sums (the weighted score from the env's scores)."""
        env, ask, pilot, rng = self.env, self._ask, self.pilot, self._rng
        step, scores = env.manoeuvre_step, env.scores
        beta = self.beta
        total = 0.0
        while True:
            ask.asked = False
            a, _ = pilot.decide(env, rng)
            if ask.asked:
                me, other, me_p, other_p = ask.cells
                o = self._obs              # this env's own array (every reader copies it): written in place
                if o is None:
                    o = self._obs = np.empty(4, np.int64)
                o[0], o[1], o[2], o[3] = me, other, me_p + 1, other_p + 1
                self._legal = self.grid.legal[AGENT, me]        # a row of the grid's table: read only
                return total, False, False
            before = self._score
            term, trunc = step(a)
            self._score = beta * scores[0] + (1 - beta) * scores[1]
            total += self._score - before
            if term or trunc:
                self._ended()
                return total, term, trunc

    def _ended(self) -> None:
        """The last observation and legal mask of an episode that ended."""
        o = self.env.abstraction.observation(AGENT)
        self._obs = np.array([o.me[0], o.other[0], o.me_prev[0] + 1, o.other_prev[0] + 1], dtype=np.int64)
        self._legal = np.asarray(o.legal[0], bool)

    def _env_step(self, a: int) -> tuple[float, bool, bool]:
        before = self._score
        if self._fast:
            env = self.env
            term, trunc = env.manoeuvre_step(int(a))
            sc = env.scores
            self._score = self.beta * sc[0] + (1 - self.beta) * sc[1]
        else:
            _, _, term, trunc, info = self.env.step(int(a))
            self._last_info, self._score = info, self._weighted(info)
        if term or trunc:
            self._ended()
        return self._score - before, term, trunc

    # the info's keys, in the order of :meth:`_info_values` (the vector env builds its columns from it)
    INFO_KEYS = ("action_mask", "illegal", "controller_mask", "action_unavailable", "outcome", "agent_score",
                 "human_score", "time", "first", "decisions")

    def _info_values(self) -> tuple:
        """The info's values, in :attr:`INFO_KEYS` order."""
        i = self._info
        return (self._legal.astype(np.int8), self._illegal, self.env.action_masks().astype(np.int8),
                bool(i.get("action_unavailable", False)), i.get("outcome", "running"),
                float(i.get("agent_score", 0.0)), float(i.get("human_score", 0.0)), float(i.get("time", 0.0)),
                i.get("first", ""), self.decisions)

    def _out_info(self) -> dict:
        return dict(zip(self.INFO_KEYS, self._info_values()))

    # -- gym API -----------------------------------------------------------------------------------
    def action_masks(self) -> np.ndarray:
        return self._legal.copy()

    def reset(self, *, seed=None, options=None):
        self._begin(seed)
        return self._obs.copy(), self._out_info()

    def step(self, action):
        r, term, trunc = self._act(action)
        return self._obs.copy(), r, term, trunc, self._out_info()

    # the work of reset / step without building their observation copy and info (the vector env reads
    # ``_obs``, ``_legal`` and :meth:`_info_values` of its envs itself)
    def _begin(self, seed) -> None:
        super().reset(seed=seed)
        s = int(seed) if seed is not None else int(self.np_random.integers(2 ** 31))
        _, info = self.env.reset(seed=s)
        self._rng = np.random.default_rng([s, 1])       # as scenario.evaluate.run_episode seeds its pilot
        self.pilot.reset(self.grid, self._rng)
        self._last_info, self._score, self._done, self.decisions = info, self._weighted(info), False, 0
        self._illegal = False
        _, term, trunc = self._advance()
        self._done = term or trunc

    def _act(self, action, checked: bool = False) -> tuple[float, bool, bool]:
        """The work of :meth:`step`; ``checked``: ``action`` is an int 0..3 already (the vector env's check)."""
        if self._done:
            raise RuntimeError("PilotDecisionEnv.step called after the episode ended; call reset()")
        a = action if checked else as_action(action, N_ACTIONS)
        illegal = self._illegal = not self._legal[a]
        if illegal:
            a = STAY                                    # as SB3Policy plays an illegal pick when driving
        self.pilot.action = a                           # the pilot holds the learner's manoeuvre
        self.env.note_decision(AGENT, a, True, None, source="learner")
        self.decisions += 1
        r, term, trunc = self._env_step(a)
        if not (term or trunc):
            r2, term, trunc = self._advance()
            r += r2
        self._done = term or trunc
        return float(r), bool(term), bool(trunc)

    def close(self):
        self.env.close()


__all__ = ["PilotDecisionEnv"]
