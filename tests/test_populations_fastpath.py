"""The batch-1 fast path of populations and players draws the same participants and plays the same moves.

``Population.reset(..., batch=1)`` draws through scalar Generator calls and the participant plays through
``players.OneGame`` (plain floats); ``Population.fastpath = False`` forces the batched path.  Every test
runs both from the same seed and compares participants, probabilities, actions and the generator's state.
"""
from __future__ import annotations

import copy

import numpy as np
import pytest

from narrow_road.humans.players import TYPES, NotFast, sample_param
from narrow_road.humans.populations import Population, _scalar_draw, named, population_names
from narrow_road.grid.rules import AGENT, HUMAN, GridConfig
from narrow_road.grid.states import state_index
from narrow_road.policy import Observation
from _grid_env_play import random_play_log

CFG = GridConfig()


def _state(rng_bits):
    return rng_bits.bit_generator.state["state"]


def _obs(cfg, side, me, other, mp, op, t):
    return Observation(cfg, side, np.array([me]), np.array([other]), np.array([mp]), np.array([op]),
                       np.array([t]), np.ones(1, bool))


def _walk(pop: Population, fast: bool, side: int, seed: int, steps: int, cfg=CFG, ep_len: int = 12,
          probe_every: int = 3, materialise_at=None):
    """Random games of ``ep_len`` steps over existing cells (some steps repeat the state, so memos hit):
    the participants, every action, every ``probe_every``-th distribution and the rng state at the end.
    (Reading the participants builds the batched state, so it is done at each game's end, or mid-game
    at ``materialise_at``.)"""
    pop = copy.deepcopy(pop)
    pop.fastpath = fast
    rng = np.random.default_rng(seed)           # the policy's generator (participants and moves)
    world = np.random.default_rng(seed + 10_000)  # the states visited
    cells = np.flatnonzero(cfg.exists)
    parts, acts, probs = [], [], []
    t = ep_len
    for i in range(steps):
        if t == ep_len:
            if i:
                parts.append(pop.participant_params())  # at the game's end (this builds the batched state)
            pop.reset(cfg, side, 1, rng)
            assert (pop._one is not None) == fast   # the path under test is the one in use
            held = pop.act_index                    # as GridRoadEnv holds it for the episode
            t, mp, op = 0, -1, -1
            me, other = int(world.choice(cells)), int(world.choice(cells))
        obs = _obs(cfg, side, me, other, mp, op, t)
        if i % probe_every == 0:
            probs.append(pop.action_probs(obs)[0])
        if materialise_at is not None and t == materialise_at:
            parts.append(pop.participant_params())     # builds the batched state mid-game
        if i % 2:
            a = pop.act(obs, rng)
            assert a.shape == (1,) and a.dtype == np.int64
            acts.append(int(a[0]))
        else:                                       # by state index, through the handle held since reset
            ag, hu, agp, hup = (me, other, mp, op) if side == AGENT else (other, me, op, mp)
            acts.append(held(int(state_index(cfg, ag, hu, agp, hup, velocity=True)), t, rng))
        if world.random() >= 0.25:                 # else: both stay (the same state with prev = current)
            mp, op = me, other
            me, other = int(world.choice(cells)), int(world.choice(cells))
        else:
            mp, op = me, other
        t += 1
    return parts, acts, np.array(probs), _state(rng)


def _same(a, b):
    pa, aa, qa, sa = a
    pb, ab, qb, sb = b
    assert pa == pb                              # participants: component, type, every parameter value
    assert aa == ab                              # every action
    assert np.allclose(qa, qb, rtol=0, atol=1e-12)
    assert sa == sb                              # the generator was advanced identically


@pytest.mark.parametrize("side", [HUMAN, AGENT])
@pytest.mark.parametrize("name", population_names())
def test_shipped_populations_fast_equals_general(name, side):
    pop = named(name)
    for seed in (0, 1, 2):
        fast = _walk(pop, True, side, seed, 600)
        _same(fast, _walk(pop, False, side, seed, 600))
        assert len(set(fast[1])) >= 3          # the walk exercises several moves


def _broad(cls):
    """A component of type ``cls`` with every parameter spread over (and past) its bounds."""
    params = {}
    for p in cls.params():
        if p.integer:
            params[p.name] = {"choice": list(range(int(p.lo), int(p.hi) + 1))}
        elif p.name == "eps":
            params[p.name] = {"uniform": [0.0, 0.3]}
        else:
            params[p.name] = {"uniform": [p.lo - 0.1 * (p.hi - p.lo), p.hi + 0.1 * (p.hi - p.lo)]}
    return params


