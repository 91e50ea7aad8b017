"""Best responses on hand-solvable cases and the exploitability of the Theorem's pair."""
from __future__ import annotations

import numpy as np
import pytest

from narrow_road.agents.rule_based import RulePolicy
from narrow_road.equilibria import TheoremPolicy, best_response, exploitability, game_graph
from narrow_road.equilibria.best_response import policy_probs
from narrow_road.grid.rules import AGENT, DOWN, HUMAN, STAY, UP, GridConfig, parse_cell
from narrow_road.grid.states import table_key
from narrow_road.policy import Policy

CFG = GridConfig()


class Stay(Policy):
    name = "stay"

    def act(self, obs, rng=None):
        return np.full(len(obs.me), STAY)


def node(g, agent, human, agent_prev, human_prev, parked=False):
    want = table_key(CFG, *(parse_cell(CFG, c) for c in (agent, human, agent_prev, human_prev)))
    want += " parked" if parked else ""
    for i in range(g.n):
        if g.key(i) == want:
            return i
    raise AssertionError(f"state {want} not reachable")


def test_graph_starts_at_the_start_and_ends_games():
    g = game_graph(CFG)
    assert g.key(0) == "a6 a1,a-9 a-9"
    assert (g.nxt < g.n).all()
    # both advance from a2 / a1 neighbours -> head-on swap ends the game with -100 each
    i = node(g, "a3", "a2", "a4", "a1")
    assert g.nxt[i, 0, 0] == -1
    assert g.reward[AGENT, i, 0, 0] == g.reward[HUMAN, i, 0, 0] == CFG.collision + CFG.step


def test_best_response_to_always_advancing_human_yields_two_steps():
    """The agent must pull over once and come back up: 30 - 5 moves - 2 lost = 23 (credited on the
    human's arrival), and from the bay under the passing human, up is best."""
    br = best_response(CFG, RulePolicy("aggressive"), HUMAN)
    assert br.side == AGENT
    assert br.start_value == pytest.approx(23.0)
    g = br.graph
    i = node(g, "b4", "a4", "a4", "a3")          # human right above, about to drive on
    assert br.action[i] == UP
    j = node(g, "a4", "a3", "a5", "a2")          # human one column ahead on the road
    assert br.action[j] == DOWN
    assert br.q[j, 0] < -90                      # advancing is a collision


def test_best_response_of_the_human_to_the_aggressive_agent():
    br = best_response(CFG, RulePolicy("aggressive"), AGENT)
    assert br.side == HUMAN
    assert br.start_value == pytest.approx(30 - 5 - 2)


def test_best_response_against_a_blocking_human_depends_on_the_horizon():
    """A human that never moves blocks a1: the agent can only crash into it (4 moves, then the
    crash: -5 - 100) or wait out the horizon (-1 per step)."""
    long = best_response(CFG, Stay(), HUMAN, horizon=200)
    assert long.start_value == pytest.approx(-105.0)
    short = best_response(CFG, Stay(), HUMAN, horizon=50)
    assert short.start_value == pytest.approx(-50.0)


def test_best_response_on_a_three_column_road():
    cfg = GridConfig(n=3)
    # against a human that always advances (a1 -> a2 -> a3, arriving after 2 moves) the agent
    # cannot advance (a2 would be a collision); it gets out of a3 in time (down now, or stay then
    # down) and is credited its remaining path from b3, 2 columns + 1: -2 - 3 + 30 = 25
    br = best_response(cfg, RulePolicy("aggressive"), HUMAN)
    assert br.start_value == pytest.approx(25.0)


def test_policy_probs_rejects_illegal_choices():
    class Down(Policy):
        name = "down"

        def act(self, obs, rng=None):
            return np.full(len(obs.me), DOWN)

    g = game_graph(GridConfig(n=4, bays=(2,)))
    with pytest.raises(ValueError, match="legal"):
        policy_probs(g, Down(), HUMAN)


def test_theorem_pair_has_no_profitable_deviation_from_the_start():
    e = exploitability(CFG, TheoremPolicy("A"), TheoremPolicy("B"))
    assert e.agent.value == pytest.approx(25.0) and e.human.value == pytest.approx(23.0)
    assert e.agent.exploitability == pytest.approx(0.0, abs=1e-9)
    assert e.human.exploitability == pytest.approx(0.0, abs=1e-9)
    assert e.is_nash
    # ... but with the web game's parked agent it is not subgame perfect: off the path, a human
    # waiting in b1 is trapped under an agent that parks on a1, and A should not park there
    assert not e.is_equilibrium
    assert e.agent.deviations and all(not d.on_path for d in e.agent.deviations)
    assert any(" b1," in d.state for d in e.agent.deviations)
    worst = max(e.agent.deviations, key=lambda d: d.gain)
    assert worst.strategy_action == "left" and worst.gain > 90


def test_symmetric_theorem_pair_is_subgame_perfect():
    for prefer in ("go", "yield"):
        e = exploitability(CFG, TheoremPolicy("B", prefer), TheoremPolicy("A"))
        assert e.is_equilibrium and e.is_nash
        assert e.agent.value == pytest.approx(23.0) and e.human.value == pytest.approx(25.0)


