"""Study tables as policies: round trips, the mirrored human side, state sets, SPECs, errors."""
from __future__ import annotations


import numpy as np
import pytest

from narrow_road.agents.table import (
    TableError, TablePolicy, load_table, mirror_cells, read_policy_file, study_velocity_states, table_from_policy,
    write_policy_file,
)
from narrow_road.grid.states import reachable_velocity_states
from narrow_road.data.study import read_export
from narrow_road.grid.rules import (
    ADVANCE, AGENT, HUMAN, NONE, RUNNING, STAY, UP, GridConfig, advance, collides, initial_state,
    parse_cell,
)
from narrow_road.grid.states import table_key
from narrow_road.policy import Observation, Policy, observe
from narrow_road.registry import make_agent, make_humans

CFG = GridConfig()


@pytest.fixture(scope="module")
def tables(study_export):
    return read_export(study_export).tables


def obs_of(cfg, side, agent, human, agent_prev="a-9", human_prev="a-9"):
    c = lambda x: np.array([parse_cell(cfg, x)])  # noqa: E731
    a, h, ap, hp = c(agent), c(human), c(agent_prev), c(human_prev)
    if side == AGENT:
        return Observation(cfg, AGENT, a, h, ap, hp, np.zeros(1, int), np.ones(1, bool))
    return Observation(cfg, HUMAN, h, a, hp, ap, np.zeros(1, int), np.ones(1, bool))


def test_study_tables_round_trip_exactly(tables):
    assert len(tables) == 5
    for name, t in tables.items():
        p = TablePolicy(CFG, t, name)
        assert table_from_policy(p, CFG) == t


def test_lookup_matches_the_table_key_by_key(tables):
    t = tables["randomBehavior"]
    p = TablePolicy(CFG, t, "random")
    keys = list(t)
    from narrow_road.grid.states import parse_table_key
    a, h, ap, hp = (np.array(x) for x in zip(*[parse_table_key(CFG, k) for k in keys]))
    o = Observation(CFG, AGENT, a, h, ap, hp, np.zeros(len(a), int), np.ones(len(a), bool))
    labels = np.array(["left", "stay", "down", "up"])[p.act(o, None)]
    assert labels.tolist() == [t[k] for k in keys]


def test_mirrored_human_hand_worked(tables):
    t = tables["carefulBehavior"]
    hu = TablePolicy(CFG, t, "careful", side=HUMAN)
    # human a2 (came from a1), agent a5 (came from a6): the human sees itself as blue on a5, the
    # agent as red on a2, i.e. key "a5 a2,a6 a1"; blue's 'left' is the human's advance (right)
    want = {"left": ADVANCE, "stay": STAY, "down": 2, "up": UP}[t["a5 a2,a6 a1"]]
    assert hu.act(obs_of(CFG, HUMAN, "a5", "a2", "a6", "a1"), None)[0] == want
    # human in b3 (came from a3), agent a4 (came from a5): mirrored key "b4 a3,a4 a2"
    key = "b4 a3,a4 a2"
    want = {"left": ADVANCE, "stay": STAY, "down": 2, "up": UP}[t[key]]
    assert hu.act(obs_of(CFG, HUMAN, "a4", "b3", "a5", "a3"), None)[0] == want


def test_mirrored_self_play_is_mirror_symmetric_until_someone_arrives(tables):
    for name, t in tables.items():
        ag = make_agent_from(t, AGENT)
        hu = make_agent_from(t, HUMAN)
        s = initial_state(CFG, 1)
        while s.outcome[0] == RUNNING and not s.agent_home[0]:
            assert s.human[0] == mirror_cells(CFG, s.agent)[0], name
            s = advance(CFG, s, ag.act(observe(CFG, s, AGENT), None), hu.act(observe(CFG, s, HUMAN), None))


def make_agent_from(t, side):
    return TablePolicy(CFG, t, "t", side=side)


def test_tables_cover_every_state_either_side_meets_in_random_play(tables):
    rng = np.random.default_rng(1)
    B = 400
    for t in tables.values():
        ag, hu = TablePolicy(CFG, t, side=AGENT), TablePolicy(CFG, t, side=HUMAN)
        s = initial_state(CFG, B)
        for _ in range(30):
            # mix table moves with random legal moves so many states are visited
            la = ag.act(observe(CFG, s, AGENT), rng)
            lh = hu.act(observe(CFG, s, HUMAN), rng)
            ra = np.array([rng.choice(CFG.legal_actions(AGENT, int(c))) for c in s.agent])
            rh = np.array([rng.choice(CFG.legal_actions(HUMAN, int(c))) for c in s.human])
            m = rng.random(B) < 0.5
            s = advance(CFG, s, np.where(m, la, ra), np.where(m, rh, lh))