@pytest.mark.parametrize("type_name", list(TYPES))
def test_every_player_type_fast_equals_general(type_name):
    pop = Population([{"type": type_name, "params": _broad(TYPES[type_name])}], name=type_name)
    for side, seed in ((HUMAN, 3), (AGENT, 4)):
        _same(_walk(pop, True, side, seed, 700, ep_len=25), _walk(pop, False, side, seed, 700, ep_len=25))


@pytest.mark.parametrize("type_name", ["pusher", "tom", "reactive"])
def test_batched_state_built_mid_game_continues_identically(type_name):
    """participant_params() mid-game builds the players' arrays with the internal state (standoff,
    belief) accumulated by the scalar path; the batched path then plays on exactly as it would have."""
    pop = Population([{"type": type_name, "params": _broad(TYPES[type_name])}])
    fast = _walk(pop, True, HUMAN, 5, 600, ep_len=20, materialise_at=9)
    _same(fast, _walk(pop, False, HUMAN, 5, 600, ep_len=20, materialise_at=9))


def test_internal_state_of_scalar_path_matches_batched_arrays():
    rng_f, rng_g = np.random.default_rng(8), np.random.default_rng(8)
    world = np.random.default_rng(9)
    for type_name, attr in (("pusher", "standoff"), ("tom", "logit")):
        pop_f = Population([{"type": type_name, "params": _broad(TYPES[type_name])}])
        pop_g = copy.deepcopy(pop_f)
        pop_g.fastpath = False
        cells = np.flatnonzero(CFG.exists)
        for _ in range(20):
            pop_f.reset(CFG, HUMAN, 1, rng_f)
            pop_g.reset(CFG, HUMAN, 1, rng_g)
            me, other, mp, op = int(CFG.start[1]), int(CFG.start[0]), -1, -1
            for t in range(15):
                o = _obs(CFG, HUMAN, me, other, mp, op, t)
                assert pop_f.act(o, rng_f)[0] == pop_g.act(o, rng_g)[0]
                mp, op, me, other = me, other, int(world.choice(cells)), int(world.choice(cells))
            state_f = pop_f._one.state()[attr]
            pop_f.participant_params()                 # materialise
            assert getattr(pop_f._players[type_name], attr)[0] == state_f
            assert getattr(pop_g._players[type_name], attr)[0] == state_f


DISTS = [3.0, {"fixed": 0.2}, {"uniform": [0.5, 4.0]}, {"uniform": [-1.0, 9.0]}, {"uniform": [0.3, 1.0]},
         {"uniform": [2.0, 2.0]}, {"beta": [2, 8]}, {"beta": [0.5, 0.5]}, {"normal": [2.0, 3.0]},
         {"normal": [1.0, 0.0]}, {"choice": [0.5, 1.5, 9.0]}, {"choice": [1, 2, 3], "p": [0.2, 0.5, 0.3]},
         {"choice": [0.25, 0.75], "p": [3, 1]}]


@pytest.mark.parametrize("dist", DISTS, ids=str)
@pytest.mark.parametrize("integer", [False, True])
def test_scalar_draw_equals_sample_param(dist, integer):
    from narrow_road.humans.players import Param
    p = Param("x", 0.0, 6.0, 1.0, integer=integer)
    draw = _scalar_draw(dist, p)
    for seed in range(300):
        r1, r2 = np.random.default_rng(seed), np.random.default_rng(seed)
        v = draw(r1)
        ref = sample_param(dist, p, 1, r2)
        assert isinstance(v, float) and v == ref[0]
        assert _state(r1) == _state(r2)            # the same generator consumption
        assert r1.random() == r2.random()


def test_bad_distributions_still_raise_the_general_errors():
    from narrow_road.humans.players import PlayerSpecError
    for params in ({"reach": {"gamma": [1, 2]}}, {"reach": {"uniform": 3}}, {"reach": {"normal": [1, -1]}},
                   {"reach": {"beta": [0, 1]}}, {"reach": {"uniform": [5.0, 1.0]}},
                   {"reach": {"choice": [1, 2], "p": [1]}}):
        with pytest.raises(PlayerSpecError, match="reach"):      # refused at the door, before any play
            Population([{"type": "yielder", "params": params}]).reset(CFG, HUMAN, 1, np.random.default_rng(0))


