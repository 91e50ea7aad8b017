"""The shipped learned policies (policies/NAME): load by name and by sb3:policies/NAME, play only legal
moves, carry complete manifests, sit in the same tables as SARL; the human-side player plays the human;
the NarrowRoad decision env drives exactly like scenario.evaluate; the log-likelihood table."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from narrow_road.grid import rules
from narrow_road.grid.rules import AGENT, HUMAN, GridConfig
from narrow_road.grid.states import decode_index, n_states
from narrow_road.policy import Observation
from narrow_road.registry import SpecError, make_agent, make_humans
from narrow_road.files import SHIPPED_POLICIES
from narrow_road.policy_folders import available_policies, read_manifest
from narrow_road.rl.policies import load_sb3_policy

SHIPPED = [p.name for p in sorted(SHIPPED_POLICIES.iterdir()) if (p / "manifest.json").is_file()]
REQUIRED = ("algorithm", "env_id", "env_config", "population", "seed", "steps", "evaluation", "versions", "side")


def all_states_obs(cfg: GridConfig, side: int) -> Observation:
    """Every velocity state with both players on existing, distinct cells, seen from ``side``."""
    a, h, ap, hp = decode_index(cfg, np.arange(n_states(cfg, velocity=True)), velocity=True)
    ok = cfg.exists[a] & cfg.exists[h] & (a != h)
    a, h, ap, hp = a[ok], h[ok], ap[ok], hp[ok]
    t, act = np.zeros(len(a), np.int64), np.ones(len(a), bool)
    if side == AGENT:
        return Observation(cfg, AGENT, a, h, ap, hp, t, act)
    return Observation(cfg, HUMAN, h, a, hp, ap, t, act)


def trained_cfg(man: dict) -> GridConfig:
    e = man["env_config"]
    return GridConfig(n=e["n"], bays=tuple(e["bays"]) if e.get("bays") else None, max_steps=e["max_steps"])


def test_the_expected_policies_ship():
    for name in ("ppo-mixed", "ppo-mixed-social", "dqn-mixed", "maskable-ppo-mixed", "ppo-human", "ppo-human-score",
                 "ppo-narrowroad"):
        assert name in SHIPPED, f"policies/{name} is missing"
    assert set(SHIPPED) <= set(available_policies())


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_policy_manifest_loads_and_plays_legal_moves(name):
    folder = SHIPPED_POLICIES / name
    man = read_manifest(folder)
    for k in REQUIRED:
        assert k in man and man[k] is not None, f"{name}: manifest lacks {k}"
    assert man["name"] == name and man["algorithm"] in ("ppo", "dqn", "maskable-ppo")
    assert man["env_id"].startswith("narrow_road/") and man["steps"] > 0
    assert {"stable_baselines3", "torch", "gymnasium", "numpy"} <= set(man["versions"])
    assert man["reproduce"].startswith("narrow-road train")
    assert sum(f.stat().st_size for f in folder.rglob("*") if f.is_file()) < 1_000_000
    assert not (folder / "checkpoints").exists()
    ev = man["evaluation"]
    assert ev.get("episodes", 0) > 0
    cfg = trained_cfg(man)
    side = HUMAN if man["side"] == "human" else AGENT
    prefix = make_humans if side == HUMAN else make_agent
    by_name, by_path = prefix(f"sb3:{name}", cfg), prefix(f"sb3:policies/{name}", cfg)
    obs = all_states_obs(cfg, side)
    by_name.reset(cfg, side, len(obs.me), np.random.default_rng(0))
    by_path.reset(cfg, side, len(obs.me), np.random.default_rng(0))
    a1 = by_name.act(obs, np.random.default_rng(1))
    a2 = by_path.act(obs, np.random.default_rng(1))
    assert len(a1) > 2000 and np.array_equal(a1, a2)       # same model, same rng -> same moves
    assert obs.legal[np.arange(len(a1)), a1].all()
    with pytest.raises(SpecError, match="trained as the"):
        (make_agent if side == HUMAN else make_humans)(f"sb3:{name}", cfg)


def test_human_player_plays_the_human_side_in_the_engine():
    from narrow_road.rl.evaluation import evaluate
    from narrow_road.rl.human_env import resolve_agents
    man = read_manifest(SHIPPED_POLICIES / "ppo-human")
    assert man["side"] == "human" and man["env_id"] == "narrow_road/HumanSide-v0"
    assert man["play"] == "stochastic" and "log p_anchor" in man["objective"]
    cfg = GridConfig()
    human = make_humans("sb3:ppo-human", cfg)
    assert human.deterministic is False                 # samples its moves, as the manifest says
    agent, _ = resolve_agents("careful", cfg)
    r1 = evaluate(cfg, agent, human, 300, 5)
    r2 = evaluate(cfg, agent, make_humans("sb3:ppo-human", cfg), 300, 5)
    assert r1["episodes"] == 300 and r1["human_score"] == r2["human_score"]
    assert r1["human_low"] <= r1["human_score"] <= r1["human_high"]
    with pytest.raises(ValueError, match="trained as the human"):
        load_sb3_policy(SHIPPED_POLICIES / "ppo-human").reset(cfg, AGENT, 1, np.random.default_rng(0))


def test_learned_agents_sit_in_the_sarl_table():
    from narrow_road.cli import app
    r = CliRunner().invoke(app, ["evaluate", "--agent", "sarl", "--agent", "sb3:ppo-mixed", "--agent",
                                 "sb3:policies/maskable-ppo-mixed", "--humans", "mixed", "--episodes", "300",
                                 "--seed", "1", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    rows = {s["agent"]: s for s in out["summaries"]}
    assert {"sarl", "sb3:ppo-mixed", "sb3:policies/maskable-ppo-mixed"} <= set(rows)
    for s in rows.values():
        assert s["episodes"] == 300 and s["humans"] == "mixed" and s["seed"] == 1
        assert s["agent_score"]["low"] <= s["agent_score"]["mean"] <= s["agent_score"]["high"]


# ---- NarrowRoad-v0 at the pilot's decision epochs --------------------------------------------------

def test_decision_env_drives_exactly_like_scenario_drive():
    """Feeding a grid policy's moves through PilotDecisionEnv reproduces scenario.evaluate.run_episode."""
    from narrow_road.rl.narrow_env import PilotDecisionEnv
    from narrow_road.scenario.evaluate import make_env, resolve_agent, run_episode
    env = PilotDecisionEnv(driver="mixed")
    pol = resolve_agent("careful", env.grid)
    for seed in (0, 3):
        row = run_episode(make_env("passing-place", "mixed"), "careful", seed)
        obs, info = env.reset(seed=seed)
        pol.reset(env.grid, AGENT, 1, np.random.default_rng(0))
        done, total = False, 0.0
        while not done:
            o = Observation(env.grid, AGENT, obs[[0]], obs[[1]], obs[[2]] - 1, obs[[3]] - 1,
                            np.zeros(1, np.int64), np.ones(1, bool))
            assert np.array_equal(env.action_masks(), o.legal[0])
            obs, r, term, trunc, info = env.step(int(pol.act(o, None)[0]))
            total += r
            done = term or trunc
        assert info["outcome"] == row["outcome"] and info["decisions"] == row["epochs"]
        assert info["agent_score"] == pytest.approx(row["agent_score"]) == pytest.approx(total)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)


