"""Native vector envs of the continuous road (rl.narrow_vector) and their SB3 adapter (rl.vec) against
the single envs: same seeds, same actions -> the same observations, rewards, episode ends and autoresets."""
import gymnasium as gym
import numpy as np
import pytest

import narrow_road  # noqa: F401  (registers the ids)
from narrow_road.rl.narrow_env import PilotDecisionEnv
from narrow_road.rl.narrow_vector import NarrowRoadVectorEnv, PilotDecisionVectorEnv


def _singles_next_step(envs, actions, pending):
    """Step single envs with gymnasium's next-step autoreset (what a SyncVectorEnv does)."""
    out = []
    for i, e in enumerate(envs):
        if pending[i]:
            o, info = e.reset()
            r, te, tr = 0.0, False, False
            pending[i] = False
        else:
            o, r, te, tr, info = e.step(int(actions[i]))
            pending[i] = te or tr
        out.append((o, r, te, tr, info))
    return out


@pytest.mark.parametrize("env_id,driver,engine", [("narrow_road/NarrowRoad-v0", "mixed", "batched"),
                                                  ("narrow_road/NarrowRoad-shoulder-v0", "grid:bay-careful", "batched"),
                                                  ("narrow_road/NarrowRoad-v0", "mixed", "auto")])
def test_make_vec_is_the_batched_env_and_matches_single_envs(env_id, driver, engine):
    n = 2
    preset = "shoulder" if "shoulder" in env_id else "passing-place"
    cfg = {"preset": preset, "driver": driver}
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", config=cfg, engine=engine)
    assert isinstance(venv.unwrapped, NarrowRoadVectorEnv)
    assert venv.unwrapped.engine == ("fast" if engine == "auto" else engine)     # 2 envs: the fast path
    envs = [gym.make("narrow_road/NarrowRoad-v0", config=cfg) for _ in range(n)]
    obs, info = venv.reset(seed=3)
    for i, e in enumerate(envs):
        o, _ = e.reset(seed=3 + i)
        np.testing.assert_array_equal(o, obs[i])
    assert venv.single_observation_space == envs[0].observation_space
    rng = np.random.default_rng(0)
    pending, ends = [False] * n, 0
    for _ in range(80):
        a = rng.choice(4, size=n, p=[0.7, 0.1, 0.1, 0.1])
        obs, rew, term, trunc, info = venv.step(a)
        for i, (o, r, te, tr, inf) in enumerate(_singles_next_step(envs, a, pending)):
            np.testing.assert_allclose(obs[i], o, atol=1e-6)
            assert rew[i] == pytest.approx(r, abs=1e-9) and (term[i], trunc[i]) == (te, tr)
            assert info["action_mask"][i].tolist() == inf["action_mask"].tolist()
            if te or tr:
                ends += 1
                assert info["outcome"][i] == inf["outcome"] and info["agent_score"][i] == pytest.approx(inf["agent_score"])
    assert ends >= 1                     # an episode finished and its env was reset on its next step


@pytest.mark.parametrize("engine", ["batched", "fast"])
def test_decision_vector_env_matches_pilot_decision_envs(engine):
    n = 2
    venv = PilotDecisionVectorEnv(n, driver="mixed", beta=0.7, engine=engine)
    refs = [PilotDecisionEnv(driver="mixed", beta=0.7, engine="highway" if engine == "fast" else "fast")
            for _ in range(n)]
    obs, info = venv.reset(seed=10)
    for i, e in enumerate(refs):
        o, inf = e.reset(seed=10 + i)
        assert o.tolist() == obs[i].tolist() and inf["action_mask"].tolist() == info["action_mask"][i].tolist()
    rng = np.random.default_rng(1)
    pending, ends = [False] * n, 0
    for _ in range(45):
        masks = info["action_mask"].astype(bool)
        # mostly legal picks, sometimes any (an illegal one is played as stay in both)
        a = np.array([rng.choice(np.flatnonzero(m)) if rng.random() < 0.85 else rng.integers(4) for m in masks])
        obs, rew, term, trunc, info = venv.step(a)
        for i, (o, r, te, tr, inf) in enumerate(_singles_next_step(refs, a, pending)):
            assert o.tolist() == obs[i].tolist()
            assert rew[i] == pytest.approx(r, abs=1e-9) and (term[i], trunc[i]) == (te, tr)
            assert info["action_mask"][i].tolist() == inf["action_mask"].tolist()
            assert info["decisions"][i] == inf["decisions"] and info["illegal"][i] == inf["illegal"]
            # every key of the single env's info, column by column
            assert set(PilotDecisionEnv.INFO_KEYS) <= set(info) and set(inf) == set(PilotDecisionEnv.INFO_KEYS)
            for k in ("controller_mask", "action_unavailable", "outcome", "first"):
                assert np.asarray(info[k][i]).tolist() == np.asarray(inf[k]).tolist(), k
            for k in ("agent_score", "human_score", "time"):
                assert info[k][i] == pytest.approx(inf[k], abs=1e-9), k
            ends += te or tr
    assert ends >= 1


