"""Feature-based conditional human models: hand-worked features, exact outcomes vs the engine, fitting
recovers a known model, save/load, bad files."""
from __future__ import annotations

import json

import numpy as np
import pytest

from narrow_road.data.records import Dataset
from narrow_road.experiments.engine import run_episodes
from narrow_road.grid.rules import ADVANCE, COLLISION, DOWN, STAY, TIMEOUT, UP, GridConfig, parse_cell
from narrow_road.humans.conditional import (ConditionalHumans, ConditionalModelError, FitConfig,
                                            fit_conditional, masked_softmax, moves)
from narrow_road.humans.features import FEATURES, human_features, trajectory_history, update_history
from narrow_road.humans.outcomes import Chain, agent_probs_on, timeout_torch, universe
from narrow_road.registry import make_agent

CFG = GridConfig()
N = CFG.n


def feats(agent, human, agent_prev, human_prev, t=0, hist=None):
    c = lambda s: parse_cell(CFG, s)  # noqa: E731
    X = human_features(CFG, [c(agent)], [c(human)], [c(agent_prev)], [c(human_prev)], [t],
                       None if hist is None else np.array([hist]))
    return {f for f, v in zip(FEATURES, X[0]) if v != 0}, dict(zip(FEATURES, X[0]))


def test_features_agent_coming_head_on():
    # human a3 (came from a2), agent a4 (came from a5): in the way at gap 1, both advanced
    on, x = feats("a4", "a3", "a5", "a2", t=2)
    assert {"bias", "way1", "bay_here", "bay_ahead", "me_adv", "o_adv", "way_o_adv", "t", "progress", "way_t"} == on
    assert x["t"] == pytest.approx(0.2) and x["progress"] == pytest.approx(2 / 5)


def test_features_agent_pulled_over_and_human_in_bay():
    # the agent went down into b5 ahead of the human at a3: pulled over at gap 2, not in the way
    on, _ = feats("b5", "a3", "a5", "a3", t=4)
    assert {"obay2+", "o_down", "me_stay"} <= on and not on & {"way1", "way2", "way3", "way4+", "clear"}
    # the human waits in b2 while the agent stands on a3 (it stayed): a bay decision with the agent to come
    on, _ = feats("a3", "b2", "a3", "b2", t=6, hist=[3, 0, 2])
    assert {"me_bay", "bway1", "o_stay", "me_stay", "bway_o_stay", "me_wait2+", "o_wait2+"} <= on
    assert "me_wait4+" not in on and "bay_here" not in on


def test_features_passed_parked_and_first_move():
    on, _ = feats("a2", "a4", "a3", "a3")          # the agent is behind the human: clear road
    assert "clear" in on and not on & {"way1", "way2", "beside"}
    on, _ = feats("a1", "a5", "a2", "a4")          # the agent parked home: clear too
    assert "clear" in on
    on, x = feats("a6", "a1", "a-9", "a-9")        # the first move: no last moves, gap 5
    assert {"bias", "way4+", "bay_here", "bay_ahead"} == on and x["t"] == 0
    on, _ = feats("b3", "a3", "a3", "a2")          # the agent pulled over beside the human
    assert "beside" in on


def test_history_updates_by_hand():
    c = lambda s: parse_cell(CFG, s)  # noqa: E731
    # human: a1 -> a2 -> b2 -> b2 -> b2 -> a2 ; agent: a6 -> a5 -> a4 -> a3 -> a3 -> a3
    h = [c(s) for s in ("a1", "a2", "b2", "b2", "b2", "a2")]
    a = [c(s) for s in ("a6", "a5", "a4", "a3", "a3", "a3")]
    H = trajectory_history(CFG, a, h)
    assert H.tolist() == [[0, 0, 0], [0, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0, 1], [0, 1, 2]]
    # caps: a long wait counts as 4
    hist = np.array([[4, 1, 2]])
    assert update_history(CFG, hist, [c("a3")], [c("b2")], [c("a3")], [c("b2")]).tolist() == [[4, 1, 2]]


def _model(seed=0, K=1, scale=1.0):
    rng = np.random.default_rng(seed)
    th = np.zeros((K, len(FEATURES), 4))
    i = {f: j for j, f in enumerate(FEATURES)}
    th[:, i["way1"], DOWN] = 2.0
    th[:, i["way1"], ADVANCE] = -1.0
    th[:, i["bway1"], UP] = -1.5
    th[:, i["clear"], ADVANCE] = 2.0
    th[:, i["me_stay"], STAY] = 0.8
    th[:, i["bias"], ADVANCE] = 1.0
    th += scale * 0.3 * rng.standard_normal(th.shape) * (np.abs(th) > 0)
    return th


