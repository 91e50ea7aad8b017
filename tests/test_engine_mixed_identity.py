"""The per-velocity-state tables of the scripted players (players.state_tables / TabFeatures, used by
Population.act) play exactly the games of the reference path (Features computed from the observation):
the same facts, the same probabilities, the same draws, the same episodes."""
from __future__ import annotations

import numpy as np
import pytest

from narrow_road.experiments.engine import run_episodes
from narrow_road.humans.players import (STATE_FACTS, TYPES, Features, LevelK, TabFeatures, make_player,
                                             state_tables)
from narrow_road.humans.populations import named
from narrow_road.grid.rules import AGENT, HUMAN, GridConfig
from narrow_road.grid.states import decode_index, n_states, state_index
from narrow_road.policy import Observation

CFG = GridConfig()


def _random_states(cfg, n, rng):
    """``n`` valid velocity states (any cells, previous cells NONE or any cell) and their indices."""
    c = cfg.n_cells
    a, h = rng.integers(0, c, n), rng.integers(0, c, n)
    ap, hp = rng.integers(-1, c, n), rng.integers(-1, c, n)
    return a, h, ap, hp, state_index(cfg, a, h, ap, hp, velocity=True)


def _obs(cfg, side, a, h, ap, hp, t):
    me, other, mp, op = (a, h, ap, hp) if side == AGENT else (h, a, hp, ap)
    return Observation(cfg, side, me, other, mp, op, t, np.ones(len(a), bool))


@pytest.mark.parametrize("side", [AGENT, HUMAN])
def test_state_tables_hold_the_features_of_every_state(side):
    tab = state_tables(CFG, side)
    assert len(tab["in_way"]) == n_states(CFG, velocity=True)
    rng = np.random.default_rng(3)
    a, h, ap, hp, j = _random_states(CFG, 5000, rng)
    f = Features(_obs(CFG, side, a, h, ap, hp, np.zeros(len(a), np.int64)))
    tf = TabFeatures(tab, j)
    for name in STATE_FACTS:
        want, got = getattr(f, name), getattr(tf, name)
        assert got.dtype == want.dtype, name
        assert np.array_equal(got, want), name
    # the decoded index is the state itself
    back = decode_index(CFG, j, velocity=True)
    assert all(np.array_equal(x, y) for x, y in zip(back, (a, h, ap, hp)))
    with pytest.raises(AttributeError):
        tf.no_such_fact


def test_tabfeatures_subset_is_the_subset():
    tab = state_tables(CFG, HUMAN)
    j = np.array([5, 17, 400, 9000, 17])
    sub = TabFeatures(tab, j).subset(np.array([1, 4, 2]))
    assert np.array_equal(sub.gap, tab["gap"][[17, 17, 400]])


@pytest.mark.parametrize("type_name", sorted(TYPES))
def test_player_act_on_tables_equals_act_on_observations(type_name):
    """Along random trajectories (states and steps): same probabilities, same actions, same rng use."""
    tab = state_tables(CFG, HUMAN)
    B = 600
    ref, fast = make_player(type_name), make_player(type_name)
    rng_p = np.random.default_rng(11)
    ref.reset(CFG, HUMAN, B, rng_p)
    fast.reset(CFG, HUMAN, B, None, params={k: v.copy() for k, v in ref.p.items()})
    r1, r2 = np.random.default_rng(5), np.random.default_rng(5)
    srng = np.random.default_rng(7)
    t = np.zeros(B, np.int64)
    for _ in range(12):
        a, h, ap, hp, j = _random_states(CFG, B, srng)
        t = t + (srng.random(B) < 0.8)           # some games do not move on (no state update)
        obs = _obs(CFG, HUMAN, a, h, ap, hp, t)
        act_ref = ref.act(obs, r1)
        act_fast = fast.act_tab(TabFeatures(tab, j), t, r2)
        assert np.array_equal(act_ref, act_fast)
        for name in ref.STATE:
            assert np.array_equal(getattr(ref, name), getattr(fast, name))
        assert np.array_equal(ref.action_probs(obs), fast._probs(obs, TabFeatures(tab, j)))
    assert r1.random() == r2.random()


