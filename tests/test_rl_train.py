"""SB3 training: a short PPO run trains, saves, loads and acts identically; resume; SPEC errors; CLI."""
from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from narrow_road.grid import rules
from narrow_road.grid.rules import AGENT, HUMAN, STAY, GridConfig
from narrow_road.grid.states import decode_index, n_states
from narrow_road.policy import Observation, observe
from narrow_road.registry import SpecError, make_agent, make_humans
from narrow_road.policy_folders import PolicyLoadError
from narrow_road.rl.policies import SB3Policy, load_sb3_policy
from narrow_road.rl.train import TrainConfig, TrainError, latest_checkpoint, train


def all_states_obs(cfg: GridConfig, side: int = AGENT) -> Observation:
    """Every velocity state with both players on existing, distinct cells."""
    a, h, ap, hp = decode_index(cfg, np.arange(n_states(cfg, velocity=True)), velocity=True)
    ok = cfg.exists[a] & cfg.exists[h] & (a != h)
    a, h, ap, hp = a[ok], h[ok], ap[ok], hp[ok]
    t = np.zeros(len(a), np.int64)
    act = np.ones(len(a), bool)
    if side == AGENT:
        return Observation(cfg, AGENT, a, h, ap, hp, t, act)
    return Observation(cfg, HUMAN, h, a, hp, ap, t, act)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("policies")
    tc = TrainConfig(algo="ppo", steps=2048, seed=3, name="tiny", out_dir=str(out), eval_episodes=300,
                     checkpoint_every=1024, humans="uniform-random(local)")
    man, model = train(tc, progress=False, return_model=True, keep_checkpoints=True)
    return out, man, model


def test_short_ppo_run_saves_and_loads_to_identical_actions(trained):
    out, man, model = trained
    folder = out / "tiny"
    assert (folder / "model.zip").is_file() and man["steps"] >= 2048
    saved = json.loads((folder / "manifest.json").read_text())
    assert saved["algorithm"] == "ppo" and saved["env_id"] == "narrow_road/GridRoad-v0"
    assert saved["seed"] == 3 and saved["population"] == "uniform-random(local)"
    assert {"stable_baselines3", "torch", "gymnasium", "numpy"} <= set(saved["versions"])
    assert saved["evaluation"]["episodes"] == 300 and "agent_low" in saved["evaluation"]
    assert "narrow-road train --algo ppo" in saved["reproduce"]
    cfg = GridConfig()
    obs = all_states_obs(cfg)
    before = SB3Policy(model, "ppo", name="mem", cfg=cfg)
    after = load_sb3_policy(folder, cfg)
    rng = np.random.default_rng(0)
    a0, a1 = before.act(obs, rng), after.act(obs, rng)
    assert len(a0) > 2000 and np.array_equal(a0, a1)
    assert obs.legal[np.arange(len(a1)), a1].all()  # illegal picks are played as stay
    # through the registry, by path and by name relative to the out folder
    p = make_agent(f"sb3:{folder}", cfg)
    assert np.array_equal(p.act(obs, rng), a1)
    # stochastic mode samples from the model's distribution with the rng passed in
    st = load_sb3_policy(folder, cfg, deterministic=False)
    probs = st.action_probs(obs)
    assert np.allclose(probs.sum(axis=1), 1) and (probs[~obs.legal] == 0).all()
    x1 = st.act(obs, np.random.default_rng(5))
    x2 = st.act(obs, np.random.default_rng(5))
    assert np.array_equal(x1, x2)


def test_trained_policy_plays_in_the_engine_loop(trained):
    out, _, _ = trained
    from narrow_road.rl.evaluation import evaluate
    cfg = GridConfig()
    pol = load_sb3_policy(out / "tiny", cfg)
    from narrow_road.humans.players import UniformRandomHuman
    r1 = evaluate(cfg, pol, UniformRandomHuman(), 200, 7)
    r2 = evaluate(cfg, pol, UniformRandomHuman(), 200, 7)
    assert r1["agent_score"] == r2["agent_score"] and r1["episodes"] == 200