@pytest.mark.parametrize("engine", ["batched", "fast"])
def test_same_step_autoreset_gives_the_final_observation(engine):
    nxt = NarrowRoadVectorEnv(2, config={"driver": "pusher"}, engine=engine)
    same = NarrowRoadVectorEnv(2, config={"driver": "pusher"}, autoreset_mode="same-step", engine=engine)
    nxt.reset(seed=0)
    same.reset(seed=0)
    for _ in range(200):
        o1, r1, te1, tr1, _ = nxt.step(np.zeros(2, np.int64))
        o2, r2, te2, tr2, i2 = same.step(np.zeros(2, np.int64))
        assert r1.tolist() == r2.tolist() and te1.tolist() == te2.tolist()
        if (te1 | tr1).any():
            done = te1 | tr1
            np.testing.assert_array_equal(i2["final_obs"][done], o1[done])
            assert (o2[done] != o1[done]).any()          # already the next episode's first observation
            return
    pytest.fail("no episode ended")


@pytest.mark.parametrize("engine", ["batched", "fast"])
def test_sb3_adapter_gives_dummy_vec_env_results(engine):
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from narrow_road.rl.vec import sb3_vec_env
    n = 2
    ours = sb3_vec_env(n, preset="passing-place", driver="yielder", engine=engine)
    ref = DummyVecEnv([lambda: Monitor(PilotDecisionEnv(driver="yielder")) for _ in range(n)])
    ours.seed(4)
    ref.seed(4)
    assert ours.reset().tolist() == ref.reset().tolist()
    masks = [m.tolist() for m in ours.env_method("action_masks")]
    assert masks == [m.tolist() for m in ref.env_method("action_masks")]
    rng = np.random.default_rng(2)
    episodes = 0
    for _ in range(30):
        a = np.array([rng.choice(np.flatnonzero(m)) for m in masks])
        o1, r1, d1, i1 = ours.step(a)
        o2, r2, d2, i2 = ref.step(a)
        assert o1.tolist() == o2.tolist() and np.allclose(r1, r2) and d1.tolist() == d2.tolist()
        for x, y, done in zip(i1, i2, d1):
            if done:
                episodes += 1
                assert x["terminal_observation"].tolist() == y["terminal_observation"].tolist()
                assert x["episode"]["r"] == pytest.approx(y["episode"]["r"], abs=1e-4)
                assert x["episode"]["l"] == y["episode"]["l"]
        masks = [m.tolist() for m in ours.env_method("action_masks")]
        assert masks == [m.tolist() for m in ref.env_method("action_masks")]
    assert episodes >= 1


def _in_lockstep(ours, ref, seed: int, steps: int, rng_seed: int, legal: float = 1.0):
    """Seed and reset two SB3 VecEnvs of the same envs, then step both with the same random actions (a legal
    one with probability ``legal``, else any of the four), checking that the masks, observations, rewards
    and dones agree; yields each step's two results."""
    ours.seed(seed)
    ref.seed(seed)
    assert ours.reset().tolist() == ref.reset().tolist()
    rng = np.random.default_rng(rng_seed)
    for _ in range(steps):
        masks = ours.action_masks()
        assert masks.tolist() == ref.action_masks().tolist()
        a = np.array([rng.choice(np.flatnonzero(m)) if legal >= 1 or rng.random() < legal else rng.integers(4)
                      for m in masks])
        ours.step_async(a)
        ref.step_async(a)
        (o1, r1, d1, i1), (o2, r2, d2, i2) = ours.step_wait(), ref.step_wait()
        assert o1.tolist() == o2.tolist() and r1.tolist() == r2.tolist() and d1.tolist() == d2.tolist()
        yield (o1, r1, d1, i1), (o2, r2, d2, i2)


