"""The grid game from the human's (red's) side, for training human-like players (``HumanSide-v0``).

The learner drives right from ``a1``; the agent is drawn per episode from a list of agent SPECs
(default: the study's four data-gathering agents, so the learner faces what the participants faced).
Spaces mirror :class:`narrow_road.rl.grid_env.GridRoadEnv` but side-relative for the human:
observation ``MultiDiscrete([2n, 2n, 2n+1, 2n+1])`` = (my cell, agent cell, my previous + 1, agent
previous + 1), ``Discrete(4)`` actions (advance = right, stay, down, up) with a mask; reward the
per-step change of ``beta * human score + (1 - beta) * agent score`` (with ``beta = 1``: the study's
human reward, the human's own game score) plus, when an *anchor* is given, a likelihood bonus
``anchor_weight * log p_anchor(executed action | state)`` - the log-probability of the move under a
model of human moves (default ``study``, the validated model of the study's people; or e.g. a
behaviour-cloned player, SPEC ``bc:PATH``).  The bonus makes the learner
trade its score against moving like the people in the data (a KL-regularised, "human-regularised" RL
objective when the learner's entropy is weighted alike).  Terminated on a collision or the human's
arrival; truncated at the step cap.  Registered as ``narrow_road/HumanSide-v0`` (what ``ppo-human`` and
``ppo-human-score`` were trained on); configure with keyword arguments or ``config={...}`` (the same keys).
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from narrow_road.grid import rules
from narrow_road.grid.rules import AGENT, HUMAN, N_ACTIONS, NONE, GridConfig
from narrow_road.policy import Observation, Policy, as_action, sample_legal
from narrow_road.registry import agent_names, make_agent, make_humans
from narrow_road.rl.grid_env import GridEnvConfigError, check_beta, merge_config, step_table

ANCHOR_FLOOR = 1e-6          # floor of the anchor's probability in the likelihood bonus
DEFAULT_ANCHOR = "study"     # the anchor when anchor_weight > 0 and none is named: the validated humans
STUDY_AGENTS = ("random", "semi-careful", "aggressive", "semi-aggressive")


class UniformRandomAgent(Policy):
    name = "uniform-random-agent(local)"
    batch_independent = True

    def act(self, obs, rng):
        return sample_legal(obs.legal, None, rng)


class AgentMixture(Policy):
    """Each game of the batch plays one agent drawn uniformly from ``members`` at reset."""

    def __init__(self, members: list[Policy], names: list[str]):
        self.members, self.names = members, names
        self.name = "mix(" + ",".join(names) + ")"

    def reset(self, cfg, side, batch, rng):
        super().reset(cfg, side, batch, rng)
        self.which = rng.integers(len(self.members), size=batch)
        for m in self.members:
            m.reset(cfg, side, batch, rng)

    def participant_types(self):
        return [self.names[i] for i in self.which]

    def act(self, obs, rng):
        out = np.empty(len(obs.me), dtype=np.int64)
        acts = [m.act(obs, rng) for m in self.members]
        for i, a in enumerate(acts):
            sel = self.which[:len(out)] == i
            out[sel] = np.asarray(a)[sel]
        return out


def resolve_anchor(spec: str | Policy | None, cfg: GridConfig) -> tuple[Policy | None, str | None]:
    """A humans SPEC (or Policy) giving action probabilities -> (Policy, name); None -> (None, None)."""
    if spec is None:
        return None, None
    if isinstance(spec, Policy):
        pol, name = spec, getattr(spec, "name", "anchor")
    else:
        pol, name = make_humans(str(spec), cfg), str(spec)
    probe = Observation(cfg, HUMAN, np.array([cfg.start[HUMAN]]), np.array([cfg.start[AGENT]]), np.array([NONE]),
                        np.array([NONE]), np.array([0]), np.ones(1, bool))
    pol.reset(cfg, HUMAN, 1, np.random.default_rng(0))
    if pol.action_probs(probe) is None:
        raise GridEnvConfigError(f"anchor {name!r} gives no action probabilities (a deterministic player); "
                                 f"the likelihood bonus needs a stochastic human model, e.g. bc:PATH or laplace")
    return pol, name


def resolve_agents(spec: str | None, cfg: GridConfig) -> tuple[Policy, str]:
    """Comma-separated agent SPECs (None = the study's four if registered) -> (Policy, name)."""
    if spec is None:
        known = set(agent_names())
        if all(a in known for a in STUDY_AGENTS):
            names = list(STUDY_AGENTS)
        else:
            return UniformRandomAgent(), UniformRandomAgent.name
    else:
        names = [s.strip() for s in str(spec).split(",") if s.strip()]
        if not names:
            raise GridEnvConfigError(f"agents must name at least one agent SPEC, got {spec!r}")
    members = [make_agent(n, cfg) for n in names]
    if len(members) == 1:
        return members[0], names[0]
    return AgentMixture(members, names), ",".join(names)


class HumanSideEnv(gym.Env):
    """The human's side of the grid game against agents drawn per episode (see module doc)."""

    metadata = {"render_modes": []}

    def __init__(self, n: int = 6, bays=None, max_steps: int = 50, agents: str | Policy | None = None,
                 beta: float = 1.0, cfg: GridConfig | None = None, anchor: str | Policy | None = None,
                 anchor_weight: float = 0.0, config: dict | None = None):
        if config is not None:   # the same keys as a dict (gym.make("narrow_road/HumanSide-v0", config={...}))
            kw = merge_config("HumanSideEnv", dict(n=n, bays=bays, max_steps=max_steps, agents=agents, beta=beta,
                                                   anchor=anchor, anchor_weight=anchor_weight), config)
            n, bays, max_steps, agents, beta, anchor, anchor_weight = (
                kw["n"], kw["bays"], kw["max_steps"], kw["agents"], kw["beta"], kw["anchor"], kw["anchor_weight"])
            if {"n", "bays", "max_steps"} & set(config):
                cfg = None
        self.cfg = cfg if cfg is not None else GridConfig(
            n=n, bays=tuple(bays) if bays is not None else None, max_steps=max_steps)
        self.beta = check_beta(beta)
        if isinstance(agents, Policy):
            self.agent_policy, self.agents_spec = agents, getattr(agents, "name", "agent")
        else:
            self.agent_policy, self.agents_spec = resolve_agents(agents, self.cfg)
        try:
            self.anchor_weight = float(anchor_weight)
        except (TypeError, ValueError):
            raise GridEnvConfigError(f"anchor_weight must be a number >= 0, got {anchor_weight!r}") from None
        if not np.isfinite(self.anchor_weight) or self.anchor_weight < 0:
            raise GridEnvConfigError(f"anchor_weight must be a finite number >= 0, got {anchor_weight!r}")
        if self.anchor_weight > 0 and anchor is None:
            anchor = DEFAULT_ANCHOR
        self.anchor, self.anchor_spec = resolve_anchor(anchor, self.cfg) if self.anchor_weight > 0 else (None, None)
        self._table = step_table(self.cfg)
        c = self.cfg.n_cells
        self.action_space = spaces.Discrete(N_ACTIONS)
        self.observation_space = spaces.MultiDiscrete([c, c, c + 1, c + 1])
        self._legal = [self.cfg.legal[HUMAN, x].astype(np.int8) for x in range(c)]
        self._ones = np.ones(1, bool)
        self._reset_state()

    def _reset_state(self):
        self.agent, self.human = self.cfg.start
        self.agent_prev = self.human_prev = NONE
        self.t, self.home, self.outcome = 0, False, rules.RUNNING
        self.agent_score = self.human_score = 0.0
        self.anchor_loglik = 0.0

    def _obs(self):
        return np.array([self.human, self.agent, self.human_prev + 1, self.agent_prev + 1], dtype=np.int64)

    def action_masks(self) -> np.ndarray:
        return self._legal[self.human].astype(bool)

    def _info(self, illegal=False):
        return {"action_mask": self._legal[self.human].copy(), "illegal": illegal,
                "outcome": rules.OUTCOME_NAMES[self.outcome], "agent_score": self.agent_score,
                "human_score": self.human_score, "t": self.t, "anchor_loglik": self.anchor_loglik}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._reset_state()
        self.agent_policy.reset(self.cfg, AGENT, 1, self.np_random)
        if self.anchor is not None:
            self.anchor.reset(self.cfg, HUMAN, 1, self.np_random)
        return self._obs(), self._info()

    def step(self, action):
        if self.outcome != rules.RUNNING:
            raise RuntimeError("HumanSideEnv.step called after the episode ended; call reset()")
        ha = as_action(action, N_ACTIONS)
        obs = Observation(self.cfg, AGENT, np.array([self.agent]), np.array([self.human]),
                          np.array([self.agent_prev]), np.array([self.human_prev]), np.array([self.t]), self._ones)
        aa = int(self.agent_policy.act(obs, self.np_random)[0])
        if not self.cfg.legal[AGENT, self.agent, aa]:
            aa = rules.STAY
        illegal = not self.cfg.legal[HUMAN, self.human, ha]
        bonus = 0.0
        if self.anchor is not None:
            hobs = Observation(self.cfg, HUMAN, np.array([self.human]), np.array([self.agent]),
                               np.array([self.human_prev]), np.array([self.agent_prev]), np.array([self.t]),
                               self._ones)
            p = float(np.asarray(self.anchor.action_probs(hobs))[0, rules.STAY if illegal else ha])
            lp = float(np.log(max(p, ANCHOR_FLOOR)))
            self.anchor_loglik += lp
            bonus = self.anchor_weight * lp
        tb = self._table
        last = 1 if self.t + 1 >= self.cfg.max_steps else 0
        k = tb.key(self.agent, self.human, int(self.home), aa, ha, last)
        self.agent_prev, self.human_prev = self.agent, self.human
        self.agent, self.human = tb.a_to[k], tb.h_to[k]
        self.t += 1
        da, dh = tb.d_agent[k], tb.d_human[k]
        self.agent_score += da
        self.human_score += dh
        self.outcome, self.home = tb.outcome[k], tb.home[k]
        r = self.beta * dh + (1 - self.beta) * da + bonus
        terminated = self.outcome in (rules.ARRIVED, rules.COLLISION)
        truncated = self.outcome == rules.TIMEOUT
        return self._obs(), float(r), terminated, truncated, self._info(illegal)


__all__ = ["HumanSideEnv", "resolve_agents", "resolve_anchor", "ANCHOR_FLOOR", "AgentMixture", "UniformRandomAgent", "STUDY_AGENTS"]
