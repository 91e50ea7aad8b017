"""Rule agents: equal to the study's tables on every state, hand-worked positions, either side."""
from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from narrow_road.agents.rule_based import RULES, STUDY_TABLES, RulePolicy
from narrow_road.grid.rules import (ADVANCE, AGENT, DOWN, HUMAN, NONE, STAY, UP, GridConfig, parse_action,
                                    parse_cell)
from narrow_road.grid.states import parse_table_key
from narrow_road.policy import Observation

CFG = GridConfig()


def obs_of(cfg, side, me, other, me_prev=None, other_prev=None):
    me, other = np.atleast_1d(me), np.atleast_1d(other)
    mp = np.full_like(me, NONE) if me_prev is None else np.atleast_1d(me_prev)
    op = np.full_like(other, NONE) if other_prev is None else np.atleast_1d(other_prev)
    B = len(me)
    return Observation(cfg, side, me, other, mp, op, np.zeros(B, np.int64), np.ones(B, bool))


def agent_act(name, agent, human, agent_prev=None, human_prev=None, cfg=CFG):
    c = lambda x: parse_cell(cfg, x) if isinstance(x, str) else x  # noqa: E731
    o = obs_of(cfg, AGENT, c(agent), c(human), None if agent_prev is None else c(agent_prev),
               None if human_prev is None else c(human_prev))
    return int(RulePolicy(name).act(o, None)[0])


@pytest.mark.parametrize("name", sorted(RULES))
def test_rule_equals_study_table_on_every_state(study_export, name):
    tables = json.loads(study_export.read_text())
    tab = tables[STUDY_TABLES[name]]
    assert len(tab) == 601
    keys = list(tab)
    s = np.array([parse_table_key(CFG, k) for k in keys])
    o = Observation(CFG, AGENT, s[:, 0], s[:, 1], s[:, 2], s[:, 3], np.zeros(len(s), np.int64),
                    np.ones(len(s), bool))
    got = RulePolicy(name).act(o, None)
    want = np.array([parse_action(AGENT, tab[k]) for k in keys])
    wrong = [(keys[i], tab[keys[i]], int(got[i])) for i in np.flatnonzero(got != want)]
    assert not wrong, f"{name}: {len(wrong)} states differ from {STUDY_TABLES[name]}, e.g. {wrong[:5]}"


def test_careful_pulls_over_at_d1_and_waits_in_the_bay():
    # human right ahead on the road: pull over
    assert agent_act("careful", "a4", "a3") == DOWN
    # two ahead on the road: the table pulls over too (the Theorem allows stay or down)
    assert agent_act("careful", "a5", "a3") == DOWN
    # far away: advance
    assert agent_act("careful", "a6", "a1") == ADVANCE
    # in the bay with the human one column ahead on the road: wait
    assert agent_act("careful", "b4", "a3", "a4", "a2") == STAY
    # the human directly above on the road: the study's careful still waits
    assert agent_act("careful", "b4", "a4", "b4", "a3") == STAY
    # the human has passed: come back up, then drive on
    assert agent_act("careful", "b4", "a5", "b4", "a4") == UP
    assert agent_act("careful", "a4", "a5", "b4", "a4") == ADVANCE


def test_aggressive_always_advances_or_comes_up():
    for a, h in itertools.product(range(CFG.n_cells), repeat=2):
        if a == h or a == CFG.goal[AGENT]:
            continue
        want = ADVANCE if a < CFG.n else UP
        assert agent_act("aggressive", a, h) == want


def test_semi_aggressive_waits_only_when_the_other_is_in_the_way():
    assert agent_act("semi-aggressive", "a4", "a3") == STAY
    assert agent_act("semi-aggressive", "a4", "a2") == ADVANCE      # d = 2: still drives on
    assert agent_act("semi-aggressive", "a4", "b3") == ADVANCE      # the other pulled over
    assert agent_act("semi-aggressive", "b4", "a4", "a4", "a3") == STAY


def test_semi_careful_waits_on_the_road():
    assert agent_act("semi-careful", "a4", "a3") == DOWN
    assert agent_act("semi-careful", "a5", "a3") == STAY
    assert agent_act("semi-careful", "a4", "b3") == STAY
    assert agent_act("semi-careful", "b4", "b3", "b4", "b3") == UP   # does not wait for a pulled-over other


def mirror(cfg, c):
    c = np.asarray(c)
    return np.where(c < 0, c, (c // cfg.n) * cfg.n + (cfg.n - 1 - c % cfg.n))


@pytest.mark.parametrize("name", sorted(RULES))
def test_rules_are_side_relative(name):
    """A rule playing the human on the mirrored board does what it does as the agent."""
    cells = np.arange(CFG.n_cells)
    a, h = (x.ravel() for x in np.meshgrid(cells, cells))
    keep = a != h
    a, h = a[keep], h[keep]
    as_agent = RulePolicy(name).act(obs_of(CFG, AGENT, a, h), None)
    as_human = RulePolicy(name).act(obs_of(CFG, HUMAN, mirror(CFG, a), mirror(CFG, h)), None)
    np.testing.assert_array_equal(as_agent, as_human)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(3, 9), data=st.data())
def test_rules_only_choose_legal_actions(n, data):
    bays = data.draw(st.one_of(st.none(), st.sets(st.integers(1, n)).map(lambda s: tuple(sorted(s)))))
    cfg = GridConfig(n=n, bays=bays)
    cells = np.flatnonzero(cfg.exists)
    side = data.draw(st.sampled_from([AGENT, HUMAN]))
    me = np.array(data.draw(st.lists(st.sampled_from(cells.tolist()), min_size=1, max_size=20)))
    other = np.array([data.draw(st.sampled_from(cells.tolist())) for _ in me])
    o = obs_of(cfg, side, me, other)
    for name in RULES:
        a = RulePolicy(name).act(o, None)
        assert cfg.legal[side, me, a].all(), (name, me, other, a)
        p = RulePolicy(name).action_probs(o)
        np.testing.assert_array_equal(p.argmax(axis=1), a)


def test_unknown_rule_names_the_valid_ones():
    with pytest.raises(ValueError, match="careful"):
        RulePolicy("reckless")


@pytest.mark.parametrize("side", [AGENT, HUMAN])
def test_rules_equal_the_loaded_tables_on_every_reachable_state(study_export, side):
    """Through the DATA team's TablePolicy (mirrored for the human side), on every state the game
    can reach (the equilibria game graph), parked agent included for the human side."""
    from narrow_road.equilibria import game_graph
    from narrow_road.registry import make_agent

    g = game_graph(CFG)
    o = g.observation(side)
    keep = ~g.home if side == AGENT else np.ones(g.n, bool)
    for name, tname in STUDY_TABLES.items():
        tp = make_agent(f"table:{study_export}#{tname}", CFG)
        tp.reset(CFG, side, g.n, np.random.default_rng(0))
        got, want = RulePolicy(name).act(o, None), tp.act(o)
        assert (got == want)[keep].all(), (name, side, [g.key(i) for i in np.flatnonzero((got != want) & keep)[:5]])