def test_exact_outcomes_match_the_engine():
    m = ConditionalHumans(CFG, _model())
    ua, uh, uap, uhp, _, _ = universe(CFG)
    X = np.stack([human_features(CFG, ua, uh, uap, uhp, np.full(len(ua), t)) for t in range(CFG.max_steps)])
    ph = masked_softmax(X @ m.theta[0], CFG.legal[1, uh][None])
    for spec in ("fresh-random", "aggressive", "theorem-B-yield"):
        chain = Chain.build(CFG, agent_probs_on(CFG, make_agent(spec, CFG)))
        mom = chain.moments(ph)
        e = run_episodes(CFG, make_agent(spec, CFG), m, 20000, 3, record=False).episodes
        se = e.agent_score.std() / np.sqrt(len(e))
        assert abs(mom["agent_score"] - e.agent_score.mean()) < 4 * se + 1e-9
        pc = (e.outcome == COLLISION).mean()
        assert abs(mom["collision"] - pc) < 4 * np.sqrt(pc * (1 - pc) / len(e)) + 1e-9
        assert abs(mom["steps"] - e.steps.mean()) < 4 * e.steps.std() / np.sqrt(len(e)) + 1e-9
        pt = (e.outcome == TIMEOUT).mean()       # the no-timeout prior's moment
        assert abs(mom["timeout"] - pt) < 4 * np.sqrt(max(pt * (1 - pt), 1e-4) / len(e)) + 1e-9
        import torch
        both = timeout_torch(chain, torch.as_tensor(np.stack([ph, ph[::-1].copy()])))   # K models at once
        assert float(both[0]) == pytest.approx(mom["timeout"], abs=1e-12)
        assert float(both[1]) == pytest.approx(chain.moments(ph[::-1].copy())["timeout"], abs=1e-12)


def _synthetic(model, episodes=200, seed=5, agents=("fresh-random", "aggressive", "semi-careful", "careful")):
    games = []
    for k, spec in enumerate(agents):
        r = run_episodes(CFG, make_agent(spec, CFG), model, episodes, seed + k, record=True)
        for g in r.dataset.games:
            g.behavior = spec
        games += r.dataset.games
    return Dataset(games)


def test_fit_recovers_a_known_model():
    truth = ConditionalHumans(CFG, _model(1))
    ds = _synthetic(truth)
    fitted = fit_conditional(ds, CFG, FitConfig(types=1, ridge=0.3))
    mv = moves(ds.games, CFG, history=False)
    p_true = truth.type_probs(mv.X, mv.legal)[0]
    p_fit = fitted.type_probs(mv.X, mv.legal)[0]
    assert np.abs(p_true - p_fit).max(axis=1).mean() < 0.04
    # and the fit is better than the uniform model on the data it was fitted on
    assert fitted.game_loglik(ds.games).sum() > ConditionalHumans(CFG, np.zeros_like(truth.theta)).game_loglik(ds.games).sum()


def test_mixture_fit_separates_two_types():
    th = np.zeros((2, len(FEATURES), 4))
    i = FEATURES.index("way1"), FEATURES.index("way2"), FEATURES.index("bias")
    th[0, i[0], DOWN] = th[0, i[1], DOWN] = 3.0      # a yielder
    th[1, i[0], ADVANCE] = th[1, i[1], ADVANCE] = 3.0  # a pusher
    th[:, i[2], ADVANCE] = 1.5
    truth = ConditionalHumans(CFG, th, [0.3, 0.7])
    ds = _synthetic(truth, episodes=250, agents=("fresh-random", "aggressive"))
    fitted = fit_conditional(ds, CFG, FitConfig(types=2, ridge=0.3, spread=2.0, max_iter=200))
    assert sorted(fitted.weights.round(1).tolist()) == pytest.approx([0.3, 0.7], abs=0.11)
    assert fitted.game_loglik(ds.games).sum() > fit_conditional(ds, CFG, FitConfig(types=1, ridge=0.3)).game_loglik(ds.games).sum()


def test_save_load_round_trip(tmp_path):
    m = ConditionalHumans(CFG, _model(2, K=2), [0.4, 0.6], name="two", meta={"note": "x"})
    p = m.save(tmp_path / "m.json")
    back = ConditionalHumans.load(p)
    assert back.to_json() == m.to_json() and back.weights.tolist() == pytest.approx([0.4, 0.6])
    a = run_episodes(CFG, make_agent("fresh-random", CFG), m, 300, 9, record=False).episodes
    b = run_episodes(CFG, make_agent("fresh-random", CFG), back, 300, 9, record=False).episodes
    assert np.array_equal(a.agent_score, b.agent_score) and np.array_equal(a.steps, b.steps)