def test_narrowroad_policy_drives_in_the_drive_command():
    from narrow_road.cli import app
    man = read_manifest(SHIPPED_POLICIES / "ppo-narrowroad")
    assert man["env_id"] == "narrow_road/NarrowRoadDecision-v0" and man["env_config"]["driver"] == "mixed"
    ev, base = man["evaluation"], man["baselines_same_seeds"]
    assert "sarl" in base and base["sarl"]["seed"] == ev["seed"] and base["sarl"]["episodes"] == ev["episodes"]
    r = CliRunner().invoke(app, ["drive", "--agent", "sb3:ppo-narrowroad", "--driver", "mixed", "--episodes", "2",
                                 "--seed", str(ev["seed"]), "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["episodes"] == 2 and out["agent"] == "sb3:ppo-narrowroad"


# ---- the likelihood bonus ----------------------------------------------------------------------

def test_anchor_bonus_is_weight_times_log_probability_of_the_move(tmp_path):
    """First step from the start: reward = human score change (-1) + w * log p_anchor(advance)."""
    from narrow_road.humans.bc import load_bc
    from narrow_road.rl.grid_env import GridEnvConfigError
    from narrow_road.rl.human_env import HumanSideEnv
    path = str(SHIPPED_POLICIES / "ppo-human" / "anchor-bc.json")
    cfg = GridConfig()
    plain = HumanSideEnv(agents="careful")
    env = HumanSideEnv(agents="careful", anchor=f"bc:{path}", anchor_weight=2.0)
    plain.reset(seed=0)
    env.reset(seed=0)
    start = rules.initial_state(cfg, 1)
    from narrow_road.policy import observe
    p = load_bc(path).action_probs(observe(cfg, start, HUMAN))[0]
    _, r0, *_ = plain.step(rules.ADVANCE)
    _, r1, _, _, info = env.step(rules.ADVANCE)
    assert r0 == -1.0
    assert r1 == pytest.approx(-1.0 + 2.0 * math.log(p[rules.ADVANCE]))
    assert info["anchor_loglik"] == pytest.approx(math.log(p[rules.ADVANCE]))
    assert HumanSideEnv(anchor_weight=1.0).anchor_spec == "study"   # the default anchor: the validated humans
    with pytest.raises(GridEnvConfigError, match="no action probabilities"):
        HumanSideEnv(anchor="sb3:ppo-human#greedy", anchor_weight=1.0)


# ---- the log-likelihood table ------------------------------------------------------------------

def test_human_loglik_table_has_every_row(study_export):
    from narrow_road.humans.likelihood import human_loglik_table
    rep = human_loglik_table(study_export, k=3, seed=0, pop_max_iter=3, pop_types=("yielder", "reactive", "uniform"))
    rows = {r["model"]: r for r in rep["rows"]}
    pop = [m for m in rows if m.startswith("population(")]
    for m in ("bc-logistic", "uniform", "laplace-vel", "laplace", "study-fit", "sb3:ppo-human"):
        assert m in rows, f"row {m} missing"
    assert len(pop) == 1
    for r in rows.values():
        assert math.isfinite(r["ll_all"]) and math.isfinite(r["ll_subset"]) and r["ll_all"] < 0
        assert 0 < r["subset_games"] < r["games"]
    assert rows["bc-logistic"]["ll_all"] > rows["uniform"]["ll_all"] + 0.2
    assert rows["bc-logistic"]["ll_subset"] > rows["uniform"]["ll_subset"]
    # the subset is the fold the PPO player's anchor never saw
    assert rep["subset"] == read_manifest(SHIPPED_POLICIES / "ppo-human")["anchor_held_out"]
    # uniform is exactly -log(#legal) averaged: every human move has 2..4 legal options
    assert -math.log(4) <= rows["uniform"]["ll_all"] <= -math.log(2)


def test_human_ll_cli_json_and_bad_eps(study_export):
    from narrow_road.cli import app
    r = CliRunner().invoke(app, ["human-ll", "--export", str(study_export), "--folds", "2", "--no-population",
                                 "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert {"bc-logistic", "uniform", "sb3:ppo-human"} <= {x["model"] for x in out["rows"]}
    r = CliRunner().invoke(app, ["human-ll", "--export", str(study_export), "--eps", "1.5", "--no-population"])
    assert r.exit_code == 2 and "eps" in r.output


@pytest.mark.parametrize("name", SHIPPED)
def test_manifest_round_trips_to_its_reproduce_command(name):
    from narrow_road.rl.train import config_from_manifest, reproduce_command
    man = read_manifest(SHIPPED_POLICIES / name)
    assert reproduce_command(config_from_manifest(man).validate()) == man["reproduce"]


@pytest.mark.parametrize("kw,msg", [
    ({"env": "HumanSide-v0", "anchor_kl": True}, "--anchor-kl needs --anchor"),
    ({"env": "GridRoad-v0", "anchor": "bc:x.json"}, "HumanSide-v0 only"),
    ({"env": "NarrowRoad-v0", "preset": "nope"}, "valid presets: passing-place"),
    ({"algo": "dqn", "play": "stochastic"}, "policy-gradient"),
    ({"env": "GridRoad-v0", "eval_baselines": ("sarl",)}, "NarrowRoad-v0"),
    ({"play": "sometimes"}, "greedy or stochastic")])
def test_bad_learned_training_options_name_the_fix(kw, msg):
    from narrow_road.rl.train import TrainConfig, TrainError
    with pytest.raises(TrainError, match=msg):
        TrainConfig(**kw).validate()
