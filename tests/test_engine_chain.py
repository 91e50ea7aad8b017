"""The engine's Markov-chain path (experiments.chain) plays exactly the games of the general loop.

The record-less path of a deterministic tabulated agent goes through the chain when the human is a
tabulated model (Laplace) or a typed one (an ensemble of conditional models, the study model's shape:
a participant type drawn per game, a distribution per type, step and state); recording forces the
general loop.  Same seed: the same per-episode arrays, for several boards, seeds and compaction on/off."""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from narrow_road.experiments.engine import run_episodes
from narrow_road.grid.rules import GridConfig
from narrow_road.humans.conditional import HISTORY_FEATURES, ConditionalHumans
from narrow_road.humans.ensemble import HumansEnsemble
from narrow_road.humans.features import N_FEATURES
from narrow_road.registry import make_agent

FIELDS = ("agent_score", "human_score", "outcome", "steps", "first", "agent_home_t")


def _conditional(cfg, k, seed, history=False, name="c"):
    rng = np.random.default_rng(seed)
    theta = rng.normal(0, 1.5, (k, N_FEATURES, 4))
    if not history:
        theta[:, HISTORY_FEATURES] = 0.0
    return ConditionalHumans(cfg, theta, rng.dirichlet(np.ones(k)), name=name)


@lru_cache(maxsize=None)
def _ensemble(cfg):
    """Two conditional members (3 and 2 types), built once per board (their tables are the cost)."""
    return HumansEnsemble([_conditional(cfg, 3, 1, name="a"), _conditional(cfg, 2, 2, name="b")], [0.6, 0.4])


def _same(fast, slow):
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(fast.episodes, f), getattr(slow.episodes, f), err_msg=f)


@pytest.mark.parametrize("cfg", [GridConfig(), GridConfig(n=5, bays=(2, 4), max_steps=12)])
@pytest.mark.parametrize("compact", [True, False])
def test_typed_ensemble_chain_is_the_general_loop(cfg, compact):
    humans = _ensemble(cfg)
    for agent, seed in (("careful", 0), ("aggressive", 7)):
        a = make_agent(agent, cfg)
        fast = run_episodes(cfg, a, humans, 2000, seed, record=False, compact=compact)
        slow = run_episodes(cfg, a, humans, 2000, seed, record=True, compact=compact)
        assert fast.meta["chain"] and not slow.meta["chain"]
        _same(fast, slow)
        assert len(set(fast.episodes.outcome.tolist())) > 1          # not a degenerate game


def test_tabulated_laplace_chain_is_the_general_loop():
    from _engine_policies import Participants, UniformRandom
    from narrow_road.humans.laplace import LaplaceModel
    cfg = GridConfig()
    model = LaplaceModel.fit(run_episodes(cfg, UniformRandom(), Participants(), 300, seed=0).dataset, velocity=True)
    for agent in ("careful", "semi-aggressive"):
        fast = run_episodes(cfg, make_agent(agent, cfg), model, 3000, 5, record=False)
        slow = run_episodes(cfg, make_agent(agent, cfg), model, 3000, 5, record=True)
        assert fast.meta["chain"] and not slow.meta["chain"]
        _same(fast, slow)


def test_members_the_chain_cannot_play_leave_it_to_the_general_loop():
    cfg = GridConfig()
    hist = HumansEnsemble([_conditional(cfg, 2, 3, history=True)])
    assert hist.members[0].uses_history
    r = run_episodes(cfg, make_agent("careful", cfg), hist, 500, 1, record=False)
    assert not r.meta["chain"]
    _same(r, run_episodes(cfg, make_agent("careful", cfg), hist, 500, 1, record=True))


def test_legal_cumsum_is_numpys_sum_and_cumsum_to_the_bit():
    """The ensemble's per-state tables (sample_legal's arithmetic for every row at once) equal numpy's
    where / sum / divide / cumsum bit for bit: on random tables with illegal entries and on the shipped study's."""
    from narrow_road.grid.rules import HUMAN
    from narrow_road.humans.ensemble import legal_cumsum
    from narrow_road.humans.outcomes import universe
    from narrow_road.registry import make_humans

    def ref(P, legal):
        q = np.where(legal, P, 0.0)
        return np.cumsum(q / q.sum(axis=-1, keepdims=True), axis=-1)

    rng = np.random.default_rng(5)
    for shape in [(7, 4), (3, 5, 11, 4)]:
        legal = rng.random(shape[-2:]) < 0.7
        legal[:, 0] = True
        P = rng.random(shape) ** 3 * 10.0 ** rng.integers(-8, 3, shape)
        assert np.array_equal(legal_cumsum(P, legal).view(np.int64), ref(P, legal).view(np.int64))
    cfg = GridConfig()
    m = make_humans("study", cfg).members[0]
    _, P = m._tables(cfg)
    legal = cfg.legal[HUMAN, universe(cfg)[1]]
    assert np.array_equal(legal_cumsum(P, legal).view(np.int64), ref(P, legal).view(np.int64))