def test_study_careful_rule_waits_one_step_too_long_against_A():
    """The study's careful table stays in the bay with the aggressive player directly above; the
    Theorem's B comes up at once - a profitable deviation of one point, on the path."""
    e = exploitability(CFG, RulePolicy("aggressive"), RulePolicy("careful"))
    assert e.human.value == pytest.approx(22.0)
    assert e.human.best_response == pytest.approx(23.0)
    assert e.human.exploitability == pytest.approx(1.0)
    on = [d for d in e.human.deviations if d.on_path]
    assert len(on) == 1
    d = on[0]
    assert d.state == "a3 b3,a4 a3" and d.strategy_action == "stay" and d.better_action == "up"
    assert d.deviation_value - d.strategy_value == pytest.approx(1.0)
    # the aggressive agent itself cannot do better than 25 (the most any player can score)
    assert e.agent.exploitability == pytest.approx(0.0, abs=1e-9)


def test_two_aggressive_players_crash():
    e = exploitability(CFG, RulePolicy("aggressive"), RulePolicy("aggressive"))
    assert e.agent.value == pytest.approx(-103.0) and e.human.value == pytest.approx(-103.0)
    assert e.agent.exploitability == pytest.approx(126.0)


@pytest.mark.parametrize("fixed", ["fresh-random", "careful", "semi-aggressive", "random"])
def test_best_response_value_agrees_with_planning_evaluate(fixed):
    """Cross-check against the planning team's independent exact evaluator: playing the best
    response against the fixed policy scores exactly its value, on both sides."""
    from narrow_road.planning import evaluate
    from narrow_road.registry import make_agent

    opp = make_agent(fixed, CFG)
    br = best_response(CFG, opp, HUMAN)                     # agent best-responds to a fixed human
    assert evaluate(CFG, br.policy(), opp).agent_score == pytest.approx(br.start_value, abs=1e-6)
    br_h = best_response(CFG, opp, AGENT)                   # human best-responds to a fixed agent
    assert evaluate(CFG, opp, br_h.policy()).human_score == pytest.approx(br_h.start_value, abs=1e-6)


def test_best_response_to_a_laplace_model_beats_the_planners():
    """Against a human model, the exact (undiscounted, web-scored) best response is an upper bound
    on every agent's expected score, the planning agents included."""
    from narrow_road.humans.laplace import LaplaceModel
    from narrow_road.planning import evaluate
    from narrow_road.registry import make_agent

    m = LaplaceModel.uniform(CFG)
    br = best_response(CFG, m, HUMAN)
    for name in ("vel-vi", "careful", "aggressive"):
        kw = {"model": m} if name == "vel-vi" else {}
        assert evaluate(CFG, make_agent(name, CFG, **kw), m).agent_score <= br.start_value + 1e-6


@pytest.mark.parametrize("pair", [("aggressive", "theorem-B"), ("careful", "aggressive"),
                                  ("semi-aggressive", "semi-careful"), ("theorem-B-yield", "theorem-A")])
def test_pair_values_equal_a_played_game(pair):
    """Deterministic pairs: the exact values are the scores of the one game they play (rules.advance)."""
    from narrow_road.grid.rules import advance, initial_state
    from narrow_road.policy import observe
    from narrow_road.registry import make_agent

    a, h = (make_agent(x, CFG) for x in pair)
    s = initial_state(CFG, 1)
    while not s.done.all():
        s = advance(CFG, s, a.act(observe(CFG, s, AGENT), None), h.act(observe(CFG, s, HUMAN), None))
    e = exploitability(CFG, make_agent(pair[0], CFG), make_agent(pair[1], CFG), horizon=CFG.max_steps)
    assert e.agent.value == pytest.approx(s.agent_score[0]) and e.human.value == pytest.approx(s.human_score[0])


def test_under_the_papers_rules_the_theorem_pair_is_subgame_perfect():
    """With a finished player leaving the board (the paper's game), the web game's parked-agent trap
    is gone and the Theorem holds in every subgame, for both assignments and both selections of B."""
    g = game_graph(CFG, "paper")
    assert g.human_done.any() and g.home.any()
    for a, h in ((TheoremPolicy("A"), TheoremPolicy("B", "go")), (TheoremPolicy("A"), TheoremPolicy("B", "yield")),
                 (TheoremPolicy("B", "go"), TheoremPolicy("A")), (TheoremPolicy("B", "yield"), TheoremPolicy("A"))):
        e = exploitability(CFG, a, h, semantics="paper")
        assert e.is_equilibrium, (a.name, h.name, e.agent.deviations[:2], e.human.deviations[:2])
        assert {e.agent.value, e.human.value} == {25.0, 23.0}


def test_paper_rules_score_without_credit():
    """Paper rules: the agent that lets the human through first plays on and pays for every step."""
    e = exploitability(CFG, TheoremPolicy("B"), TheoremPolicy("A"), semantics="paper")
    # B (agent) loses 2 steps against A: 7 steps, +30 -> 23, the same as with the web game's credit
    assert e.agent.value == pytest.approx(23.0)
    # a blocking human that never moves: the agent can only crash into a1 (no credit, no arrival)
    br = best_response(CFG, Stay(), HUMAN, semantics="paper")
    assert br.start_value == pytest.approx(-105.0)
    with pytest.raises(ValueError, match="web, paper"):
        game_graph(CFG, "rules-of-the-road")
