"""Classifying human trajectories against the Theorem's strategies; the Theorem's allowed sets."""
from __future__ import annotations

import numpy as np
import pytest

from narrow_road.agents.rule_based import RulePolicy
from narrow_road.data.records import Dataset, GameRecord
from narrow_road.equilibria import TheoremPolicy, allowed, classify_trajectories
from narrow_road.equilibria.classify import wilson
from narrow_road.grid.rules import (ADVANCE, AGENT, DOWN, HUMAN, NONE, STAY, UP, GridConfig, advance,
                                    initial_state, parse_cell)
from narrow_road.policy import Observation, Policy, observe

CFG = GridConfig()


class Script(Policy):
    """Plays a fixed list of actions, then stays."""

    def __init__(self, actions):
        self.actions, self.k, self.name = list(actions), 0, "script"

    def act(self, obs, rng=None):
        a = self.actions[self.k] if self.k < len(self.actions) else STAY
        self.k += 1
        return np.array([a])


def record(agent: Policy, human: Policy, game_id: str) -> GameRecord:
    s = initial_state(CFG, 1)
    cells_a, cells_h, acts_a, acts_h = [], [], [], []
    while not s.done[0]:
        a = agent.act(observe(CFG, s, AGENT), None)
        h = human.act(observe(CFG, s, HUMAN), None)
        cells_a.append(int(s.agent[0])), cells_h.append(int(s.human[0]))
        acts_a.append(int(a[0])), acts_h.append(int(h[0]))
        s = advance(CFG, s, a, h)
    return GameRecord(game_id, "test", np.array(cells_a), np.array(cells_h), np.array(acts_a), np.array(acts_h),
                      float(s.agent_score[0]), float(s.human_score[0]), "arrived")


def hobs(human, agent, human_prev=NONE, agent_prev=NONE):
    c = lambda x: parse_cell(CFG, x) if isinstance(x, str) else x  # noqa: E731
    return Observation(CFG, HUMAN, np.array([c(human)]), np.array([c(agent)]), np.array([c(human_prev)]),
                       np.array([c(agent_prev)]), np.zeros(1, np.int64), np.ones(1, bool))


def test_theorem_allowed_sets_for_the_human():
    B = lambda *a: set(np.flatnonzero(allowed("B", hobs(*a))[0]).tolist())  # noqa: E731
    A = lambda *a: set(np.flatnonzero(allowed("A", hobs(*a))[0]).tolist())  # noqa: E731
    assert B("a3", "a4") == {DOWN}                 # d = 1 on the road
    assert B("a3", "a5") == {STAY, DOWN}           # d = 2: may either
    assert B("a2", "a5") == {ADVANCE}              # d = 3
    assert B("a4", "a3") == {ADVANCE}              # passed
    assert B("b3", "a4") == {STAY}                 # in the bay, the other one column ahead on the road
    assert B("b3", "a3") == {UP}                   # d = 0: up (A drives on)
    assert B("b2", "a5") == {STAY, UP}             # d = 3, other on the road: may either
    assert B("b2", "a6") == {UP}                   # d >= 4
    assert B("b2", "b5") == {UP}                   # other in the bay, d >= 3
    assert A("a3", "a4") == {ADVANCE} and A("b3", "a6") == {UP}


def test_theorem_policy_picks_from_the_allowed_set():
    o = hobs("a3", "a5")
    assert TheoremPolicy("B", "go").act(o)[0] == DOWN
    assert TheoremPolicy("B", "yield").act(o)[0] == STAY
    with pytest.raises(ValueError, match="A, B"):
        TheoremPolicy("C")


def test_classify_hand_made_trajectories():
    games = [
        record(RulePolicy("aggressive"), TheoremPolicy("B", "go"), "yielder"),          # B against A
        record(RulePolicy("aggressive"), TheoremPolicy("B", "yield"), "yielder2"),
        record(RulePolicy("careful"), TheoremPolicy("A"), "pusher"),                    # A against careful
        record(RulePolicy("careful"), Script([STAY, ADVANCE, ADVANCE, ADVANCE]), "dawdler"),  # waits at d=5
        record(RulePolicy("aggressive"), RulePolicy("careful"), "study-careful"),       # waits at d=0 in the bay
    ]
    empty = GameRecord("empty", "test", np.array([], int), np.array([], int), np.array([], int),
                       np.array([], int), 0.0, 0.0, None)
    rep = classify_trajectories(Dataset(games + [empty]))
    assert rep.labels == {"yielder": "careful", "yielder2": "careful", "pusher": "aggressive",
                          "dawdler": "neither", "study-careful": "neither"}
    assert rep.excluded == ["empty"]
    assert rep.n_games == 5
    assert rep.rate("careful").count == 2 and rep.rate("neither").count == 2
    assert rep.rate("consistent-any").count == 3
    # the first move the study's careful makes that B does not allow is waiting under the passing A
    v = rep.first_violation["study-careful"]["careful"]
    assert v["human"] == parse_cell(CFG, "b3") and v["agent"] == parse_cell(CFG, "a3") and v["action"] == STAY


def test_unscored_games_are_skipped_unless_asked():
    g = record(RulePolicy("aggressive"), TheoremPolicy("B"), "x")
    g.agent_score = g.human_score = None
    assert classify_trajectories(Dataset([g])).n_games == 0
    assert classify_trajectories(Dataset([g]), scored_only=False).labels == {"x": "careful"}


def test_wilson_interval():
    p, lo, hi = wilson(0, 10)
    assert p == 0 and lo == 0 and 0.25 < hi < 0.32          # 0.2775 for z = 1.96
    p, lo, hi = wilson(5, 10)
    assert lo == pytest.approx(1 - hi) and lo == pytest.approx(0.2366, abs=1e-3)
    assert all(np.isnan(wilson(0, 0)))


def test_study_humans_mostly_follow_no_equilibrium_strategy(study_export):
    from narrow_road.data.study import read_export

    rep = classify_trajectories(read_export(study_export).dataset)
    assert rep.n_games == 328
    neither = rep.rate("neither")
    assert neither.rate > 0.5 and neither.low < neither.rate < neither.high
    assert sum(rep.rate(x).count for x in ("careful", "aggressive", "both", "neither")) == 328
