"""Populations: reproducible sampling, the mixture, the JSON spec, the registry, compaction."""
from __future__ import annotations

import json

import numpy as np
import pytest

from narrow_road.humans.players import PlayerSpecError
from narrow_road.humans.populations import Population, describe, named, population_names
from narrow_road.grid.rules import AGENT, HUMAN, GridConfig, advance, initial_state
from narrow_road.policy import observe
from narrow_road.registry import SpecError, make_humans

CFG = GridConfig()
TWO = [{"type": "yielder", "weight": 3, "params": {"reach": {"uniform": [1, 3]}, "eps": 0.0}},
       {"type": "pusher", "weight": 1, "params": {"patience": {"choice": [1, 4], "p": [0.5, 0.5]}}}]


def play(pop, seed, B=500, side=HUMAN):
    """Draw participants and play them against an always-advance opponent; return (params, actions)."""
    rng = np.random.default_rng(seed)
    pop.reset(CFG, side, B, rng)
    s = initial_state(CFG, B)
    acts = []
    while not s.done.all():
        a = pop.act(observe(CFG, s, side), rng)
        acts.append(a)
        s = advance(CFG, s, 0, a, illegal="stay") if side == HUMAN else advance(CFG, s, a, 0, illegal="stay")
    return pop.participant_params(), np.array(acts)


@pytest.mark.parametrize("name", ["mixed", "cautious", "assertive", "uniform-random"])
def test_sampling_is_reproducible_from_the_seed(name):
    p1, a1 = play(named(name), seed=7)
    p2, a2 = play(named(name), seed=7)
    p3, a3 = play(named(name), seed=8)
    assert p1 == p2 and np.array_equal(a1, a2)
    assert p1 != p3 or not np.array_equal(a1, a3)


def test_mixture_weights_and_parameter_distributions():
    pop = Population(TWO)
    B = 20000
    pop.reset(CFG, HUMAN, B, np.random.default_rng(0))
    who = pop.participant_params()
    frac = np.mean([w["type"] == "yielder" for w in who])
    assert abs(frac - 0.75) < 4 * np.sqrt(0.75 * 0.25 / B)
    reach = np.array([w["reach"] for w in who if w["type"] == "yielder"])
    assert reach.min() >= 1 and reach.max() <= 3 and abs(reach.mean() - 2) < 0.05
    pat = {w["patience"] for w in who if w["type"] == "pusher"}
    assert pat == {1.0, 4.0}
    # unset parameters take the type's default
    assert all(w["eps"] == 0.05 for w in who if w["type"] == "pusher")


def test_two_components_of_one_type_keep_their_own_distributions():
    pop = Population([{"type": "yielder", "weight": 1, "params": {"reach": 0.5}},
                      {"type": "yielder", "weight": 1, "params": {"reach": 4.0}}])
    pop.reset(CFG, HUMAN, 2000, np.random.default_rng(1))
    for w in pop.participant_params():
        assert w["reach"] == (0.5 if w["component"] == 0 else 4.0)


def test_spec_round_trip_through_json(tmp_path):
    pop = named("mixed")
    again = Population.from_spec(json.loads(json.dumps(pop.to_spec())))
    assert play(pop, 3) [0] == play(again, 3)[0]
    path = pop.save(tmp_path / "pop.json")
    assert Population.load(path).to_spec() == pop.to_spec()
    # a saved population is a humans SPEC
    p = make_humans(f"pop:{path}")
    assert isinstance(p, Population) and play(p, 3)[0] == play(pop, 3)[0]


def test_every_shipped_population_is_registered_and_described():
    for name in population_names():
        if name == "study-fit":
            try:
                named(name)
            except PlayerSpecError:
                continue   # not generated yet in this checkout
        pop = make_humans(name)
        assert isinstance(pop, Population)
        d = pop.describe()
        assert d["components"] and abs(sum(c["weight"] for c in d["components"]) - 1) < 1e-9
    assert {d["name"] for d in describe()} == set(population_names())


@pytest.mark.parametrize("bad, match", [
    ([{"type": "bully"}], "unknown player type"),
    ([{"type": "yielder", "params": {"reech": 1}}], "reech"),
    ([{"type": "yielder", "params": {"reach": {"gamma": [1, 2]}}}], "gamma"),
    ([{"type": "yielder", "weight": -1}], "weight"),
    ([], "no components"),
])
def test_bad_specs_are_named(bad, match):
    with pytest.raises(PlayerSpecError, match=match):
        pop = Population(bad)
        pop.reset(CFG, HUMAN, 10, np.random.default_rng(0))


def test_unknown_humans_spec_lists_the_populations():
    with pytest.raises(SpecError, match="cautious"):
        make_humans("nobody")


def test_population_plays_the_agent_side_too():
    params, acts = play(named("mixed"), seed=5, side=AGENT)
    assert len(params) == 500 and acts.shape[1] == 500


def test_compact_keeps_the_remaining_games_state():
    """Dropping finished games (the engine's compaction) leaves every kept game's probabilities unchanged."""
    B = 3000
    full, part = named("mixed"), named("mixed")
    full.reset(CFG, HUMAN, B, np.random.default_rng(2))
    part.reset(CFG, HUMAN, B, np.random.default_rng(2))
    rng = np.random.default_rng(9)
    s = initial_state(CFG, B)
    keep = np.arange(B)
    for t in range(8):
        o = observe(CFG, s, HUMAN)
        pf = full.action_probs(o)
        if t == 3:
            keep = np.flatnonzero(~s.done)
            part.compact(keep)
        ok = ~s.done[keep]
        sub = observe(CFG, type(s)(**{k: v[keep] for k, v in s.__dict__.items()}), HUMAN)
        pp = part.action_probs(sub)
        assert np.allclose(pp[ok], pf[keep][ok])
        a = full.act(o, rng)
        s = advance(CFG, s, rng.integers(0, 2, B), a, illegal="stay")
