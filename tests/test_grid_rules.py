"""Hand-worked positions and properties of the grid rules (narrow_road.grid.rules)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from narrow_road.grid.rules import (
    ADVANCE, AGENT, ARRIVED, COLLISION, DOWN, HUMAN, NONE, RUNNING, STAY, TIMEOUT, UP,
    GameConfigError, GridConfig, IllegalActionError, advance, cell_name, initial_state, parse_action,
    parse_cell,
)

CFG = GridConfig()


def at(cfg, agent, human, **kw):
    """A one-game state with the players on named cells."""
    s = initial_state(cfg, 1)
    s.agent[:] = parse_cell(cfg, agent)
    s.human[:] = parse_cell(cfg, human)
    for k, v in kw.items():
        getattr(s, k)[:] = v
    return s


def play(cfg, moves):
    """moves: list of (agent action, human action); returns the final state."""
    s = initial_state(cfg, 1)
    for a, h in moves:
        s = advance(cfg, s, a, h)
    return s


def test_head_on_swap_on_the_road_is_a_collision():
    s = at(CFG, "a4", "a3")
    s2 = advance(CFG, s, ADVANCE, ADVANCE)   # agent a4->a3, human a3->a4
    assert s2.outcome[0] == COLLISION
    assert s2.agent_score[0] == -101 and s2.human_score[0] == -101


def test_same_cell_is_a_collision():
    s = at(CFG, "a4", "a2")
    s2 = advance(CFG, s, ADVANCE, ADVANCE)   # both into a3
    assert s2.outcome[0] == COLLISION


def test_vertical_swap_with_the_pullover_cell_is_not_a_collision():
    # game-0162 of the study: blue b5 up, red a5 down - the web game let them pass
    s = at(CFG, "b5", "a5")
    s2 = advance(CFG, s, UP, DOWN)
    assert s2.outcome[0] == RUNNING
    assert cell_name(CFG, s2.agent[0]) == "a5" and cell_name(CFG, s2.human[0]) == "b5"


def test_waiting_in_the_pullover_row_lets_the_other_pass():
    # human pulls down at a3 -> b3, agent drives past above it
    s = at(CFG, "a4", "a3")
    s = advance(CFG, s, STAY, DOWN)
    assert cell_name(CFG, s.human[0]) == "b3"
    s = advance(CFG, s, ADVANCE, STAY)          # agent a4 -> a3, directly above the human
    assert s.outcome[0] == RUNNING
    s = advance(CFG, s, ADVANCE, STAY)          # agent a3 -> a2
    s = advance(CFG, s, ADVANCE, UP)            # agent a2 -> a1 (home), human b3 -> a3
    assert s.agent_home[0] and s.outcome[0] == RUNNING
    assert s.agent_score[0] == -4 + 30          # four moves (one wait), then +30


def test_parked_agent_is_an_obstacle_and_pays_no_more_steps():
    # agent drives home while the human waits in b1, then the human comes up into the parked agent
    moves = [(ADVANCE, DOWN)] + [(ADVANCE, STAY)] * 4
    s = play(CFG, moves)
    assert s.agent_home[0] and cell_name(CFG, s.agent[0]) == "a1"
    assert s.agent_score[0] == 30 - 5
    s2 = advance(CFG, s, ADVANCE, STAY)         # parked: its action is ignored and it pays nothing
    assert s2.agent_score[0] == s.agent_score[0] and s2.human_score[0] == s.human_score[0] - 1
    s3 = advance(CFG, s2, STAY, UP)             # human b1 -> a1: onto the parked agent
    assert s3.outcome[0] == COLLISION
    assert s3.human_score[0] == -7 - 100


def test_human_arrival_credits_the_agent_its_remaining_path():
    # agent pulls over at a6 -> b6 and waits; the human drives a1 -> a6 in five moves
    s = play(CFG, [(DOWN, ADVANCE)] + [(STAY, ADVANCE)] * 4)
    assert s.outcome[0] == ARRIVED
    assert s.human_score[0] == 30 - 5
    # agent paid 5 steps, is in b6: remaining = 5 columns + 1 up = 6, then +30
    assert s.agent_score[0] == -5 - 6 + 30


def test_step_cap_is_a_timeout():
    cfg = CFG.with_(max_steps=3)
    s = play(cfg, [(STAY, STAY)] * 3)
    assert s.outcome[0] == TIMEOUT


def test_finished_games_do_not_move():
    s = at(CFG, "a4", "a3")
    s = advance(CFG, s, ADVANCE, ADVANCE)
    s2 = advance(CFG, s, ADVANCE, ADVANCE)
    assert s2.agent[0] == s.agent[0] and s2.human_score[0] == s.human_score[0] and s2.t[0] == s.t[0]


def test_illegal_actions_raise_or_stay():
    s = initial_state(CFG, 1)
    with pytest.raises(IllegalActionError, match="human cannot up from a1"):
        advance(CFG, s, STAY, UP)
    s2 = advance(CFG, s, STAY, UP, illegal="stay")
    assert s2.human[0] == s.human[0]


def test_down_only_where_a_bay_exists():
    cfg = GridConfig(n=5, bays=(3,))
    assert cfg.legal[HUMAN, parse_cell(cfg, "a3"), DOWN]
    assert not cfg.legal[HUMAN, parse_cell(cfg, "a2"), DOWN]
    with pytest.raises(ValueError, match="no pull-over cell"):
        parse_cell(cfg, "b2")


@pytest.mark.parametrize("kw, field", [
    (dict(n=2), "n"), (dict(bays=(0,)), "bays"), (dict(bays=(7,)), "bays"), (dict(bays=(2, 2)), "bays"),
    (dict(max_steps=0), "max_steps"), (dict(step=float("nan")), "step"),
])
def test_impossible_configs_name_the_field(kw, field):
    with pytest.raises(GameConfigError, match=f"GridConfig.{field}"):
        GridConfig(**kw)


def test_notation_round_trip():
    for c in range(CFG.n_cells):
        assert parse_cell(CFG, cell_name(CFG, c)) == c
    assert parse_cell(CFG, "a-9") == NONE
    assert parse_action(HUMAN, "right") == ADVANCE and parse_action(AGENT, "left") == ADVANCE
    with pytest.raises(ValueError, match="unknown human action 'left'"):
        parse_action(HUMAN, "left")
    with pytest.raises(ValueError, match="malformed"):
        parse_cell(CFG, "c3")


# ---- properties ------------------------------------------------------------------------------

cfgs = st.builds(lambda n, bays, full: GridConfig(n=n, bays=None if full else tuple(sorted(bays & set(range(1, n + 1)))) or (1,)),
                 st.integers(3, 9), st.sets(st.integers(1, 9), max_size=9), st.booleans())


@settings(max_examples=60, deadline=None)
@given(cfg=cfgs, seed=st.integers(0, 2**31 - 1))
def test_random_play_properties(cfg, seed):
    """Legal actions only; players never pass through each other without a collision; score bounds."""
    rng = np.random.default_rng(seed)
    B = 64
    s = initial_state(cfg, B)
    for _ in range(cfg.max_steps):
        legal_a = cfg.legal[AGENT, s.agent]
        legal_h = cfg.legal[HUMAN, s.human]
        # a uniform legal action per row: the largest of independent uniforms over the legal ones
        a = np.where(legal_a, rng.random(legal_a.shape), -1.0).argmax(axis=1)
        h = np.where(legal_h, rng.random(legal_h.shape), -1.0).argmax(axis=1)
        assert legal_a[np.arange(B), a].all() and legal_h[np.arange(B), h].all()
        before = s.copy()
        s = advance(cfg, s, a, h)
        run = ~before.done
        # every cell exists
        assert cfg.exists[s.agent].all() and cfg.exists[s.human].all()
        # no pass-through: if the road order of the two flipped this step, it was a collision or a
        # pull-over was involved (one of them ended or started in the pull-over row)
        ca0, ch0 = cfg.col[before.agent], cfg.col[before.human]
        ca1, ch1 = cfg.col[s.agent], cfg.col[s.human]
        flipped = run & (ca0 > ch0) & (ca1 < ch1)
        assert (s.outcome[flipped] == COLLISION).all()
        if s.done.all():
            break
    lo = cfg.collision + cfg.step * cfg.max_steps - cfg.n
    hi = cfg.arrival
    assert (s.human_score >= lo).all() and (s.human_score <= hi - (cfg.n - 1)).all()
    assert (s.agent_score >= lo).all() and (s.agent_score <= hi - (cfg.n - 1)).all()
    assert ((s.outcome == COLLISION) == (s.human_score < cfg.collision / 2)).all()


def test_fast_velocity_index_equals_state_index():
    from narrow_road.grid.states import state_index, velocity_index_fast
    cfg = GridConfig(n=5, bays=(2, 4))
    rng = np.random.default_rng(3)
    a, h = rng.integers(0, cfg.n_cells, 200), rng.integers(0, cfg.n_cells, 200)
    ap, hp = rng.integers(-1, cfg.n_cells, 200), rng.integers(-1, cfg.n_cells, 200)
    before = [x.copy() for x in (a, h, ap, hp)]
    ref = state_index(cfg, a, h, ap, hp, velocity=True)
    assert np.array_equal(velocity_index_fast(cfg.n_cells, a, h, ap, hp), ref)
    assert all(np.array_equal(x, y) for x, y in zip((a, h, ap, hp), before))      # inputs untouched
