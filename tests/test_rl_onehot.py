"""The training policies of narrow_road.rl.onehot: SB3's MlpPolicy numbers exactly, a faster one-hot."""
from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import preprocess_obs

from narrow_road.rl.onehot import CellsActorCriticPolicy, train_policy


def _policy(space):
    from narrow_road.rl.safe_load import PlayOnlyOptimizer   # (a torch optimiser imports torch._dynamo: seconds)
    return CellsActorCriticPolicy(space, spaces.Discrete(4), lambda _: 1e-3, net_arch=[8],
                                  optimizer_class=PlayOnlyOptimizer)


@pytest.mark.parametrize("nvec", [[12, 12, 13, 13], [3], [2, 5, 1, 7]])
def test_one_hot_is_sb3s(nvec):
    space = spaces.MultiDiscrete(nvec)
    p = _policy(space)
    rng = np.random.default_rng(len(nvec))
    obs = np.stack([rng.integers(0, n, 64) for n in nvec], axis=1)
    want = preprocess_obs(th.as_tensor(obs), space)
    # rollout ints, buffer floats (numpy's one-hot on the CPU), and torch's scatter (what another device
    # gets; a tensor that requires grad takes it on the CPU too)
    for t in (th.as_tensor(obs), th.as_tensor(obs, dtype=th.float32),
              th.as_tensor(obs, dtype=th.float32).requires_grad_()):
        got = p.extract_features(t, lambda x: x)
        assert got.dtype == want.dtype and got.shape == want.shape == (64, sum(nvec))
        assert th.equal(got, want)
    big = np.concatenate([obs] * 5)                   # more rows than the flat positions kept: they grow
    assert th.equal(p.extract_features(th.as_tensor(big), lambda x: x), preprocess_obs(th.as_tensor(big), space))
    assert th.equal(p.extract_features(th.as_tensor(obs[:3]), lambda x: x), want[:3])


def test_out_of_range_refused():
    p = _policy(spaces.MultiDiscrete([3, 4]))
    for bad in ([[3, 0]], [[0, -1]], [[2, 4]]):       # each beyond its own entry, not only the whole width
        for t in (th.as_tensor(bad), th.as_tensor(bad, dtype=th.float32),
                  th.as_tensor(bad, dtype=th.float32).requires_grad_()):
            with pytest.raises(ValueError, match="outside"):
                p.extract_features(t, lambda x: x)


def test_train_policy_choice():
    md, box = spaces.MultiDiscrete([3, 4]), spaces.Box(0, 1, (4,))
    assert train_policy("ppo", md) is CellsActorCriticPolicy and train_policy("a2c", md) is CellsActorCriticPolicy
    assert train_policy("ppo", box) == "MlpPolicy" and train_policy("dqn", md) == "MlpPolicy"
    from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
    m = train_policy("maskable-ppo", md)
    assert issubclass(m, MaskableActorCriticPolicy) and m is train_policy("maskable-ppo", md)
    import narrow_road.rl.onehot as mod
    assert mod.CellsMaskableActorCriticPolicy is m       # a pickled reference to it resolves


@pytest.mark.parametrize("algo", ["ppo", "maskable-ppo"])
def test_training_is_mlp_policys(algo, tmp_path):
    """The same seed trains the same parameters with either policy; the saved model loads as MlpPolicy
    (the safe loader) and acts the same."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from narrow_road.rl.algos import algo_class
    from narrow_road.rl.grid_env import GridRoadEnv
    from narrow_road.rl.safe_load import load_model
    cls = algo_class(algo)
    params = []
    for policy in ("MlpPolicy", train_policy(algo, GridRoadEnv().observation_space)):
        venv = DummyVecEnv([lambda: GridRoadEnv(humans="mixed") for _ in range(2)])
        venv.seed(3)
        model = cls(policy, venv, seed=3, device="cpu", n_steps=32, batch_size=16, n_epochs=2,
                    policy_kwargs=dict(net_arch=[16]))
        model.learn(total_timesteps=64)
        params.append({k: v.clone() for k, v in model.policy.state_dict().items()})
    assert params[0].keys() == params[1].keys()
    assert all(th.equal(params[0][k], params[1][k]) for k in params[0])
    model.save(tmp_path / "m.zip")
    loaded = load_model(tmp_path / "m.zip", algo, {}, verify=False, play_only=True)
    assert type(loaded.policy).__name__ in ("ActorCriticPolicy", "MaskableActorCriticPolicy")
    obs = np.array([[0, 11, 0, 12], [3, 8, 2, 9]])
    kw = {"action_masks": np.ones((2, 4), bool)} if algo == "maskable-ppo" else {}
    with th.no_grad():
        want = model.policy.get_distribution(model.policy.obs_to_tensor(obs)[0], **kw).distribution.logits
        got = loaded.policy.get_distribution(loaded.policy.obs_to_tensor(obs)[0], **kw).distribution.logits
    assert th.equal(want, got)


def test_lean_masked_categorical_is_sb3_contribs():
    from sb3_contrib.common.maskable.distributions import MaskableCategoricalDistribution

    from narrow_road.rl.onehot import train_policy
    lean = train_policy("maskable-ppo", spaces.MultiDiscrete([3]))(
        spaces.MultiDiscrete([3]), spaces.Discrete(4), lambda _: 1e-3).action_dist
    assert type(lean).__name__ == "LeanMaskableCategoricalDistribution"
    ref = MaskableCategoricalDistribution(4)
    g = th.Generator().manual_seed(0)
    logits = th.randn(64, 4, generator=g) * 3
    masks = th.rand(64, 4, generator=g) < 0.7
    masks[:, 1] = True                                     # stay is always legal
    masks[0] = True
    for m in (masks.numpy(), masks, None):
        d1, d2 = ref.proba_distribution(logits), lean.proba_distribution(logits)
        if m is not None:
            d1.apply_masking(m)
            d2.apply_masking(m)
        for f in ("logits", "probs"):
            assert th.equal(getattr(d1.distribution, f), getattr(d2.distribution, f)), f
        assert th.equal(d1.entropy(), d2.entropy()) and th.equal(d1.mode(), d2.mode())
        th.manual_seed(1)
        a1 = d1.sample()
        th.manual_seed(1)
        assert th.equal(a1, d2.sample()) and th.equal(d1.log_prob(a1), d2.log_prob(a1))
    d2 = lean.proba_distribution(logits)
    d2.apply_masking(masks)
    d2.apply_masking(None)                                 # masks removed: the unmasked distribution
    assert th.equal(d2.distribution.logits, ref.proba_distribution(logits).distribution.logits)