def test_fast_sb3_loop_gives_the_general_adapters_steps():
    """The fast path's own SB3 adapter (SB3DecisionLoop) against SB3VecEnv over the same vector env: the
    same observations, rewards, dones, masks and every info value, episode ends included."""
    from narrow_road.rl.vec import SB3DecisionLoop, SB3VecEnv, sb3_vec_env
    n = 3
    ours = sb3_vec_env(n, preset="passing-place", driver="mixed", monitor=False)
    assert isinstance(ours, SB3DecisionLoop)
    ref = SB3VecEnv(PilotDecisionVectorEnv(n, driver="mixed", autoreset_mode="same-step", engine="fast"))
    ends = 0
    for (o1, r1, d1, i1), (o2, r2, d2, i2) in _in_lockstep(ours, ref, 7, 60, 5, legal=0.9):
        assert o1.dtype == o2.dtype and r1.dtype == r2.dtype and d1.dtype == d2.dtype
        for x, y in zip(i1, i2):
            assert x.keys() == y.keys()
            for k in x:
                xv, yv = x[k], y[k]
                assert (xv.tolist(), xv.dtype) == (yv.tolist(), yv.dtype) if isinstance(xv, np.ndarray) \
                    else (xv == yv and type(xv) is type(yv)), k
        ends += int(d1.sum())
    assert ends >= 3
    with pytest.raises(ValueError, match="integers in 0..3"):
        ours.step(np.array([0, 4, 1]))


@pytest.mark.parametrize("bad", [np.array([0, 5]), np.array([0.5, 1.0]), np.array([0]), np.array([True, False])])
def test_bad_actions_are_refused(bad):
    venv = NarrowRoadVectorEnv(2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="integers in 0..3"):
        venv.step(bad)
    dv = PilotDecisionVectorEnv(2, engine="batched")
    dv.reset(seed=0)
    with pytest.raises(ValueError, match="integers in 0..3"):
        dv.step(bad)


def test_step_before_reset_is_an_error():
    with pytest.raises(RuntimeError, match="reset"):
        NarrowRoadVectorEnv(1).step(np.zeros(1, np.int64))
    with pytest.raises(ValueError, match="num_envs"):
        NarrowRoadVectorEnv(0)


def test_auto_engine_of_the_decision_env_follows_its_driver(monkeypatch):
    from narrow_road.rl import narrow_vector
    monkeypatch.setitem(narrow_vector.DECISION_FAST_MAX_ENVS, "scripted", 1)
    monkeypatch.setitem(narrow_vector.DECISION_FAST_MAX_ENVS, "grid", 2)
    assert PilotDecisionVectorEnv(2, driver="mixed").engine == "batched"        # above the scripted limit
    assert PilotDecisionVectorEnv(2, driver="grid:careful").engine == "fast"    # within the grid one
    assert PilotDecisionVectorEnv(2, driver="mixed", engine="fast").engine == "fast"


def test_a_policy_fresh_from_training_on_the_decision_env_copies():
    """train evaluates its model through the batched road, whose policy runner deep-copies the policy:
    the model (holding the decision vector env, which cannot be copied) is shared, and the copy acts alike."""
    import copy

    from stable_baselines3 import PPO

    from narrow_road.grid.rules import AGENT, GridConfig
    from narrow_road.policy import Observation
    from narrow_road.rl.policies import SB3Policy
    from narrow_road.rl.safe_load import PlayOnlyOptimizer
    from narrow_road.rl.vec import sb3_vec_env
    venv = sb3_vec_env(1, preset="passing-place", driver="mixed")
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=8, seed=0, device="cpu",
                policy_kwargs=dict(net_arch=[8], optimizer_class=PlayOnlyOptimizer))
    cfg = GridConfig(n=6, bays=(4,))
    p = SB3Policy(model, "ppo", cfg=cfg)
    c = copy.deepcopy(p)
    assert c is not p and c.model is p.model and c.trained_cfg == p.trained_cfg
    c.reset(cfg, AGENT, 3, np.random.default_rng(0))
    p.reset(cfg, AGENT, 3, np.random.default_rng(0))
    obs = Observation(cfg, AGENT, np.array([0, 1, 2]), np.array([11, 9, 8]), np.full(3, -1), np.full(3, -1),
                      np.zeros(3, np.int64), np.ones(3, bool))
    assert c.act(obs, np.random.default_rng(1)).tolist() == p.act(obs, np.random.default_rng(1)).tolist()


