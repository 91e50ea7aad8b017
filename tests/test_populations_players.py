"""Scripted player types: behaviour on hand-made positions, exact probabilities, either side, speed."""
from __future__ import annotations


import numpy as np
import pytest

from narrow_road.humans.players import TYPES, LevelK, Pusher, Reactive, TheoryOfMind, Yielder, make_player
from narrow_road.grid.rules import ADVANCE, AGENT, DOWN, HUMAN, NONE, STAY, UP, GridConfig
from narrow_road.policy import Observation

CFG = GridConfig()


def cell(name: str) -> int:
    from narrow_road.grid.rules import parse_cell
    return NONE if name == "-" else parse_cell(CFG, name)


def obs(side, me, other, me_prev="-", other_prev="-", t=0, cfg=CFG):
    arr = lambda x: np.atleast_1d(np.asarray([cell(v) for v in np.atleast_1d(x)], np.int64))  # noqa: E731
    me, other = arr(me), arr(other)
    B = len(me)
    mp, op = np.broadcast_to(arr(me_prev), (B,)), np.broadcast_to(arr(other_prev), (B,))
    return Observation(cfg, side, me, other, mp, op, np.full(B, t, np.int64), np.ones(B, bool))


def player(cls, side=HUMAN, batch=1, **params):
    p = cls()
    p.reset(CFG, side, batch, None, params={k.name: params.get(k.name, k.default) for k in cls.params()})
    return p


# ---- behaviour on hand-made positions ----------------------------------------------------

def test_yielder_pulls_over_within_reach_and_drives_on_otherwise():
    y = player(Yielder, reach=2.5, hesitation=0.0, eps=0.0)
    assert y.action_probs(obs(HUMAN, "a2", "a4"))[0, DOWN] > 0.99        # gap 2 <= reach
    y = player(Yielder, reach=2.5, hesitation=0.0, eps=0.0)
    assert y.action_probs(obs(HUMAN, "a2", "a6"))[0, ADVANCE] > 0.99     # gap 4 > reach
    # hesitation: holds instead of pulling over
    y = player(Yielder, reach=2.5, hesitation=1.0, eps=0.0)
    assert y.action_probs(obs(HUMAN, "a2", "a4"))[0, STAY] > 0.99
    # in the bay it waits while the other is still ahead on the road, and comes up once passed
    y = player(Yielder, reach=2.5, hesitation=0.0, eps=0.0)
    assert y.action_probs(obs(HUMAN, "b2", "a3"))[0, STAY] > 0.99
    y = player(Yielder, reach=2.5, hesitation=0.0, eps=0.0)
    assert y.action_probs(obs(HUMAN, "b3", "a2"))[0, UP] > 0.99


def test_yielder_on_the_agent_side():
    y = player(Yielder, side=AGENT, reach=2.5, hesitation=0.0, eps=0.0)
    assert y.action_probs(obs(AGENT, "a5", "a3"))[0, DOWN] > 0.99        # human two columns ahead (left)
    y = player(Yielder, side=AGENT, reach=2.5, hesitation=0.0, eps=0.0)
    assert y.action_probs(obs(AGENT, "a6", "a1"))[0, ADVANCE] > 0.99


def test_pusher_holds_then_yields_after_patience():
    p = player(Pusher, patience=2, eps=0.0)
    # far apart: advances
    assert p.action_probs(obs(HUMAN, "a1", "a6"))[0, ADVANCE] > 0.99
    # face to face at gap 1, both standing: holds for `patience` standoff steps, then pulls over
    got = []
    for t in range(1, 5):
        got.append(p.action_probs(obs(HUMAN, "a3", "a4", "a3", "a4", t=t))[0])
    assert got[0][STAY] > 0.95                                  # 1 standoff step seen < patience 2
    assert got[1][DOWN] > 0.95 and got[3][DOWN] > 0.99          # 2, 4 steps seen >= patience
    assert p.standoff[0] == 4


def test_pusher_with_more_patience_holds_longer():
    quick, slow = player(Pusher, patience=0.0, eps=0.0), player(Pusher, patience=5.0, eps=0.0)
    for t in range(1, 3):
        o = obs(HUMAN, "a3", "a4", "a3", "a4", t=t)
        pq, ps = quick.action_probs(o)[0], slow.action_probs(o)[0]
    assert pq[DOWN] > 0.99 and ps[STAY] > 0.99


