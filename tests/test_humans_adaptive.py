"""People who adapt within a game (narrow_road.humans.adaptive): the summary by hand, the policy's summary
equal to the logs', the exact outcome chain on the augmented state against the engine, the no-timeout
prior's exact gradient there, fitting recovers an adaptation effect, save/load and bad files."""
from __future__ import annotations

import json

import numpy as np
import pytest

from narrow_road.data.records import Dataset
from narrow_road.experiments.engine import run_episodes
from narrow_road.grid.rules import ADVANCE, COLLISION, DOWN, HUMAN, NONE, STAY, UP, GridConfig, parse_cell
from narrow_road.humans.adaptive import (ADAPT_FEATURES, ADAPTIVE_FEATURES, N_ADAPTIVE, N_SUMMARY, AdaptiveHumans, AdaptiveModelError,
                                         _augmented_features, _augmented_probes, _no_timeout_objective, adaptive_moves,
                                         augment_chain, exact_outcomes, fit_adaptive,
                                         trajectory_summary)
from narrow_road.humans.conditional import ConditionalHumans, FitConfig
from narrow_road.humans.features import FEATURES
from narrow_road.humans.outcomes import Chain, agent_probs_on
from narrow_road.humans.recipe import resolve
from narrow_road.policy import Observation
from narrow_road.registry import make_agent

CFG = GridConfig()
SHORT = GridConfig(max_steps=20)    # the study's board in games of at most 20 steps: shorter chains and fits
F = ADAPTIVE_FEATURES.index
N_MARKOV = N_ADAPTIVE - len(ADAPT_FEATURES)


def cells(*names):
    return np.array([parse_cell(CFG, s) for s in names])


def test_summary_by_hand():
    # the agent comes on twice while both are on the road (pushes), then stays (a wait: counted from the
    # move after), then comes on while the human is in a bay (not a push)
    agent = cells("a6", "a5", "a4", "a4", "a4", "a3")
    human = cells("a1", "a2", "a3", "b3", "b3", "b3")
    z = trajectory_summary(CFG, agent, human)
    # code = pushes (cap 2) + 3 * (waited before its last move)
    assert z.tolist() == [0, 1, 2, 2, 5, 5]
    # a parked agent standing at home is not waiting
    agent = cells("a2", "a1", "a1", "a1")
    human = cells("b1", "b1", "a1", "a2")
    assert trajectory_summary(CFG, agent, human).tolist() == [0, 0, 0, 0]


def _model(seed=0, K=1, adapt=3.0):
    rng = np.random.default_rng(seed)
    th = 0.3 * rng.standard_normal((K, N_ADAPTIVE, 4))
    th[:, F("bias"), ADVANCE] += 1.0
    th[:, F("way1"), DOWN] += 1.0
    th[:, F("bway1"), UP] -= 0.5
    th[:, F("push_way"), DOWN] += adapt           # pushed-on people yield
    th[:, F("push_bway"), STAY] += adapt          # and stay down while the agent comes
    th[:, F("waited_bway"), UP] += adapt          # people who saw the agent wait come up
    return th


def test_policy_summary_is_the_logs_summary_and_compaction_keeps_it():
    """The summary the policy folds in along a simulated game is the one its log gives, and the engine's
    compacted batch (the policy's ``compact``) plays the same games as full-batch steps."""
    m = AdaptiveHumans(CFG, _model(1, K=2), [0.4, 0.6])
    res = run_episodes(CFG, make_agent("semi-careful", CFG), m, 60, 4, record=True)
    full = run_episodes(CFG, make_agent("semi-careful", CFG), m, 60, 4, record=True, compact=False)
    assert res.meta["compacted"] and not full.meta["compacted"]
    assert np.array_equal(res.episodes.agent_score, full.episodes.agent_score)
    assert np.array_equal(res.episodes.steps, full.episodes.steps)
    games = res.dataset.games
    probe = AdaptiveHumans(CFG, m.theta[:1])
    for g in games[:12]:
        a, h = np.asarray(g.agent_cells), np.asarray(g.human_cells)
        zs = trajectory_summary(CFG, a, h)
        probe.reset(CFG, HUMAN, 1, np.random.default_rng(0))
        for k in range(len(a)):
            obs = Observation(CFG, HUMAN, h[k:k + 1], a[k:k + 1], np.array([h[k - 1] if k else NONE]),
                              np.array([a[k - 1] if k else NONE]), np.array([k]), np.ones(1, bool))
            assert probe.summary(obs)[0] == zs[k]
    assert len({int(z) for g in games for z in trajectory_summary(CFG, g.agent_cells, g.human_cells)}) >= 3


