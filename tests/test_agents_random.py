"""Random agents and the agent registry names."""
from __future__ import annotations

import numpy as np
import pytest

from narrow_road.agents.randomized import FreshRandomPolicy, RandomTablePolicy, random_table
from narrow_road.grid.rules import AGENT, HUMAN, GridConfig, advance, initial_state
from narrow_road.grid.states import decode_index
from narrow_road.policy import observe
from narrow_road.registry import SpecError, agent_names, make_agent

CFG = GridConfig()


def test_random_table_is_seeded_and_legal():
    t1, t2, t3 = random_table(CFG, AGENT, 7), random_table(CFG, AGENT, 7), random_table(CFG, AGENT, 8)
    np.testing.assert_array_equal(t1, t2)
    assert (t1 != t3).mean() > 0.3
    me = decode_index(CFG, np.arange(len(t1)), velocity=True)[0]
    assert CFG.legal[AGENT, me, t1].all()
    th = random_table(CFG, HUMAN, 7)
    assert CFG.legal[HUMAN, me, th].all()


def test_random_table_draws_every_legal_action_about_equally():
    t = random_table(CFG, AGENT, 0)
    me = decode_index(CFG, np.arange(len(t)), velocity=True)[0]
    road = t[me < CFG.n]
    road = road[(me[me < CFG.n] != CFG.goal[AGENT])]   # three legal actions on the road
    freq = np.bincount(road, minlength=4)[:3] / len(road)
    assert np.all(np.abs(freq - 1 / 3) < 0.02), freq


def play(agent, human, seed, episodes=20):
    rng = np.random.default_rng(seed)
    s = initial_state(CFG, episodes)
    agent.reset(CFG, AGENT, episodes, rng)
    human.reset(CFG, HUMAN, episodes, rng)
    trace = []
    while not s.done.all():
        a = agent.act(observe(CFG, s, AGENT), rng)
        h = human.act(observe(CFG, s, HUMAN), rng)
        trace.append((a.copy(), h.copy()))
        s = advance(CFG, s, a, h)
    return s, trace


def test_random_agent_is_a_fixed_table():
    """The same state always gets the same action, whatever the game's rng."""
    p = RandomTablePolicy(CFG, seed=3)
    s = initial_state(CFG, 5)
    o = observe(CFG, s, AGENT)
    a1 = p.act(o, np.random.default_rng(1))
    a2 = p.act(o, np.random.default_rng(2))
    np.testing.assert_array_equal(a1, a2)
    assert len(set(a1.tolist())) == 1


def test_fresh_random_reproducible_with_seed_and_uniform_probs():
    s1, t1 = play(RandomTablePolicy(CFG, 0), FreshRandomPolicy(), seed=5)
    s2, t2 = play(RandomTablePolicy(CFG, 0), FreshRandomPolicy(), seed=5)
    np.testing.assert_array_equal(s1.human_score, s2.human_score)
    o = observe(CFG, initial_state(CFG, 1), AGENT)
    np.testing.assert_allclose(FreshRandomPolicy().action_probs(o), [[1 / 3, 1 / 3, 1 / 3, 0]])


def test_registry_has_every_agent_name():
    names = set(agent_names())
    for n in ("careful", "semi-careful", "aggressive", "semi-aggressive", "random", "fresh-random"):
        assert n in names
        assert make_agent(n, CFG) is not None


def test_unknown_agent_spec_lists_valid_names():
    with pytest.raises(SpecError) as e:
        make_agent("carefull", CFG)
    msg = str(e.value)
    for n in ("careful", "aggressive", "fresh-random", "table:"):
        assert n in msg


def test_factory_options_are_checked():
    assert make_agent("random", CFG, seed=4).seed == 4
    with pytest.raises(TypeError, match="careful"):
        make_agent("careful", CFG, beta=0.5)


def test_agent_specs_play_the_human_side():
    from narrow_road.registry import make_humans

    h = make_humans("agent:careful", CFG)
    s = initial_state(CFG, 1)
    h.reset(CFG, HUMAN, 1, np.random.default_rng(0))
    assert h.act(observe(CFG, s, HUMAN), None)[0] == 0          # far apart: advance (right)
    with pytest.raises(SpecError):
        make_humans("agent:nobody", CFG)
