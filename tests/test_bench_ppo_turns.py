"""The PPO rows of scripts/bench_scenario.py train CartPole's PPO and ours in turns of one rollout in one
process (``learn_in_turns``): each model must end with exactly the parameters one ``learn()`` of the same
total gives it alone from the same seed, or the interleaved rows would time different training."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
import torch as th

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def _bench():
    import sys
    sys.path.insert(0, str(SCRIPTS))          # (bench_scenario imports its sibling benchjson)
    try:
        spec = importlib.util.spec_from_file_location("bench_scenario", SCRIPTS / "bench_scenario.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(str(SCRIPTS))
    return mod


def _models(bench, names):
    """The bench's three models, as ppo_walls builds them but with a small rollout (2 envs x 16 steps)."""
    from sb3_contrib import MaskablePPO
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from narrow_road.rl.onehot import train_policy
    from narrow_road.rl.train import HYPERPARAMS
    from narrow_road.rl.vec import sb3_vec_env
    th.set_num_threads(1)                                # as the bench does
    out = {}
    for name in names:
        maskable = "Maskable" in name
        if name.startswith("CartPole"):
            venv = make_vec_env("CartPole-v1", n_envs=2, seed=0)
        else:
            venv = sb3_vec_env(2, preset="passing-place", driver="mixed")
            venv.seed(0)
        hp = {**HYPERPARAMS["maskable-ppo" if maskable else "ppo"], "n_steps": 16, "batch_size": 16,
              "n_epochs": 2, "policy_kwargs": dict(net_arch=[16])}
        cls = MaskablePPO if maskable else PPO
        model = cls(train_policy("maskable-ppo" if maskable else "ppo", venv.observation_space), venv, seed=0,
                    device="cpu", verbose=0, **hp)
        out[name] = (model, bench._OwnRandomState())
    return out


def _params(model):
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


def test_turns_learn_what_one_learn_call_does():
    bench = _bench()
    names = ("CartPole-v1 PPO", "pilot-epoch PPO", "pilot-epoch MaskablePPO")
    steps = 3 * 32                                       # three rollouts each: the order flips between turns
    alone = {}
    for name in names:                                   # each alone, one learn() call, as before the turns
        (model, _), = _models(bench, [name]).values()
        model.learn(total_timesteps=steps)
        alone[name] = (_params(model), model.num_timesteps, model._n_updates)
    models = _models(bench, names)                       # all built first, then trained in turns
    spent = bench.learn_in_turns(models, steps)
    for name in names:
        model = models[name][0]
        want, n, updates = alone[name]
        assert (model.num_timesteps, model._n_updates) == (n, updates) == (steps, 3 * 2)
        got = _params(model)
        assert got.keys() == want.keys()
        assert all(th.equal(got[k], want[k]) for k in want), name
        assert spent[name][0] > 0 and spent[name][1] > 0
    # the test can fail: without each model's own random state the turns draw different numbers
    models = _models(bench, names[1:])
    for m, rng in models.values():
        rng.put = rng.take = lambda: None
    bench.learn_in_turns(models, steps)
    assert not all(th.equal(_params(models[n][0])[k], alone[n][0][k]) for n in names[1:] for k in alone[n][0])


@pytest.mark.parametrize("steps", [1, 33])
def test_turns_stop_where_learn_stops(steps):
    """learn(steps) runs whole rollouts until num_timesteps >= steps; the turns do the same."""
    bench = _bench()
    models = _models(bench, ["CartPole-v1 PPO"])
    bench.learn_in_turns(models, steps)
    assert models["CartPole-v1 PPO"][0].num_timesteps == -(-steps // 32) * 32