def test_reactive_mirrors_the_others_last_move():
    r = player(Reactive, mirror=1.0, p_go=0.5, eps=0.0)
    # the agent advanced a6 -> a5: the human advances
    assert r.action_probs(obs(HUMAN, "a1", "a5", "a1", "a6", t=1))[0, ADVANCE] > 0.999
    r = player(Reactive, mirror=1.0, p_go=0.5, eps=0.0)
    # the agent stayed on a5: the human stays
    assert r.action_probs(obs(HUMAN, "a2", "a5", "a2", "a5", t=2))[0, STAY] > 0.999
    # first move: p_go decides
    r = player(Reactive, mirror=1.0, p_go=0.3, eps=0.0)
    p = r.action_probs(obs(HUMAN, "a1", "a6"))[0]
    assert p[ADVANCE] == pytest.approx(0.3) and p[DOWN] == pytest.approx(0.7)


def test_tom_belief_moves_the_right_way():
    def belief_after(other_prev, other, me_prev="a1", me="a2"):
        m = player(TheoryOfMind, prior=0.5, temp=5.0, eps=0.0)
        m.action_probs(obs(HUMAN, me_prev, other_prev, t=0))
        m.action_probs(obs(HUMAN, me, other, me_prev, other_prev, t=1))
        return float(m.belief[0])
    assert belief_after("a6", "a5") < 0.5          # the other advanced: less likely to yield
    assert belief_after("a5", "a5") > 0.5          # the other waited
    assert belief_after("a5", "b5") > 0.5 + 0.3    # the other pulled over
    # a second advance lowers it further
    m = player(TheoryOfMind, prior=0.5, temp=5.0, eps=0.0)
    m.action_probs(obs(HUMAN, "a1", "a6", t=0))
    m.action_probs(obs(HUMAN, "a1", "a5", "a1", "a6", t=1))
    b1 = float(m.belief[0])
    m.action_probs(obs(HUMAN, "a1", "a4", "a1", "a5", t=2))
    assert float(m.belief[0]) < b1


def test_tom_best_response_depends_on_belief():
    o = obs(HUMAN, "a2", "a4")
    trusting, wary = player(TheoryOfMind, prior=0.95, temp=2.0, eps=0.0), player(TheoryOfMind, prior=0.05, temp=2.0, eps=0.0)
    pt, pw = trusting.action_probs(o)[0], wary.action_probs(o)[0]
    assert pt[DOWN] < pw[DOWN] and pt[ADVANCE] > pw[ADVANCE]
    # face to face, the wary player pulls over
    near = obs(HUMAN, "a2", "a3")
    assert player(TheoryOfMind, prior=0.05, temp=2.0, eps=0.0).action_probs(near)[0, DOWN] > 0.9
    # with room to spare (gap 3) the trusting player's likeliest move is to drive on
    far = obs(HUMAN, "a2", "a5")
    assert np.argmax(player(TheoryOfMind, prior=0.95, temp=1.0, eps=0.0).action_probs(far)[0]) == ADVANCE
    # a hotter temperature is closer to uniform over the intents
    hot = player(TheoryOfMind, prior=0.05, temp=100.0, eps=0.0).action_probs(o)[0]
    assert hot[DOWN] < pw[DOWN] and hot[ADVANCE] > pw[ADVANCE]


def test_level_k():
    o = obs(HUMAN, "a2", "a3")
    # level 0 with l0_go = 1 always goes; level 1 against such a level 0 pulls over face to face
    assert player(LevelK, k=0, l0_go=1.0, eps=0.0).action_probs(o)[0, ADVANCE] == pytest.approx(1.0)
    assert player(LevelK, k=1, l0_go=1.0, temp=0.25, eps=0.0).action_probs(o)[0, DOWN] > 0.99
    # level 2 expects the other (level 1) to pull over, so it goes
    assert player(LevelK, k=2, l0_go=1.0, temp=0.25, eps=0.0).action_probs(o)[0, ADVANCE] > 0.95
    # level 3 expects a level 2 who goes: pulls over again
    assert player(LevelK, k=3, l0_go=1.0, temp=0.25, eps=0.0).action_probs(o)[0, DOWN] > 0.95
    # level 0 with l0_go = 0 is uniform over the legal moves
    p0 = player(LevelK, k=0, l0_go=0.0, eps=0.0).action_probs(o)[0]
    assert np.allclose(p0, [1 / 3, 1 / 3, 1 / 3, 0])
    # per-game levels in one batch
    lk = player(LevelK, batch=2, k=np.array([1, 2]), l0_go=1.0, temp=0.25, eps=0.0)
    p = lk.action_probs(obs(HUMAN, ["a2", "a2"], ["a3", "a3"]))
    assert p[0, DOWN] > 0.99 and p[1, ADVANCE] > 0.95


# ---- exact probabilities -----------------------------------------------------------------