def test_levelk_chain_is_the_recursion():
    tab = state_tables(CFG, HUMAN)
    rng = np.random.default_rng(2)
    *_, j = _random_states(CFG, 3000, rng)
    f = TabFeatures(tab, j)
    l0, temp = rng.random(len(j)), rng.uniform(0.5, 30, len(j))
    ks = rng.integers(1, 5, len(j))
    _, ot = LevelK._level_go(CFG, f, {"l0_go": l0, "temp": temp}, int(ks.max()) - 1)
    assert np.array_equal(LevelK._chain_go(CFG, f, l0, temp, ks), ot[ks - 1, np.arange(len(j))])


@pytest.mark.parametrize("cfg", [CFG, GridConfig(n=3), GridConfig(n=7, bays=(2, 5)), GridConfig(n=5, bays=())])
@pytest.mark.parametrize("side", [AGENT, HUMAN])
def test_state_tables_are_the_facts_of_every_decoded_state_bit_for_bit(cfg, side):
    """state_tables builds the states in index order without decode_index and the current-cell facts on the
    (agent, human) pairs alone: every table equals the facts computed over decode_index(0..n-1) - values,
    dtypes, shapes, contiguity."""
    from narrow_road.humans.players import STANDOFF_GAP, _TOM_LLR, intents_to_actions
    tab = state_tables(cfg, side)
    n = n_states(cfg, velocity=True)
    a, h, ap, hp = decode_index(cfg, np.arange(n, dtype=np.int64), velocity=True)
    f = Features(_obs(cfg, side, a, h, ap, hp, np.zeros(n, np.int64)))
    want = {name: np.ascontiguousarray(getattr(f, name)) for name in STATE_FACTS}
    want["go"] = intents_to_actions(np.broadcast_to(np.array([1.0, 0.0, 0.0]), (n, 3)), f.on_road, f.can_down,
                                    f.can_advance)
    want["legal_uniform_T"] = np.ascontiguousarray(want["legal_uniform"].T)
    want["go_T"] = np.ascontiguousarray(want["go"].T)
    want["standoff_step"] = f.prev_in_way & (f.prev_gap <= STANDOFF_GAP)
    want["tom_llr"] = np.where(f.prev_in_way & (f.other_move >= 0), _TOM_LLR[np.maximum(f.other_move, 0)], 0.0)
    assert set(tab) == set(want)
    for name, w in want.items():
        got = tab[name]
        assert got.dtype == w.dtype and got.shape == w.shape and got.flags.c_contiguous, name
        assert np.array_equal(got, w), name
        assert not got.flags.writeable, name


def _agent():
    from narrow_road.agents.table import TablePolicy, table_from_policy
    from narrow_road.registry import make_agent
    return TablePolicy(CFG, table_from_policy(make_agent("careful", CFG), CFG), name="careful-table")


def _episodes(res):
    e = res.episodes
    return [e.agent_score, e.human_score, e.outcome, e.steps, e.first, e.agent_home_t]


@pytest.mark.parametrize("pop", ["mixed", "study-fit", "cautious", "assertive"])
def test_population_plays_the_same_episodes_with_and_without_tables(pop):
    agent = _agent()
    for seed, n, compact in ((0, 4000, True), (1, 2500, False), (2, 1, True)):
        fast, ref = named(pop), named(pop)
        ref.state_tables = False
        ref.fastpath = fast.fastpath = False       # batches of one through the batched path too
        r_fast = run_episodes(CFG, agent, fast, n, seed=seed, record=False, compact=compact)
        r_ref = run_episodes(CFG, agent, ref, n, seed=seed, record=False, compact=compact)
        assert fast._tab is not None and getattr(ref, "_tab", None) is None   # the two paths did play
        for x, y in zip(_episodes(r_fast), _episodes(r_ref)):
            assert x.dtype == y.dtype and np.array_equal(x, y), (pop, seed)