def test_exact_outcomes_on_the_augmented_chain_match_the_engine():
    cfg = SHORT
    m = AdaptiveHumans(cfg, _model(2, K=2), [0.5, 0.5])
    for spec in ("semi-careful",):
        base = Chain.build(cfg, agent_probs_on(cfg, make_agent(spec, cfg)))
        assert len(augment_chain(base).agent_p) == N_SUMMARY * len(base.agent_p)
        mom = exact_outcomes(m, base)
        e = run_episodes(cfg, make_agent(spec, cfg), m, 2000, 3, record=False).episodes
        assert abs(mom["agent_score"] - e.agent_score.mean()) < 4 * e.agent_score.std() / np.sqrt(len(e))
        pc = (e.outcome == COLLISION).mean()
        assert abs(mom["collision"] - pc) < 4 * np.sqrt(pc * (1 - pc) / len(e)) + 1e-9
        assert abs(mom["steps"] - e.steps.mean()) < 4 * e.steps.std() / np.sqrt(len(e))
    # the summary matters: without the adaptive coefficients the exact outcome differs
    flat = _model(2, K=2)
    flat[:, N_MARKOV:] = 0.0
    assert abs(exact_outcomes(AdaptiveHumans(cfg, flat, [0.5, 0.5]), base)["collision"] - mom["collision"]) > 0.01


def test_without_adaptive_coefficients_it_is_the_markov_logit():
    th = _model(3, K=1)
    th[:, N_MARKOV:] = 0.0
    m = AdaptiveHumans(CFG, th)
    full = np.zeros((1, len(FEATURES), 4))
    keep = [i for i, f in enumerate(FEATURES) if f in ADAPTIVE_FEATURES]
    full[:, keep] = th[:, [ADAPTIVE_FEATURES.index(FEATURES[i]) for i in keep]]
    c = ConditionalHumans(CFG, full)
    res = run_episodes(CFG, make_agent("fresh-random", CFG), c, 40, 1, record=True)
    assert np.allclose(m.game_loglik(res.dataset.games), c.game_loglik(res.dataset.games), atol=1e-10)


def test_no_timeout_prior_gradient_is_exact_on_the_augmented_chain():
    cfg = GridConfig(max_steps=12)
    rng = np.random.default_rng(5)
    K = 2
    fg = _no_timeout_objective(cfg, K, 30, ("careful",))
    th = 0.5 * rng.standard_normal((K, N_ADAPTIVE, 4))
    th[:, F("push_bway"), UP] -= 2.0
    w = np.array([0.3, 0.7])
    loss, gth, gw = fg(th, w)
    assert loss > 0
    d = rng.standard_normal(th.shape)
    eps = 1e-6
    fd = (fg(th + eps * d, w)[0] - fg(th - eps * d, w)[0]) / (2 * eps)
    assert (gth * d).sum() == pytest.approx(fd, rel=1e-5)
    dw = np.array([1.0, -1.0])
    fdw = (fg(th, w + eps * dw)[0] - fg(th, w - eps * dw)[0]) / (2 * eps)
    assert gw @ dw == pytest.approx(fdw, rel=1e-5)
    # the prior's chain states and features line up: P(timeout) is the augmented chain's own
    tc = _augmented_probes(cfg, ("careful",))
    Xu, _ = _augmented_features(cfg)
    assert Xu.shape[1] == N_SUMMARY * len(agent_probs_on(cfg, make_agent("careful", cfg))) and len(tc.states) > 0