def test_resume_continues_from_checkpoint(trained, tmp_path):
    out, man, _ = trained
    ck, steps = latest_checkpoint(out / "tiny")
    assert ck is not None and steps >= 2048
    tc = TrainConfig(algo="ppo", steps=4096, seed=3, name="tiny", out_dir=str(out), eval_episodes=100,
                     humans="uniform-random(local)")
    man2 = train(tc, resume=True, progress=False)
    assert man2["steps"] >= 4096 and not (out / "tiny" / "checkpoints").exists()
    with pytest.raises(TrainError, match="--resume"):
        train(tc, progress=False)


@pytest.mark.parametrize("algo", ["dqn", "maskable-ppo"])
def test_dqn_and_maskable_ppo_train_and_load(algo, tmp_path):
    tc = TrainConfig(algo=algo, steps=1024, seed=0, name=algo, out_dir=str(tmp_path), eval_episodes=100,
                     n_envs=2, humans="uniform-random(local)", hyperparams={"n_steps": 256, "batch_size": 64}
                     if algo != "dqn" else {"learning_starts": 200})
    man = train(tc, progress=False)
    pol = load_sb3_policy(tmp_path / algo, GridConfig())
    obs = all_states_obs(GridConfig())
    a = pol.act(obs, np.random.default_rng(0))
    assert obs.legal[np.arange(len(a)), a].all() and man["algorithm"] == algo
    if algo == "dqn":
        assert pol.action_values(obs).shape == (len(a), 4)


def test_beta_weighted_training_records_beta(tmp_path):
    tc = TrainConfig(algo="ppo", steps=512, name="social", out_dir=str(tmp_path), beta=0.5, n_envs=1,
                     eval_episodes=50, humans="uniform-random(local)", hyperparams={"n_steps": 256, "batch_size": 64})
    man = train(tc, progress=False)
    assert man["beta"] == 0.5 and man["env_config"]["beta"] == 0.5 and "--beta 0.5" in man["reproduce"]


@pytest.mark.parametrize("kw,msg", [({"algo": "trpo"}, "ppo, dqn, maskable-ppo, a2c"),
                                    ({"algo": "sac"}, "continuous action space"),
                                    ({"env": "CartPole-v1"}, "GridRoad-v0, HumanSide-v0, NarrowRoad-v0"),
                                    ({"beta": 2.0}, "beta must be in"), ({"name": "../x"}, "--name"),
                                    ({"steps": 0}, "positive")])
def test_bad_train_arguments_name_valid_values(kw, msg):
    from narrow_road.rl.grid_env import GridEnvConfigError
    with pytest.raises((TrainError, GridEnvConfigError), match=msg):
        TrainConfig(**kw).validate()


def test_sb3_spec_errors_name_the_valid_forms(trained):
    out, _, _ = trained
    with pytest.raises(SpecError, match="Valid forms: sb3:NAME"):
        make_agent("sb3:policies/no-such-policy")
    with pytest.raises(SpecError, match="sb3:REF#stochastic"):
        make_agent(f"sb3:{out / 'tiny'}#sometimes")
    with pytest.raises(SpecError, match="trained as the agent"):
        make_humans(f"sb3:{out / 'tiny'}")
    with pytest.raises(PolicyLoadError, match="n=6"):
        load_sb3_policy(out / "tiny", GridConfig(n=7))
    with pytest.raises(SpecError, match="Valid:.*sb3:"):
        make_agent("sbx:policies/x")


def test_cli_train_json_and_errors(tmp_path):
    from narrow_road.cli import app
    r = CliRunner().invoke(app, ["train", "--algo", "ppo", "--steps", "256", "--n-envs", "1", "--name", "cli",
                                 "--out", str(tmp_path), "--eval-episodes", "20", "--humans",
                                 "uniform-random(local)", "--json"])
    assert r.exit_code == 0, r.output
    man = json.loads(r.stdout)
    assert man["name"] == "cli" and (tmp_path / "cli" / "model.zip").is_file()
    r = CliRunner().invoke(app, ["train", "--algo", "ppo", "--name", "x", "--humans", "nope", "--steps", "10",
                                 "--out", str(tmp_path)])
    assert r.exit_code == 2 and "Valid" in r.output