def test_recorded_games_are_the_same_with_and_without_tables():
    fast, ref = named("mixed"), named("mixed")
    ref.state_tables = False
    d1 = run_episodes(CFG, _agent(), fast, 300, seed=4, record=True).dataset
    d2 = run_episodes(CFG, _agent(), ref, 300, seed=4, record=True).dataset
    assert len(d1) == len(d2) == 300
    for g1, g2 in zip(d1, d2):
        for name in ("agent_cells", "human_cells", "agent_actions", "human_actions"):
            assert np.array_equal(getattr(g1, name), getattr(g2, name)), (g1.game_id, name)
        assert (g1.agent_score, g1.human_score, g1.outcome, g1.extra) == \
            (g2.agent_score, g2.human_score, g2.outcome, g2.extra)
    assert [p["type"] for p in fast.participant_types()] == [p["type"] for p in ref.participant_types()]


def test_positions_outside_the_tables_fall_back_to_the_observation_path():
    pop = named("mixed")
    pop.fastpath = False
    pop.reset(CFG, HUMAN, 50, np.random.default_rng(0))
    a = np.full(50, 0, np.int32)                  # not int64: the index is not taken, the reference path plays
    obs = _obs(CFG, HUMAN, a, a + 1, a - 1, a - 1, np.zeros(50, np.int64))
    assert pop._state_index(obs) is None
    assert pop.act(obs, np.random.default_rng(1)).shape == (50,)


@pytest.mark.parametrize("pop", ["mixed", "assertive", "uniform-random"])
def test_one_pass_over_every_type_draws_what_the_calls_per_type_draw(pop):
    """Population.act mixes and draws every type's games in one pass (_act_fused): the same moves as one
    Player.act_tab call per type, and the generator left where those calls leave it, step after step,
    across a compaction and at steps where some games' state does not move on."""
    from narrow_road.humans.populations import Population
    fused, ref = named(pop), named(pop)
    fused.fastpath = ref.fastpath = False
    ref._fused_order = lambda batch: None          # the calls per type (the path before the one pass)
    B = 600
    fused.reset(CFG, HUMAN, B, np.random.default_rng(11))
    ref.reset(CFG, HUMAN, B, np.random.default_rng(11))
    rf, rr = np.random.default_rng(5), np.random.default_rng(5)
    srng = np.random.default_rng(2)
    used = []
    real = Population._act_fused
    fused._act_fused = lambda *a: used.append(1) or real(fused, *a)
    t = np.zeros(B, np.int64)
    for step in range(12):
        a, h, ap, hp, j = _random_states(CFG, len(t), srng)
        obs = _obs(CFG, HUMAN, a, h, ap, hp, t)
        obs.velocity_index = j
        x, y = fused.act(obs, rf), ref.act(obs, rr)
        assert x.dtype == y.dtype == np.int64 and np.array_equal(x, y), (pop, step)
        assert rf.bit_generator.state == rr.bit_generator.state, (pop, step)
        t = t + (srng.random(len(t)) < 0.8)         # some games' step does not move on (their state holds)
        if step == 5:
            keep = np.flatnonzero(srng.random(len(t)) < 0.6)
            fused.compact(keep)
            ref.compact(keep)
            t = t[keep]
    assert len(used) == (0 if len(named(pop)._types) == 1 else 12)


@pytest.mark.parametrize("pop", ["mixed", "assertive"])
def test_a_compaction_keeps_the_fused_arrays_a_rebuild_gives(pop):
    """Population.compact carries the fused step's arrays (order, eps, blocks, which games play intents, the
    level-0 and uniform games) row for row: exactly what _fused_order builds afresh for the kept games."""
    p = named(pop)
    p.fastpath = False
    B = 500
    p.reset(CFG, HUMAN, B, np.random.default_rng(4))
    rng = np.random.default_rng(9)
    for _ in range(3):
        p._fused_order(p.batch)
        keep = np.flatnonzero(rng.random(p.batch) < 0.5)
        p.compact(keep)
        kept = p.__dict__["_fused"][2]
        p.__dict__.pop("_fused")
        fresh = p._fused_order(p.batch)
        for x, y in zip(kept, fresh):
            if isinstance(x, list):          # the blocks: (player, start, end)
                assert [(id(pl), a, b) for pl, a, b in x] == [(id(pl), a, b) for pl, a, b in y]
            elif x is None or y is None:
                assert x is None and y is None
            else:
                assert x.dtype == y.dtype and np.array_equal(x, y)
