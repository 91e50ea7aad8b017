"""The paper's data-collection step on synthetic people: play the data-gathering agents against a
population and keep the games, labelled with the study's agent names.

The dataset :func:`collect` returns looks like the study's own (``behavior`` is ``randomBehavior``,
``semiCarefulBehavior``, ``aggressiveBehavior`` or ``semiAggressiveBehavior``), so ``fit``, ``beta``,
``solve`` and ``evaluate`` run on it unchanged.  Each agent meets its own fresh participants (the seed
is split per agent), as each study participant played one game.

Importing this module also gives the planning agents their fallback data (:data:`narrow_road.planning.agents.
FALLBACK_DATA`): without the study export, their human model is fitted on games collected here against the
``study-fit`` population (``mixed`` if that is missing).
"""
from __future__ import annotations

import numpy as np

from narrow_road.data.records import Dataset
from narrow_road.experiments.engine import run_episodes
from narrow_road.grid.rules import GridConfig
from narrow_road.planning import agents as planned
from narrow_road.registry import make_agent, make_humans

# our agent names -> the study's behavior names
STUDY_NAMES = {
    "random": "randomBehavior",
    "semi-careful": "semiCarefulBehavior",
    "aggressive": "aggressiveBehavior",
    "semi-aggressive": "semiAggressiveBehavior",
    "careful": "carefulBehavior",
}
DATA_GATHERING = ("random", "semi-careful", "aggressive", "semi-aggressive")


def agent_seed(seed: int, i: int) -> int:
    """A distinct, reproducible seed for the i-th agent of a collection."""
    return int(np.random.SeedSequence([int(seed), int(i)]).generate_state(1)[0])


def collect(cfg: GridConfig, agents=DATA_GATHERING, humans="mixed", episodes_per_agent: int = 250,
            seed: int = 0, *, humans_name: str | None = None, progress=None) -> Dataset:
    """Games of each agent (SPEC names, or ``(name, Policy)`` pairs) against ``humans`` (a humans SPEC or
    a Policy).  Game ids are ``"<study name>-<i>"``; ``extra`` keeps the participant and the seed."""

    if isinstance(episodes_per_agent, bool) or not isinstance(episodes_per_agent, (int, np.integer)) \
            or episodes_per_agent < 1:
        raise ValueError(f"episodes_per_agent must be a positive integer, got {episodes_per_agent!r}")
    h_name = humans_name or (humans if isinstance(humans, str) else getattr(humans, "name", "humans"))
    games, skipped = [], []
    for i, a in enumerate(agents):
        name, policy = (a, make_agent(a, cfg)) if isinstance(a, str) else a
        hum = make_humans(humans, cfg) if isinstance(humans, str) else humans
        study = STUDY_NAMES.get(name, name)
        res = run_episodes(cfg, policy, hum, int(episodes_per_agent), agent_seed(seed, i), record=True,
                           agent_name=study, humans_name=h_name)
        for k, g in enumerate(res.dataset.games):
            g.game_id = f"{study}-{k:05d}"
            g.extra["agent_spec"] = name
        games.extend(res.dataset.games)
        if progress:
            progress(i, name)
    return Dataset(games, skipped, source=f"collected: {', '.join(STUDY_NAMES.get(a if isinstance(a, str) else a[0], str(a)) for a in agents)} vs {h_name}, seed {seed}")


def planning_data(cfg: GridConfig):
    """The planning agents' fallback data: (scored games, source) collected against ``study-fit`` (or
    ``mixed``), or None if neither population can play."""
    n = planned._COLLECT_EPISODES
    for pop in ("study-fit", "mixed"):
        try:
            ds = collect(cfg, humans=pop, episodes_per_agent=n, seed=0)
        except Exception:   # noqa: BLE001 - population (or its calibration file) unavailable: try the next
            continue
        return ds.scored(), f"collected vs {pop} ({n} games per data-gathering agent, seed 0)"
    return None


planned.FALLBACK_DATA.append(planning_data)

__all__ = ["collect", "planning_data", "STUDY_NAMES", "DATA_GATHERING", "agent_seed"]
