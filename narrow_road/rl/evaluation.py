"""Evaluating a pair of grid policies for RL manifests and sweeps.

Uses the ENGINE team's :func:`narrow_road.experiments.engine.run_episodes` (same seeds, same CIs as every
other table) when it is importable; otherwise a minimal local batched loop over
:func:`narrow_road.grid.rules.advance` with normal-approximation intervals.  Both return one flat dict:
agent_score / human_score / welfare (mean, low, high), collision_rate, timeout_rate, mean_steps, ...
"""
from __future__ import annotations

import numpy as np

from narrow_road.grid import rules
from narrow_road.experiments.engine import run_episodes
from narrow_road.grid.rules import AGENT, HUMAN, GridConfig
from narrow_road.policy import Policy, observe


def _engine():
    return run_episodes


def _ci(x):
    x = np.asarray(x, float)
    m = float(x.mean())
    h = 1.96 * float(x.std(ddof=1)) / np.sqrt(len(x)) if len(x) > 1 else float("nan")
    return m, m - h, m + h


def local_run(cfg: GridConfig, agent: Policy, humans: Policy, episodes: int, seed: int) -> dict:
    """The fallback loop: every game one step at a time, both policies batched."""
    ss = np.random.SeedSequence(int(seed))
    hr, ha, ar, aa = (np.random.default_rng(s) for s in ss.spawn(4))
    agent.reset(cfg, AGENT, episodes, ar)
    humans.reset(cfg, HUMAN, episodes, hr)
    s = rules.initial_state(cfg, episodes)
    for _ in range(cfg.max_steps):
        a = agent.act(observe(cfg, s, AGENT), aa)
        h = humans.act(observe(cfg, s, HUMAN), ha)
        s = rules.advance(cfg, s, a, h)
        if s.done.all():
            break
    out = {"episodes": episodes, "seed": seed, "engine": "local"}
    for k, v in (("agent_score", s.agent_score), ("human_score", s.human_score),
                 ("welfare", s.agent_score + s.human_score)):
        out[k], out[k.split("_")[0] + "_low"], out[k.split("_")[0] + "_high"] = _ci(v)
    out["collision_rate"] = float((s.outcome == rules.COLLISION).mean())
    out["timeout_rate"] = float((s.outcome == rules.TIMEOUT).mean())
    out["mean_steps"] = float(s.t.mean())
    return out


def evaluate(cfg: GridConfig, agent: Policy, humans: Policy, episodes: int, seed: int, *,
             agent_name: str | None = None, humans_name: str | None = None) -> dict:
    run = _engine()
    if run is None:
        out = local_run(cfg, agent, humans, episodes, seed)
        out.update(agent=agent_name or getattr(agent, "name", "agent"),
                   humans=humans_name or getattr(humans, "name", "humans"))
        return out
    res = run(cfg, agent, humans, episodes, seed, record=False, agent_name=agent_name, humans_name=humans_name)
    row = {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in res.summary.row().items()}
    row["engine"] = "narrow_road.experiments.engine"
    return row


__all__ = ["evaluate", "local_run"]
