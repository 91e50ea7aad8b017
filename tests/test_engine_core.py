"""The evaluation engine: reproducibility, agreement with a plain per-game loop, hand-worked summaries."""
from __future__ import annotations

import numpy as np
import pytest

from _engine_policies import AlwaysAdvance, DenseModel, DenseTable, Participants, UniformRandom
from narrow_road.experiments.engine import EngineError, run_episodes
from narrow_road.experiments.plain import PlainRules, policy_chooser
from narrow_road.grid.rules import ADVANCE, DOWN, STAY, GridConfig, IllegalActionError
from narrow_road.policy import Policy

CFG = GridConfig()


class PerEpisodeTables(Policy):
    """Deterministic but different in each episode: episode i plays table i % K.  Stateful, with compact()."""

    def __init__(self, tables):
        self.tables = tables
        self.name = "per-episode-tables"

    def reset(self, cfg, side, batch, rng):
        super().reset(cfg, side, batch, rng)
        self.which = np.arange(batch) % len(self.tables)

    def compact(self, keep):
        self.which = self.which[keep]

    def act(self, obs, rng):
        out = np.empty(len(obs.me), np.int64)
        for k, tab in enumerate(self.tables):
            m = self.which == k
            if m.any():
                sub = type(obs)(obs.cfg, obs.side, obs.me[m], obs.other[m], obs.me_prev[m], obs.other_prev[m],
                                obs.t[m], obs.active[m])
                out[m] = tab.act(sub, rng)
        return out


class Scripted(Policy):
    """Episode i follows plan i % len(plans): 'advance' or 'down-stay' (down when possible, then stay)."""

    def __init__(self, plans):
        self.plans = plans

    def reset(self, cfg, side, batch, rng):
        super().reset(cfg, side, batch, rng)
        self.plan = np.array([self.plans[i % len(self.plans)] == "down-stay" for i in range(batch)])

    def act(self, obs, rng):
        adv = np.where(obs.legal[:, ADVANCE], ADVANCE, STAY)
        ds = np.where(obs.legal[:, DOWN], DOWN, STAY)
        return np.where(self.plan, ds, adv)


def _records(ds):
    return [(g.agent_cells.tolist(), g.human_cells.tolist(), g.agent_actions.tolist(), g.human_actions.tolist(),
             g.agent_score, g.human_score, g.outcome, g.extra.get("participant")) for g in ds]


def test_same_seed_same_records_and_different_seed_differs():
    a = run_episodes(CFG, UniformRandom(), Participants(), 300, seed=7)
    b = run_episodes(CFG, UniformRandom(), Participants(), 300, seed=7)
    c = run_episodes(CFG, UniformRandom(), Participants(), 300, seed=8)
    assert _records(a.dataset) == _records(b.dataset)
    assert _records(a.dataset) != _records(c.dataset)
    assert a.summary.to_dict() == b.summary.to_dict()
    assert a.dataset.games[0].extra["participant"].startswith("patience-")


def test_common_random_numbers_same_participants_for_different_agents():
    a = run_episodes(CFG, UniformRandom(), Participants(), 200, seed=3)
    b = run_episodes(CFG, AlwaysAdvance(), Participants(), 200, seed=3)
    pa = [g.extra["participant"] for g in a.dataset]
    pb = [g.extra["participant"] for g in b.dataset]
    assert pa == pb
    assert len(set(pa)) > 1


@pytest.mark.parametrize("compact", [True, False])
def test_vectorised_and_plain_loop_give_identical_records_for_deterministic_players(compact):
    agents = [DenseTable(CFG, 0, s) for s in range(5)]
    humans = [DenseTable(CFG, 1, 100 + s) for s in range(7)]
    B = 70
    res = run_episodes(CFG, PerEpisodeTables(agents), PerEpisodeTables(humans), B, seed=0, compact=compact)
    assert res.meta["compacted"] is compact
    rules = PlainRules(CFG)
    for i, g in enumerate(res.dataset):
        ta, th = agents[i % 5], humans[i % 7]
        p = rules.play(lambda a, h, ap, hp, t, r: ta.lookup(a, h, ap, hp, CFG),
                       lambda h, a, hp, ap, t, r: th.lookup(a, h, ap, hp, CFG), None, None)
        assert g.agent_cells.tolist() == p.agent_cells
        assert g.human_cells.tolist() == p.human_cells
        assert g.agent_actions.tolist() == p.agent_actions
        assert g.human_actions.tolist() == p.human_actions
        assert (g.agent_score, g.human_score, g.outcome) == (p.agent_score, p.human_score, p.outcome)
        assert res.episodes.agent_home_t[i] == p.agent_home_t


def test_vectorised_and_plain_agree_in_distribution_for_random_players():
    cfg = GridConfig(max_steps=30)
    res = run_episodes(cfg, UniformRandom(), DenseModel(cfg, 1, 5), 20000, seed=1, record=False)
    rules, model = PlainRules(cfg), DenseModel(cfg, 1, 5)
    model.reset(cfg, 1, 1, None)
    rng = np.random.default_rng(2)
    agent, human = policy_chooser(UniformRandom(), cfg, 0), policy_chooser(model, cfg, 1)
    games = [rules.play(agent, human, rng, rng) for _ in range(1500)]
    plain_coll = np.mean([g.outcome == "collision" for g in games])
    plain_agent = np.mean([g.agent_score for g in games])
    s = res.summary
    assert abs(plain_coll - s.collision_rate.rate) < 4 * np.sqrt(s.collision_rate.rate * (1 - s.collision_rate.rate) / 1500)
    sd = np.std([g.agent_score for g in games])
    assert abs(plain_agent - s.agent_score.mean) < 4 * sd / np.sqrt(1500)