def test_fast_sb3_loop_is_its_own_vec_monitor():
    """sb3_vec_env's fast path keeps VecMonitor's episode records itself: the same infos (``episode``'s
    return and length with their numpy types; ``t`` a rounded float) and attributes as VecMonitor around
    the plain adapter, and PPO learns the same parameters from the same seed on either."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from narrow_road.rl.vec import SB3DecisionLoop, sb3_vec_env
    n = 2
    ours = sb3_vec_env(n, preset="passing-place", driver="mixed")
    ref = VecMonitor(sb3_vec_env(n, preset="passing-place", driver="mixed", monitor=False))
    assert isinstance(ours, SB3DecisionLoop) and ours.monitor
    ends = 0
    for (_, _, _, i1), (_, _, _, i2) in _in_lockstep(ours, ref, 3, 30, 1):
        for x, y in zip(i1, i2):
            assert x.keys() == y.keys()
            if "episode" in x:
                ends += 1
                ex, ey = x["episode"], y["episode"]
                assert ex.keys() == ey.keys() == {"r", "l", "t"}
                assert (ex["r"], type(ex["r"]), ex["l"], type(ex["l"])) == (ey["r"], type(ey["r"]), ey["l"], type(ey["l"]))
                assert type(ex["t"]) is float and abs(ex["t"] - ey["t"]) < 5.0
        for k in ("episode_returns", "episode_lengths"):
            x, y = getattr(ours, k), getattr(ref, k)
            assert (x.tolist(), x.dtype) == (y.tolist(), y.dtype)
    assert ends >= 2 and ours.episode_count == ref.episode_count == ends
    torch.set_num_threads(1)
    params, buffers = [], []
    for monitor in (True, False):
        v = sb3_vec_env(n, preset="passing-place", driver="mixed", monitor=monitor)
        v = v if monitor else VecMonitor(v)
        model = PPO("MlpPolicy", v, n_steps=24, batch_size=48, n_epochs=1, seed=0, device="cpu",
                    policy_kwargs=dict(net_arch=[8]))
        model.learn(total_timesteps=96)
        params.append([p.detach().clone() for p in model.policy.parameters()])
        buffers.append([(e["r"], e["l"]) for e in model.ep_info_buffer])
    assert all(torch.equal(p, q) for p, q in zip(*params))
    assert buffers[0] == buffers[1] and len(buffers[0]) >= 2


def test_fast_sb3_loop_counts_as_monitored_for_evaluate_policy():
    """SB3's evaluate_policy on sb3_vec_env's fast path (its own VecMonitor): no "not wrapped with a Monitor"
    warning, and the same episode returns and lengths as behind SB3's VecMonitor; without the records
    (monitor=False) it is not counted as monitored."""
    import warnings

    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import VecMonitor

    from narrow_road.rl.vec import sb3_vec_env
    ours = sb3_vec_env(2, preset="passing-place", driver="mixed")
    plain = sb3_vec_env(2, preset="passing-place", driver="mixed", monitor=False)
    assert ours.env_is_wrapped(Monitor) == [True, True] and plain.env_is_wrapped(Monitor) == [False, False]
    assert ours.env_is_wrapped(VecMonitor) == [False, False]
    model = PPO("MlpPolicy", ours, n_steps=8, batch_size=16, seed=0, device="cpu", policy_kwargs=dict(net_arch=[8]))
    got = []
    for v in (ours, VecMonitor(plain)):
        v.seed(3)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            got.append(evaluate_policy(model, v, n_eval_episodes=4, deterministic=True, return_episode_rewards=True))
    assert got[0] == got[1] and len(got[0][0]) == 4
