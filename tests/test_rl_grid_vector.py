"""GridRoad-v0's native vector env: the same episodes as single envs from the same seeds, gymnasium's
autoreset, and the generator bookkeeping that makes it exact."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from narrow_road.grid.rules import GridConfig
from _vector_env_play import _same_infos, _step_both, gappy_seeds
from narrow_road.rl.grid_vector import GridRoadVectorEnv, RowStreams


def _laplace():
    from narrow_road.planning.agents import default_model
    return default_model(GridConfig(), velocity=True)


@pytest.mark.parametrize("humans, obs_type, beta", [
    ("laplace", "cells", 1.0),             # stochastic table: one uniform per move from each env's generator
    ("agent:semi-careful", "index", 0.5),  # deterministic table
    ("local-uniform", "cells", 0.3),       # the local uniform-random human
    ("mixed", "cells", 0.5),               # a population: each env's participant, its own generator
    ("study-fit", "index", 1.0),
    (None, "cells", 0.5),                  # the default (study: an ensemble, each env's own batch-1 path)
])
def test_native_vector_env_equals_sync_vector_env_of_single_envs(humans, obs_type, beta):
    kw = dict(obs_type=obs_type, beta=beta)
    n = 5
    if humans == "laplace":
        ref = gym.vector.SyncVectorEnv([lambda: gym.make("narrow_road/GridRoad-v0", humans=_laplace(), **kw)
                                        for _ in range(n)])
        own = GridRoadVectorEnv(n, humans=_laplace(), **kw)
    else:
        ref = gym.make_vec("narrow_road/GridRoad-v0", num_envs=n, vectorization_mode="sync", humans=humans, **kw)
        own = gym.make_vec("narrow_road/GridRoad-v0", num_envs=n, vectorization_mode="vector_entry_point",
                           humans=humans, **kw)
        assert isinstance(own, GridRoadVectorEnv)
    assert own.observation_space == ref.observation_space and own.action_space == ref.action_space
    assert own.metadata["autoreset_mode"] == ref.metadata["autoreset_mode"]
    # a second seeded reset mid-run, then reset without a seed
    ends = _step_both(ref, own, 400, seed=11, resets={200: 3, 300: None}, p_legal=0.9, rng_seed=0)
    assert ends > 40          # many autoresets on the way
    ref.close()
    own.close()


@pytest.mark.parametrize("block", [8, 64])
def test_row_streams_draw_what_the_generators_would(block):
    """Blocks that grow, are topped up, handed back (generator) mid-block and restart small; draws for some
    rows, for all rows (the budget), for one row, given back: the same draws as the generators'."""
    gens = [np.random.default_rng(s) for s in (1, 2, 3)]
    twins = [np.random.default_rng(s) for s in (1, 2, 3)]
    rs = RowStreams(gens, block=block)
    got = [[], [], []]
    rng = np.random.default_rng(9)
    for step in range(400):
        kind = rng.integers(4)
        if kind == 0:
            rows = np.flatnonzero(rng.random(3) < 0.7)
            if len(rows):
                for r, u in zip(rows.tolist(), rs.uniform(rows).tolist()):
                    got[r].append(("u", u))
        elif kind == 1:                       # every row; sometimes one of them gives its uniform back
            u = rs.uniform().tolist()
            back = int(rng.integers(4))
            if back < 3:
                rs.unuse(np.array([back]))
            for r in range(3):
                if r != back:
                    got[r].append(("u", u[r]))
        elif kind == 2:
            r = int(rng.integers(3))
            got[r].append(("u", rs.uniform_one(r)))
        if step % 7 == 3:                     # another kind of draw straight from the generator
            got[1].append(("i", int(rs.generator(1).integers(10 ** 6))))
    for r, log in enumerate(got):
        want = [("u", twins[r].random()) if kind == "u" else ("i", int(twins[r].integers(10 ** 6)))
                for kind, _ in log]
        assert log == want


def test_actions_are_checked_and_seeds_listed():
    env = GridRoadVectorEnv(3, humans="agent:careful")
    env.reset(seed=[4, 5, 6])
    with pytest.raises(ValueError, match="0..3"):
        env.step(np.array([0, 7, 1]))
    with pytest.raises(ValueError, match="integers"):
        env.step(np.array([0.5, 1, 1]))
    with pytest.raises(ValueError, match="expected 3 actions"):
        env.step(np.array([0, 1]))
    with pytest.raises(ValueError, match="seed list"):
        env.reset(seed=[1, 2])
    obs, *_ = env.step(np.array([1, 1, 1]))
    assert obs.shape == (3, 4)