def test_summary_hand_worked():
    # agent always advances; humans: even episodes advance (head-on swap at step 3: both -3-100),
    # odd episodes go down at a1 and wait (agent arrives at step 5: +25, parked; human times out at -8)
    cfg = GridConfig(max_steps=8)
    res = run_episodes(cfg, AlwaysAdvance(), Scripted(["advance", "down-stay"]), 4, seed=0)
    g = res.dataset.games
    assert [x.outcome for x in g] == ["collision", "timeout"] * 2
    assert [x.agent_score for x in g] == [-103, 25] * 2
    assert [x.human_score for x in g] == [-103, -8] * 2
    assert [x.steps for x in g] == [3, 8] * 2
    assert [x.extra["first"] for x in g] == ["none", "agent"] * 2
    # after parking, the agent's recorded action is stay
    assert g[1].agent_actions.tolist() == [ADVANCE] * 5 + [STAY] * 3
    s = res.summary
    assert s.agent_score.mean == pytest.approx((-103 + 25) / 2)
    assert s.human_score.mean == pytest.approx((-103 - 8) / 2)
    assert s.welfare.mean == pytest.approx((-206 + 17) / 2)
    assert s.collision_rate.rate == 0.5 and s.timeout_rate.rate == 0.5
    assert s.mean_steps == pytest.approx(5.5)
    assert s.first == {"none": 0.5, "agent": 0.5, "human": 0.0, "both": 0.0}
    # t interval by hand: sd of (-103, 25, -103, 25) with ddof=1, t_{3, .975} = 3.182446
    sd = np.std([-103, 25, -103, 25], ddof=1)
    assert s.agent_score.high - s.agent_score.mean == pytest.approx(3.182446 * sd / 2, rel=1e-5)


def test_summary_human_first_credit():
    # agent goes down at a6 and waits; human drives through: human -5+30, agent -5 - 6 + 30
    res = run_episodes(CFG, Scripted(["down-stay"]), AlwaysAdvance(), 3, seed=0)
    s = res.summary
    assert s.agent_score.mean == 19 and s.human_score.mean == 25
    assert s.first["human"] == 1.0 and s.collision_rate.rate == 0 and s.mean_steps == 5


def test_record_less_path_matches_recorded_summary():
    a = run_episodes(CFG, UniformRandom(), DenseModel(CFG, 1, 0), 500, seed=4, record=True)
    b = run_episodes(CFG, UniformRandom(), DenseModel(CFG, 1, 0), 500, seed=4, record=False)
    assert b.dataset is None
    assert a.summary.to_dict() == b.summary.to_dict()
    assert [x.agent_score for x in a.dataset] == b.episodes.agent_score.tolist()


def test_bad_arguments_and_illegal_actions():
    with pytest.raises(EngineError, match="episodes"):
        run_episodes(CFG, AlwaysAdvance(), AlwaysAdvance(), 0, seed=0)
    with pytest.raises(EngineError, match="seed"):
        run_episodes(CFG, AlwaysAdvance(), AlwaysAdvance(), 3, seed=-1)

    class Down(Policy):
        def act(self, obs, rng):
            return np.full(len(obs.me), DOWN)

    with pytest.raises(IllegalActionError):
        run_episodes(CFG, AlwaysAdvance(), Down(), 3, seed=0)
    ok = run_episodes(CFG, AlwaysAdvance(), Down(), 3, seed=0, illegal="stay")
    assert ok.summary.episodes == 3

    class Wrong(Policy):
        def act(self, obs, rng):
            return np.zeros(2, int)

    with pytest.raises(EngineError, match="shape"):
        run_episodes(CFG, Wrong(), AlwaysAdvance(), 3, seed=0)


def test_summary_reads_as_a_table_and_converts():
    from narrow_road.experiments.engine import run_episodes
    from narrow_road.grid.rules import GridConfig
    from narrow_road.registry import make_agent, make_humans
    cfg = GridConfig()
    r = run_episodes(cfg, make_agent("careful", cfg), make_humans("mixed", cfg), 400, 0, record=False)
    s = r.summary
    text = str(s)
    lines = text.splitlines()
    assert lines[0].startswith("careful vs mixed: 400 episodes, seed 0")
    row = next(x for x in lines if x.startswith("agent score"))
    assert f"{s.agent_score.mean:.3f}" in row and f"[{s.agent_score.low:.3f}, {s.agent_score.high:.3f}]" in row
    assert len(repr(s)) < 300 and "careful vs mixed" in repr(s) and "dataclass" not in repr(r)
    d = s.to_dict()
    assert d["agent_score"]["mean"] == s.agent_score.mean and d["collision_rate"]["k"] == s.collision_rate.k
    f = s.to_frame()
    assert f.loc["welfare", "value"] == s.welfare.mean and f.loc["collision rate", "n"] == 400
    assert f.loc["first through: human", "value"] == s.first["human"]
    assert abs(sum(s.first.values()) - 1) < 1e-12