def _brute_reachable(cfg):
    """Plain scalar BFS, written independently of the module."""
    a0, h0 = cfg.start
    ag, hg = cfg.goal
    start = (a0, h0, NONE, NONE)
    seen, todo = {start}, [start]
    while todo:
        a, h, _, _ = todo.pop()
        if a == ag:
            continue    # parked: the agent no longer chooses
        for x in cfg.legal_actions(AGENT, a):
            for y in cfg.legal_actions(HUMAN, h):
                a2, h2 = int(cfg.move[AGENT, a, x]), int(cfg.move[HUMAN, h, y])
                if collides(cfg, a, h, a2, h2) or h2 == hg:
                    continue
                s = (a2, h2, a, h)
                if s not in seen:
                    seen.add(s)
                    todo.append(s)
    return {s for s in seen if s[0] != ag}


@pytest.mark.parametrize("cfg", [GridConfig(), GridConfig(n=4), GridConfig(n=7, bays=(2, 5))])
def test_reachable_states_match_a_brute_force_search(cfg):
    got = set(zip(*(x.tolist() for x in reachable_velocity_states(cfg))))
    assert got == _brute_reachable(cfg)


def test_study_key_set_and_why_it_differs_from_reachability(tables):
    study = {table_key(CFG, *s) for s in zip(*study_velocity_states(CFG))}
    for t in tables.values():
        assert set(t) == study
    reach = {table_key(CFG, *s) for s in zip(*reachable_velocity_states(CFG))}
    assert reach < study
    for key in study - reach:   # every extra key is one of the three documented kinds
        (b, r), (bp, rp) = (x.split() for x in key.split(","))
        human_done = r in ("a6", "b6")
        swap = b == rp and r == bp and b[0] == r[0] == "a"
        agent_b1 = b == "b1"
        assert human_done or swap or agent_b1, key


def test_table_from_policy_with_a_rule_and_reachable_states():
    class Forward(Policy):
        def act(self, obs, rng):
            return np.where(obs.legal[:, ADVANCE], ADVANCE, UP)

    t = table_from_policy(Forward(), CFG, states="reachable")
    a, h, ap, hp = reachable_velocity_states(CFG)
    assert len(t) == len(a)
    for k, v in t.items():
        assert v == ("left" if k.split(",")[0].split()[0][0] == "a" else "up")
    full = table_from_policy(Forward(), CFG)
    assert TablePolicy(CFG, full).act(obs_of(CFG, AGENT, "b4", "a2", "a4", "a1"), None)[0] == UP

    class Illegal(Policy):
        def act(self, obs, rng):
            return np.full(len(obs.me), UP)

    with pytest.raises(TableError, match="chose illegal action 3 in state '"):
        table_from_policy(Illegal(), CFG)


def test_errors_name_the_key(tables):
    t = dict(tables["carefulBehavior"])
    with pytest.raises(TableError, match="'a6 a1,a-9 a-9'.*'fly'"):
        TablePolicy(CFG, t | {"a6 a1,a-9 a-9": "fly"})
    with pytest.raises(TableError, match="'x y'"):
        TablePolicy(CFG, t | {"x y": "left"})
    with pytest.raises(TableError, match="'up' is illegal"):
        TablePolicy(CFG, t | {"a6 a1,a-9 a-9": "up"})
    del t["a5 a2,a6 a1"]
    with pytest.raises(TableError, match="lacks 1 of the .* e.g. 'a5 a2,a6 a1'"):
        TablePolicy(CFG, t)
    p = TablePolicy(CFG, t, fallback="stay")
    o = obs_of(CFG, AGENT, "a5", "a2", "a6", "a1")
    assert p.act(o, None)[0] == STAY
    p.fallback = None
    with pytest.raises(TableError, match="has no entry 'a5 a2,a6 a1'"):
        p.act(o, None)
    with pytest.raises(TableError, match="loaded for n=6"):
        p.reset(GridConfig(n=7), AGENT, 1, None)


def test_policy_files_and_specs(tables, study_export, tmp_path):
    path = write_policy_file(tmp_path / "pol.json", {"mine": tables["semiCarefulBehavior"]},
                             {"kind": "policy", "beta": np.float64(0.5), "n": 6})
    got, meta = read_policy_file(path)
    assert got == {"mine": tables["semiCarefulBehavior"]} and meta["beta"] == 0.5
    assert load_table(path) == tables["semiCarefulBehavior"]          # the only table
    p = make_agent(f"table:{path}")
    assert isinstance(p, TablePolicy) and p.side == AGENT
    h = make_humans(f"table:{study_export}#aggressiveBehavior")
    assert isinstance(h, TablePolicy) and h.side == HUMAN
    with pytest.raises(TableError, match="holds 5 tables"):
        load_table(study_export)
    with pytest.raises(TableError, match="no table 'nope'"):
        make_agent(f"table:{study_export}#nope")
    with pytest.raises(TableError, match="no such file"):
        load_table(tmp_path / "none.json")
    (tmp_path / "odd.json").write_text('{"t": {"a6 a1,a-9 a-9": 1}, "u": {"a6 a1,a-9 a-9": "left"}}')
    with pytest.raises(TableError, match="'t' is not a table"):
        load_table(tmp_path / "odd.json", "t")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(TableError, match="not JSON"):
        load_table(tmp_path / "bad.json")