def test_sb3_runs_on_it():
    from stable_baselines3.common.vec_env import VecEnv  # noqa: F401 - SB3 is installed
    env = gym.make_vec("narrow_road/GridRoad-v0", num_envs=16, vectorization_mode="vector_entry_point",
                       humans="agent:careful")
    obs, _ = env.reset(seed=0)
    total = 0.0
    for _ in range(100):
        obs, r, te, tr, info = env.step(env.action_space.sample())
        total += r.sum()
    assert np.isfinite(total)


@pytest.mark.parametrize("humans", ["mixed", "agent:careful"])
def test_participant_info_and_config_are_the_single_envs(humans):
    """config= reaches the native vector env, and info["participant"] (each game's drawn human) is what a
    SyncVectorEnv of single envs batches, through resets and autoresets."""
    n, kw = 4, dict(config={"humans": humans, "beta": 0.5})
    ref = gym.make_vec("narrow_road/GridRoad-v0", num_envs=n, vectorization_mode="sync", **kw)
    own = gym.make_vec("narrow_road/GridRoad-v0", num_envs=n, vectorization_mode="vector_entry_point", **kw)
    assert isinstance(own, GridRoadVectorEnv) and own.beta == 0.5 and own.humans_spec == humans
    (_, i1), (_, i2) = ref.reset(seed=5), own.reset(seed=5)
    _same_infos(i1, i2)
    single = [gym.make("narrow_road/GridRoad-v0", **kw) for _ in range(n)]
    for i, e in enumerate(single):
        p = e.reset(seed=5 + i)[1]["participant"]
        assert {k: v[i] for k, v in i2["participant"].items() if not k.startswith("_")
                and i2["participant"]["_" + k][i]} == p
    types = set()
    for step in range(60):
        a = np.array([np.flatnonzero(m)[0] for m in i2["action_mask"]])
        r1, r2 = ref.step(a), own.step(a)
        i1, i2 = r1[4], r2[4]
        _same_infos(i1, i2)
        types |= set(i2["participant"]["type"].tolist())
    assert len(types) >= (2 if humans == "mixed" else 1)
    ref.close()
    own.close()


@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("tail", [0, 1000])
@pytest.mark.parametrize("humans", ["laplace", "agent:careful", "local-uniform"])
def test_step_table_forms_and_play_out_paths_equal_single_envs(monkeypatch, fused, tail, humans):
    """The step tables over the velocity state (fused) and over cell pairs (large boards) and the parked
    agent's play-out on arrays (tail 0) and in Python scalars (tail 1000) all give the single env's episodes,
    timeouts (a short cap) included."""
    from narrow_road.rl import grid_vector
    monkeypatch.setattr(grid_vector, "TAIL", tail)
    if not fused:
        monkeypatch.setattr(grid_vector, "FUSED_MAX", 0)
    n, kw = 24, dict(max_steps=9, beta=0.3)
    h = _laplace if humans == "laplace" else (lambda: humans)
    ref = gym.vector.SyncVectorEnv([lambda: gym.make("narrow_road/GridRoad-v0", humans=h(), **kw) for _ in range(n)])
    own = GridRoadVectorEnv(n, humans=h(), **kw)
    assert own._mv.fused is fused
    assert own._mode == {"laplace": "table", "agent:careful": "table", "local-uniform": "uniform",
                         "study": "ensemble"}[humans]
    assert _step_both(ref, own, 40) > 30


def test_a_short_board_with_few_bays_equals_single_envs():
    kw = dict(n=4, bays=(2,), max_steps=12, humans="local-uniform", obs_type="index")
    ref = gym.make_vec("narrow_road/GridRoad-v0", num_envs=16, vectorization_mode="sync", **kw)
    own = gym.make_vec("narrow_road/GridRoad-v0", num_envs=16, vectorization_mode="vector_entry_point", **kw)
    assert _step_both(ref, own, 50) > 30


def test_per_env_copies_of_a_human_share_its_table_caches_not_its_game_state():
    from narrow_road.registry import make_humans
    from narrow_road.policy import shared_copies
    cfg = GridConfig()
    p = make_humans("study", cfg)
    a, b = shared_copies(p, 2)
    assert a is not p and a is not b and a.members[0] is not p.members[0]
    assert a._cum_cache is p._cum_cache is b._cum_cache
    assert a.members[0]._tab_cache is p.members[0]._tab_cache
    a.reset(cfg, 1, 1, np.random.default_rng(1))
    b.reset(cfg, 1, 3, np.random.default_rng(2))
    assert len(a.member) == 1 and len(b.member) == 3         # each copy its own games