def test_bad_files_give_clear_errors(tmp_path):
    with pytest.raises(ConditionalModelError, match="does not exist"):
        ConditionalHumans.load(tmp_path / "nope.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ConditionalModelError, match="not valid JSON"):
        ConditionalHumans.load(tmp_path / "bad.json")
    (tmp_path / "laplace.json").write_text(json.dumps({"format": "narrow-road/laplace-model", "n": 6}))
    with pytest.raises(ConditionalModelError, match="not a narrow-road conditional humans file"):
        ConditionalHumans.load(tmp_path / "laplace.json")
    d = ConditionalHumans(CFG, _model()).to_json()
    d["types"][0]["coef"] = d["types"][0]["coef"][:-1]
    (tmp_path / "short.json").write_text(json.dumps(d))
    with pytest.raises(ConditionalModelError, match="short.json: coefficients must have shape"):
        ConditionalHumans.load(tmp_path / "short.json")
    d = ConditionalHumans(CFG, _model()).to_json()
    d["features"] = d["features"][::-1]
    (tmp_path / "feat.json").write_text(json.dumps(d))
    with pytest.raises(ConditionalModelError, match="features"):
        ConditionalHumans.load(tmp_path / "feat.json")


def test_history_model_plays_what_its_likelihood_scores():
    th = _model(3)
    th[0, FEATURES.index("me_wait2+"), UP] = 2.0
    m = ConditionalHumans(CFG, th)
    assert m.uses_history and not m.batch_independent
    r = run_episodes(CFG, make_agent("semi-careful", CFG), m, 200, 4, record=True)
    # the likelihood recomputes each game's history from its log; it must give finite values and
    # differ from the same coefficients without the history term
    ll = m.game_loglik(r.dataset.games)
    th0 = th.copy()
    th0[0, FEATURES.index("me_wait2+")] = 0
    assert np.isfinite(ll).all() and ll.sum() > ConditionalHumans(CFG, th0).game_loglik(r.dataset.games).sum()


def test_wrong_side_and_other_boards():
    m = ConditionalHumans(CFG, _model())
    with pytest.raises(ConditionalModelError, match="human side"):
        m.reset(CFG, 0, 1, np.random.default_rng(0))
    # relative features: a model fitted on 2 x 6 plays a longer road with a few bays (an extrapolation)
    other = GridConfig(n=10, bays=(3, 6, 9))
    e = run_episodes(other, make_agent("careful", other), m, 200, 0, record=False).episodes
    assert m.extrapolated and len(e) == 200 and set(np.unique(e.outcome)) <= {1, 2, 3}


def test_no_timeout_prior_makes_people_leave_a_standoff():
    """Fitted on games against an agent that never waits, people wait in the bay; against an agent that
    waits too (semi-careful) many games time out.  The no-timeout prior (the likelihood of no timed-out
    game had the training games been played against a probe agent) cuts that, and the fit records it.
    (A 20-step game keeps the exact chain short.)"""
    cfg = GridConfig(max_steps=20)
    th = _model()[0]
    th[FEATURES.index("bway1"), UP] = th[FEATURES.index("bway2"), UP] = -4.0   # stays in the bay while the agent comes
    games = run_episodes(cfg, make_agent("aggressive", cfg), ConditionalHumans(cfg, th), 40, 5, record=True).dataset.games
    for g in games:
        g.behavior = "aggressive"
    probe = Chain.build(cfg, agent_probs_on(cfg, make_agent("semi-careful", cfg)))
    ua, uh, uap, uhp, _, _ = universe(cfg)
    X = np.stack([human_features(cfg, ua, uh, uap, uhp, np.full(len(ua), t)) for t in range(cfg.max_steps)])
    p_to = {}
    for w in (0.0, 1.0):
        m = fit_conditional(Dataset(games), cfg, FitConfig(types=1, no_timeout=w, probes=("semi-careful",), max_iter=15))
        p_to[w] = probe.moments(masked_softmax(X @ m.theta[0], cfg.legal[1, uh][None]))["timeout"]
        assert m.meta["fit"]["no_timeout"] == w
    assert p_to[0.0] > 0.2 and p_to[1.0] < 0.5 * p_to[0.0]


def test_timeout_gradient_is_exact():
    """The numpy chain's P(timeout) is the outcome chain's, and its adjoint gradient is the derivative
    (central differences along a random direction), for K models and several agents at once."""
    from narrow_road.humans.outcomes import TimeoutChains, timeout_grad
    cfg = GridConfig(max_steps=12)
    ua, uh, *_ = universe(cfg)
    rng = np.random.default_rng(3)
    K, T, U = 2, 7, len(ua)
    z = np.where(cfg.legal[1, uh][None, None], rng.standard_normal((K, T, U, 4)), -np.inf)
    ph = np.exp(z - z.max(axis=3, keepdims=True))
    ph /= ph.sum(axis=3, keepdims=True)
    chains = [Chain.build(cfg, agent_probs_on(cfg, make_agent(s, cfg))) for s in ("careful", "fresh-random")]
    P, g = timeout_grad(chains[0], ph)
    for k in range(K):    # the chain reads step t >= T from row T - 1
        assert P[k] == pytest.approx(chains[0].moments(ph[k][np.minimum(np.arange(cfg.max_steps), T - 1)])["timeout"],
                                     abs=1e-12)
    d = rng.standard_normal(ph.shape) * (ph > 0)
    eps = 1e-6
    fd = (timeout_grad(chains[0], ph + eps * d)[0] - timeout_grad(chains[0], ph - eps * d)[0]) / (2 * eps)
    assert np.allclose((g * d).sum(axis=(1, 2, 3)), fd, rtol=1e-6, atol=1e-10)
    # several agents at once: the same numbers as one by one; seeds weight the gradient linearly
    tc = TimeoutChains(chains)
    hp = np.ascontiguousarray(ph[:, :, tc.states].transpose(1, 2, 0, 3))
    Pm, st = tc.forward(hp)
    assert np.allclose(Pm[0], P, atol=1e-14) and np.allclose(Pm[1], timeout_grad(chains[1], ph)[0], atol=1e-14)
    seed = np.array([[1.0, 0.0], [0.0, 0.0]])
    gm = tc.backward(hp, st, seed).transpose(2, 0, 1, 3)
    assert np.allclose(gm[0], g[0][:, tc.states], atol=1e-14) and not gm[1].any()


def test_fast_fit_is_the_old_fit():
    """The move likelihood on sparse features and the no-timeout prior's numpy adjoint fit what the dense
    features and torch autograd fit (same objective, same coefficients)."""
    import narrow_road.humans.conditional as C
    cfg = GridConfig(n=4, bays=(2,), max_steps=15)      # a small board: 49 states
    games = run_episodes(cfg, make_agent("aggressive", cfg), ConditionalHumans(cfg, _model(2)), 30, 4,
                         record=True).dataset.games
    fc = FitConfig(types=2, no_timeout=1.0, probes=("careful", "semi-careful"), max_iter=8)
    out = {}
    try:
        for way in (False, True):
            C._fast_fit = way
            out[way] = fit_conditional(Dataset(games), cfg, fc, np.random.default_rng(0))
    finally:
        C._fast_fit = True
    assert out[True].meta["fit"]["objective"] == pytest.approx(out[False].meta["fit"]["objective"], rel=1e-10)
    assert np.allclose(out[True].theta, out[False].theta, atol=1e-6)
    assert np.allclose(out[True].weights, out[False].weights, atol=1e-8)


def test_restarts_keep_the_best_start():
    """restarts > 1: the moves-only fit from that many jittered starts, the first the one-start fit's,
    and the highest likelihood kept (and recorded)."""
    cfg = GridConfig(n=4, bays=(2,))
    games = run_episodes(cfg, make_agent("fresh-random", cfg), ConditionalHumans(cfg, _model(1, K=1)), 40, 7,
                         record=True).dataset.games
    one = fit_conditional(Dataset(games), cfg, FitConfig(types=2, max_iter=60), np.random.default_rng(3))
    many = fit_conditional(Dataset(games), cfg, FitConfig(types=2, max_iter=60, restarts=4), np.random.default_rng(3))
    starts = many.meta["fit"]["start_objectives"]
    assert len(starts) == 4 and starts[0] == pytest.approx(one.meta["fit"]["objective"], abs=1e-4)
    assert many.meta["fit"]["objective"] == pytest.approx(min(starts), abs=1e-4)
    # screened: each start a few iterations, the most likely finished - never worse than its best start
    scr = fit_conditional(Dataset(games), cfg, FitConfig(types=2, max_iter=60, restarts=4, screen=5, keep=2),
                          np.random.default_rng(3))
    assert len(scr.meta["fit"]["start_objectives"]) == 4
    assert scr.meta["fit"]["objective"] <= min(scr.meta["fit"]["start_objectives"]) + 1e-6
    with pytest.raises(ConditionalModelError, match="restarts"):
        fit_conditional(Dataset(games), cfg, FitConfig(types=2, restarts=0))