def _random_batch(rng, cfg, side, B):
    """Random positions (distinct cells), random previous cells (or NONE), random step."""
    cells = np.flatnonzero(cfg.exists)
    me = rng.choice(cells, B)
    other = rng.choice(cells, B)
    other = np.where(other == me, (me + 1) % cfg.n_cells, other)
    other = np.where(cfg.exists[other], other, other - cfg.n)
    none = rng.random(B) < 0.2
    mp = np.where(none, NONE, rng.choice(cells, B))
    op = np.where(none, NONE, rng.choice(cells, B))
    t = np.where(none, 0, rng.integers(1, 20, B))
    return Observation(cfg, side, me, other, mp, op, t, np.ones(B, bool))


def _random_params(cls, rng, B):
    out = {}
    for p in cls.params():
        v = rng.uniform(p.lo, p.hi, B)
        out[p.name] = np.round(v) if p.integer else v
    return out


@pytest.mark.parametrize("type_name", list(TYPES))
@pytest.mark.parametrize("cfg", [CFG, GridConfig(n=8, bays=(2, 5, 7))], ids=["paper", "bays"])
def test_action_probs_is_a_distribution_on_the_legal_moves(type_name, cfg):
    rng = np.random.default_rng(1)
    for side in (AGENT, HUMAN):
        B = 3000
        pl = make_player(type_name)
        pl.reset(cfg, side, B, None, params=_random_params(type(pl), rng, B))
        for _ in range(3):
            o = _random_batch(rng, cfg, side, B)
            p = pl.action_probs(o)
            assert np.all(p >= 0) and np.allclose(p.sum(axis=1), 1.0)
            assert np.all(p[~o.legal] == 0.0)
            a = pl.act(o, rng)
            assert o.legal[np.arange(B), a].all()


def _mirror(cfg, c):
    c = np.asarray(c)
    return np.where(c < 0, c, (c // cfg.n) * cfg.n + (cfg.n - 1 - c % cfg.n))


@pytest.mark.parametrize("type_name", list(TYPES))
def test_players_play_either_side_alike(type_name):
    """The same situation seen from the agent's side (the board mirrored) gets the same probabilities."""
    rng = np.random.default_rng(2)
    B = 2000
    params = _random_params(TYPES[type_name], rng, B)
    o = _random_batch(rng, CFG, HUMAN, B)
    h, a = make_player(type_name), make_player(type_name)
    h.reset(CFG, HUMAN, B, None, params=params)
    a.reset(CFG, AGENT, B, None, params=params)
    om = Observation(CFG, AGENT, _mirror(CFG, o.me), _mirror(CFG, o.other), _mirror(CFG, o.me_prev),
                     _mirror(CFG, o.other_prev), o.t, o.active)
    assert np.allclose(h.action_probs(o), a.action_probs(om))


@pytest.mark.parametrize("type_name", ["pusher", "tom", "yielder"])
def test_act_samples_from_action_probs(type_name):
    rng = np.random.default_rng(3)
    B = 40000
    pl = make_player(type_name)
    pl.reset(CFG, HUMAN, B, None, params={p.name: p.default for p in pl.params()} | {"eps": 0.3})
    o = obs(HUMAN, ["a2"] * B, ["a4"] * B)
    p = pl.action_probs(o)[0]
    freq = np.bincount(pl.act(o, rng), minlength=4) / B
    assert np.allclose(freq, p, atol=4 * np.sqrt(0.25 / B))


def test_state_updates_once_per_step():
    """Calling action_probs (or act) twice on one observation does not fold the step in twice."""
    m = player(TheoryOfMind, prior=0.5, temp=5.0)
    m.action_probs(obs(HUMAN, "a1", "a6", t=0))
    o = obs(HUMAN, "a1", "a5", "a1", "a6", t=1)
    p1 = m.action_probs(o)
    b1 = m.belief.copy()
    m.act(o, np.random.default_rng(0))
    assert np.array_equal(m.belief, b1) and np.allclose(m.action_probs(o), p1)


def test_bad_parameters_are_named():
    with pytest.raises(ValueError, match="reech"):
        Yielder(reech=2)
    with pytest.raises(ValueError, match="unknown player type"):
        make_player("bully")


def test_act_is_vectorised():
    """The batched act makes the same number of Python calls for 20,000 games as for 100 (a per-episode
    loop would make thousands more): counted with a profile hook, not timed, so a loaded machine cannot
    fail it."""
    import sys

    def python_calls(name, B):
        rng = np.random.default_rng(4)
        o = _random_batch(rng, CFG, HUMAN, B)
        pl = make_player(name)
        pl.reset(CFG, HUMAN, B, None, params=_random_params(TYPES[name], rng, B))
        n = [0]

        def hook(frame, event, arg):
            n[0] += event == "call"
        sys.setprofile(hook)
        try:
            pl.act(o, rng)
        finally:
            sys.setprofile(None)
        return n[0]

    for name in TYPES:
        python_calls(name, 10)      # warm: lazy imports and caches filled on a first call
        small, big = python_calls(name, 100), python_calls(name, 20_000)
        assert 0 < big <= small, (name, small, big)