def test_a_state_the_scalar_path_declines_is_played_by_the_batched_path():
    """A cell that does not exist (no legal move): NotFast, and the move comes from the batched code."""
    cfg = GridConfig(n=6, bays=(2, 4))
    ghost = int(np.flatnonzero(~cfg.exists)[0])
    pop = Population([{"type": "level-k", "params": {"k": 1}}])
    ref = copy.deepcopy(pop)
    ref.fastpath = False
    rng_f, rng_g = np.random.default_rng(1), np.random.default_rng(1)
    pop.reset(cfg, HUMAN, 1, rng_f)
    ref.reset(cfg, HUMAN, 1, rng_g)
    j = int(state_index(cfg, 0, ghost, -1, -1, velocity=True))
    with pytest.raises(NotFast):
        pop._one.probs(j, 0)
    with np.errstate(all="ignore"):
        a = pop.act_index(j, 0, rng_f)
        b = ref.act_index(j, 0, rng_g)
    assert a == b and pop._one is None and _state(rng_f) == _state(rng_g)


def _episodes(env, seed: int, episodes: int) -> list:
    return random_play_log(env, seed, episodes)


def test_gridroad_mixed_humans_episodes_identical_with_and_without_the_fast_path():
    from narrow_road.rl.grid_env import GridRoadEnv
    fast, slow = GridRoadEnv(humans="mixed"), GridRoadEnv(humans="mixed")
    assert fast.humans_spec == "mixed" and isinstance(fast.human_policy, Population)
    slow.human_policy.fastpath = False
    assert _episodes(fast, 11, 250) == _episodes(slow, 11, 250)
    assert fast.human_policy._one is not None          # the fast path was in use ...
    assert slow.human_policy._one is None              # ... and the other env did not use it
    for name in ("study-fit", "assertive"):
        f, s = GridRoadEnv(humans=name), GridRoadEnv(humans=name)
        s.human_policy.fastpath = False
        assert _episodes(f, 3, 80) == _episodes(s, 3, 80)


def test_gridroad_vector_env_identical_with_and_without_the_fast_path():
    from narrow_road.rl.grid_vector import GridRoadVectorEnv
    slow_pop = named("mixed")
    slow_pop.fastpath = False
    out = []
    for humans in ("mixed", slow_pop):
        venv = GridRoadVectorEnv(4, humans=humans)
        rng = np.random.default_rng(0)
        obs, info = venv.reset(seed=5)
        rec = [obs.tolist()]
        for _ in range(300):
            m = info["action_mask"]
            a = np.array([int(rng.choice(np.flatnonzero(row))) for row in m])
            obs, r, te, tr, info = venv.step(a)
            rec.append((obs.tolist(), r.tolist(), te.tolist(), tr.tolist(), info["outcome"].tolist()))
        out.append(rec)
    assert out[0] == out[1]


def test_pickle_and_deepcopy_mid_game_continue_identically():
    import pickle
    ref = named("mixed")
    ref.fastpath = False
    for seed in range(6):
        pops = [named("mixed"), copy.deepcopy(ref)]
        rngs = [np.random.default_rng(seed), np.random.default_rng(seed)]
        for pop, rng in zip(pops, rngs):
            pop.reset(CFG, HUMAN, 1, rng)
        me, other, mp, op = int(CFG.start[1]), int(CFG.start[0]), -1, -1
        world = np.random.default_rng(seed + 50)
        cells = np.flatnonzero(CFG.exists)
        for t in range(14):
            if t == 5:
                pops[0] = pickle.loads(pickle.dumps(pops[0]))
            if t == 9:
                pops[0] = copy.deepcopy(pops[0])
            o = _obs(CFG, HUMAN, me, other, mp, op, t)
            a = [int(p.act(o, r)[0]) for p, r in zip(pops, rngs)]
            assert a[0] == a[1]
            mp, op, me, other = me, other, int(world.choice(cells)), int(world.choice(cells))
        assert pops[0].participant_params() == pops[1].participant_params()
        pops[0].reset(CFG, HUMAN, 1, rngs[0])          # the fast path is rebuilt after unpickling
        assert pops[0]._one is not None


@pytest.mark.parametrize("name", population_names())
def test_current_participant_on_the_fast_path_equals_the_batched_one(name):
    for seed in range(6):
        fast, slow = named(name), named(name)
        slow.fastpath = False
        cfg = GridConfig()
        fast.reset(cfg, HUMAN, 1, np.random.default_rng(seed))
        slow.reset(cfg, HUMAN, 1, np.random.default_rng(seed))
        assert fast._one is not None
        got = fast.current_participant()
        assert got == slow.participant_params()[0] == slow.current_participant()
        if got["type"] != "uniform":
            assert fast._one is not None        # reading it did not leave the fast path