def test_the_default_ensemble_played_for_all_envs_at_once_equals_single_envs(monkeypatch):
    """study (an ensemble): each game's member and type read from one table, one uniform per move from its
    generator, resets drawing from the same generator in between; the play-out on arrays too."""
    from narrow_road.rl import grid_vector
    monkeypatch.setattr(grid_vector, "TAIL", 0)
    n, kw = 8, dict(max_steps=9, beta=0.3)
    ref = gym.make_vec("narrow_road/GridRoad-v0", num_envs=n, vectorization_mode="sync", **kw)
    own = GridRoadVectorEnv(n, **kw)
    assert own._mode == "ensemble" and own._ens_draws is not None   # participants drawn for all games at once
    assert _step_both(ref, own, 40, resets={25: gappy_seeds(n)}) > 15


@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("beta", [1.0, 0.0])
def test_a_deterministic_human_s_waits_read_from_one_table_equal_single_envs(monkeypatch, fused, beta):
    """With a deterministic table human and whole-number rewards the parked agent's wait is read from a table
    played out once for every (parked state, step) - on the fused table folded into the step itself: the same
    episodes, timeouts during the wait included (a short cap: waits that reach it are put right)."""
    from narrow_road.rl import grid_vector
    if not fused:
        monkeypatch.setattr(grid_vector, "FUSED_MAX", 0)
    n, kw = 24, dict(max_steps=7, beta=beta, humans="agent:semi-careful")
    ref = gym.make_vec("narrow_road/GridRoad-v0", num_envs=n, vectorization_mode="sync", **kw)
    own = GridRoadVectorEnv(n, **kw)
    assert own._parked is not None and own._mv.fused is fused
    assert fused is (own._lean is not None and "dt" in own._lean)     # the waits folded into the step
    assert _step_both(ref, own, 40) > 30
    assert GridRoadVectorEnv(2, beta=0.3, humans="agent:semi-careful")._parked is None   # fractional rewards


@pytest.mark.parametrize("humans, block, beta", [("laplace", 8, 0.3), ("laplace", 4096, 0.3), ("laplace", 8, 1.0),
                                                 ("laplace", 4096, 1.0), ("study", 8, 0.3)])
def test_a_stochastic_human_s_waits_in_python_scalars_equal_single_envs(monkeypatch, humans, block, beta):
    """The parked agent's wait with a stochastic table human or the default ensemble (study: each game's
    class and step row), played in Python scalars from each game's block of uniforms - move by move, or
    (whole-number rewards, beta 1) with the sums added at the wait's end: many waits (the agent mostly
    advances), some reaching a short cap, blocks running out mid-wait (a block of 8) or never (4,096), a
    reset with a gappy seed list: the single env's episodes."""
    n, kw = 16, dict(max_steps=11, beta=beta)
    h = _laplace if humans == "laplace" else (lambda: None)
    ref = gym.vector.SyncVectorEnv([lambda: gym.make("narrow_road/GridRoad-v0", humans=h(), **kw) for _ in range(n)])
    monkeypatch.setattr(GridRoadVectorEnv, "KERNEL", False)     # the numpy step's waits (the compiled step:
    own = GridRoadVectorEnv(n, humans=h(), **kw)                # test_rl_grid_kernel.py)
    own._block = block
    assert own._wait_tab is not None and own._mode == ("table" if humans == "laplace" else "ensemble")
    assert (own._whole_tab is not None) is (humans == "laplace" and beta == 1.0)
    waits = []
    name = "_waits_whole" if own._whole_tab is not None else "_waits_table"
    play = getattr(own, name)
    monkeypatch.setattr(own, name, lambda P, jn, t, *a: (play(P, jn, t, *a), waits.extend(t[P].tolist())))
    assert _step_both(ref, own, 60, resets={30: gappy_seeds(n)}, p_advance=0.7) > 40
    assert len(waits) > 20 and max(waits) == 11          # the agent parked often, some waits reached the cap


def test_outcome_arrays_handed_out_are_never_written_over_while_held(monkeypatch):
    """info["outcome"] arrays come from a small pool, reused only once nothing else holds them: arrays a
    caller keeps (the whole info, or a view of the array) stay as they were handed out, while the rest are
    reused (same values as a fresh array each step)."""
    from narrow_road.rl import grid_vector
    monkeypatch.setattr(grid_vector, "OUT_POOL_MIN", 1)
    env = GridRoadVectorEnv(16, humans=_laplace(), max_steps=6)
    _, info = env.reset(seed=3)
    rng = np.random.default_rng(0)
    kept, views = [], []
    for step in range(60):
        _, _, te, tr, info = env.step(rng.integers(0, 4, size=16))
        out = info["outcome"]
        assert set(out[~(te | tr)].tolist()) == {"running"} and "running" not in set(out[te | tr].tolist())
        if step % 5 == 0:
            kept.append((info, out.copy()))
        elif step % 7 == 0:
            views.append((out[2:], out[2:].copy()))
    assert len(env._out_pool) <= 3
    for held, was in kept:
        assert (held["outcome"] == was).all()
    for v, was in views:
        assert (v == was).all()