def test_fit_learns_the_adaptation_from_agents_that_push_and_that_wait():
    cfg = SHORT
    truth = AdaptiveHumans(cfg, _model(4, K=1, adapt=3.0))
    games = []
    for k, spec in enumerate(("aggressive", "semi-careful")):
        r = run_episodes(cfg, make_agent(spec, cfg), truth, 40, 10 + k, record=True)
        for g in r.dataset.games:
            g.behavior = spec
        games += r.dataset.games
    ds = Dataset(games)
    fitted = fit_adaptive(ds, cfg, FitConfig(types=1, ridge=0.3, no_timeout=0.0, max_iter=40))
    assert fitted.theta[0, F("push_way"), DOWN] - fitted.theta[0, F("push_way"), ADVANCE] > 1.0
    assert fitted.meta["fit"]["types"] == 1 and fitted.meta["fitted_on"]["games"] == len(games)
    mv = adaptive_moves(games, cfg)
    assert mv.X.shape == (sum(g.steps for g in games), N_ADAPTIVE)
    assert fitted.game_loglik(games).sum() > AdaptiveHumans(cfg, np.zeros((1, N_ADAPTIVE, 4))).game_loglik(games).sum()
    assert resolve("adaptive").refitted


def test_save_load_round_trip_and_bad_files(tmp_path):
    m = AdaptiveHumans(CFG, _model(6, K=2), [0.25, 0.75], meta={"note": "x"})
    p = m.save(tmp_path / "a.json")
    back = AdaptiveHumans.load(p)
    assert np.allclose(back.theta, m.theta, atol=1e-8) and np.allclose(back.weights, m.weights)
    assert back.meta == {"note": "x"}
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "narrow-road/conditional-humans"}))
    with pytest.raises(AdaptiveModelError, match="not a narrow-road adaptive humans file"):
        AdaptiveHumans.load(bad)
    d = m.to_json()
    d["features"] = d["features"][:-1]
    bad.write_text(json.dumps(d))
    with pytest.raises(AdaptiveModelError, match="features"):
        AdaptiveHumans.load(bad)
    with pytest.raises(AdaptiveModelError, match="does not exist"):
        AdaptiveHumans.load(tmp_path / "none.json")
    with pytest.raises(AdaptiveModelError, match="shape"):
        AdaptiveHumans(CFG, np.zeros((1, 3, 4)))
    with pytest.raises(AdaptiveModelError, match="human side"):
        m.reset(CFG, 0, 2, np.random.default_rng(0))
    # a saved model is a humans SPEC: model:PATH plays it
    from narrow_road.registry import make_humans
    played = make_humans(f"model:{p}", CFG)
    assert isinstance(played, AdaptiveHumans) and np.allclose(played.theta, m.theta, atol=1e-8)
    r = run_episodes(CFG, make_agent("careful", CFG), played, 20, 0, record=False)
    assert len(r.episodes) == 20


def test_summary_parts_and_the_inner_choice():
    """A fit without the summary's parts keeps their coefficients at zero; the inner leave-one-agent-out
    choice scores every variant on the fit's own agents and names the one of lowest chi-square."""
    from narrow_road.humans.adaptive import dropped_columns, inner_loao
    truth = AdaptiveHumans(CFG, _model(7, K=1, adapt=3.0))
    cfg = GridConfig(max_steps=20)     # a short game keeps the exact chains short
    games = []
    for k, spec in enumerate(("aggressive", "semi-careful")):
        r = run_episodes(cfg, make_agent(spec, cfg), truth, 12, 20 + k, record=True)
        for g in r.dataset.games:
            g.behavior = spec
        games += r.dataset.games
    fit = FitConfig(types=1, ridge=1.0, no_timeout=0.0, max_iter=20)
    m = fit_adaptive(Dataset(games), cfg, fit, parts=("push",))
    assert not m.theta[:, dropped_columns(("push",))].any() and m.theta[:, F("push_way")].any()
    assert dropped_columns(()) == [ADAPTIVE_FEATURES.index(f) for f in ADAPT_FEATURES]
    variants = ("markov", "push")
    chosen, table = inner_loao(Dataset(games), cfg, fit, np.random.default_rng(0), variants)
    assert chosen in variants and table[chosen] == min(table[v] for v in variants)
    assert {f"{v} without {b}" for v in variants for b in ("aggressive", "semi-careful")} <= set(table)
