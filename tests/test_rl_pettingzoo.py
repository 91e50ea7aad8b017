"""The two-player PettingZoo grid env: PettingZoo's API and seed tests, parking, scores against rules.advance."""
from __future__ import annotations

import numpy as np
import pytest
from pettingzoo import ParallelEnv
from pettingzoo.test import parallel_api_test, parallel_seed_test

from narrow_road.grid import rules
from narrow_road.grid.rules import ADVANCE, DOWN, STAY, UP, GridConfig
from narrow_road.rl.pettingzoo_env import CONTINUOUS_NOTE, GridRoadParallelEnv


@pytest.mark.parametrize("kw", [{}, {"n": 7, "bays": (3, 5), "agent_beta": 0.5, "human_beta": 0.2}])
def test_pettingzoo_parallel_api_and_seed_tests(kw):
    parallel_api_test(GridRoadParallelEnv(**kw), num_cycles=300)
    parallel_seed_test(lambda: GridRoadParallelEnv(**kw), num_cycles=300)


def test_parked_agent_leaves_and_human_plays_on():
    cfg = GridConfig(n=4)
    env = GridRoadParallelEnv(cfg=cfg)
    obs, infos = env.reset(seed=0)
    assert obs["agent"].tolist() == [3, 0, 0, 0] and obs["human"].tolist() == [0, 3, 0, 0]
    env.step({"agent": STAY, "human": ADVANCE})                      # human a1 -> a2
    env.step({"agent": ADVANCE, "human": DOWN})                      # agent a4 -> a3, human -> b2
    env.step({"agent": ADVANCE, "human": STAY})                      # agent -> a2 above the human
    obs, r, term, _, _ = env.step({"agent": ADVANCE, "human": STAY})  # agent -> a1: home
    assert term["agent"] and not term["human"] and r["agent"] == -1 + 30 and env.agents == ["human"]
    assert obs["human"].tolist() == [5, 0, 6, 2]
    _, r, term, _, info = env.step({"human": UP})
    assert set(r) == {"human"} and r["human"] == -1
    env.step({"human": ADVANCE})
    _, r, term, _, info = env.step({"human": ADVANCE})
    assert term["human"] and info["human"]["outcome"] == "arrived" and env.agents == []
    assert env.scores == [30 - 4, 30 - 7]


def test_random_play_matches_rules_and_beta_rewards():
    rng = np.random.default_rng(0)
    cfg = GridConfig(n=6, bays=(2, 5), max_steps=30)
    betas = {"agent": 0.25, "human": 0.75}
    for ep in range(30):
        env = GridRoadParallelEnv(cfg=cfg, agent_beta=betas["agent"], human_beta=betas["human"])
        env.reset(seed=ep)
        s = rules.initial_state(cfg, 1)
        while env.agents:
            acts = {a: int(rng.integers(4)) for a in env.agents}
            parked = bool(s.agent_home[0])
            _, r, _, _, info = env.step(acts)
            new = rules.advance(cfg, s, acts.get("agent", STAY), acts["human"], illegal="stay")
            d = {"agent": new.agent_score[0] - s.agent_score[0], "human": new.human_score[0] - s.human_score[0]}
            assert set(r) == ({"human"} if parked else {"agent", "human"})
            for a, v in r.items():
                o = "human" if a == "agent" else "agent"
                assert v == pytest.approx(betas[a] * d[a] + (1 - betas[a]) * d[o])
                side, cell = (0, s.agent[0]) if a == "agent" else (1, s.human[0])
                assert info[a]["illegal"] == (not cfg.legal[side, cell, acts[a]])
            s = new
        assert env.cells == [s.agent[0], s.human[0]] and s.done[0]
        assert env.scores == pytest.approx([s.agent_score[0], s.human_score[0]])


def test_continuous_note_points_to_the_scenario_parallel_env():
    from narrow_road.rl import pettingzoo_scenario
    assert "NarrowRoadParallelEnv" in CONTINUOUS_NOTE and "not implemented" not in CONTINUOUS_NOTE
    assert issubclass(pettingzoo_scenario.NarrowRoadParallelEnv, ParallelEnv)
    assert isinstance(pettingzoo_scenario.parallel_env(time_limit=1.0), ParallelEnv)
