"""The fit / model-score / beta / solve commands via typer's CliRunner, on a simulated dataset file
(and on the study export when present), including the bad-input paths."""
from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from narrow_road.cli import app
from narrow_road.grid.rules import GridConfig
from narrow_road.humans.laplace import LaplaceModel

from planning_helpers import always_advance, simulate

runner = CliRunner()


@pytest.fixture(scope="module")
def games_file(tmp_path_factory):
    from narrow_road.data.io import write_dataset
    cfg = GridConfig()
    human = LaplaceModel.uniform(cfg)
    _, ds1 = simulate(cfg, always_advance, human, 40, seed=0, behavior="aggressiveBehavior")
    from planning_helpers import always_stay
    _, ds2 = simulate(cfg.with_(max_steps=12), always_stay, human, 30, seed=1, behavior="stayer")
    for g in ds2.games:
        g.game_id = "s" + g.game_id
    ds1.games += ds2.games
    p = tmp_path_factory.mktemp("data") / "games.jsonl"
    write_dataset(ds1, p)
    return p, ds1


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


def text(r) -> str:
    """Output with rich's line wrapping undone."""
    return " ".join(r.output.replace("\n", "").split()) + " " + " ".join(r.output.split())


def test_fit_and_model_score(games_file, tmp_path):
    path, ds = games_file
    out = tmp_path / "m.json"
    r = run("fit", path, "--out", out, "--json")
    assert r.exit_code == 0, r.output
    res = json.loads(r.output)
    assert res["games"] == 70 and res["velocity"] is True
    m = LaplaceModel.load(out)
    assert m.moves == sum(g.steps for g in ds.games)
    r = run("model-score", out, path, "--json")
    assert r.exit_code == 0, r.output
    sc = json.loads(r.output)
    ll = m.log_likelihood(ds)
    assert sc["moves"] == ll.moves and sc["log_likelihood"] == pytest.approx(ll.total)
    assert sc["accuracy"] == pytest.approx(ll.accuracy)
    # filtered, without velocity, readable output
    r = run("fit", path, "--out", tmp_path / "m0.json", "--no-velocity", "--behaviors", "stayer")
    assert r.exit_code == 0, r.output
    m0 = LaplaceModel.load(tmp_path / "m0.json")
    assert not m0.velocity and m0.games == 30
    assert "Laplace model" in text(r)


def test_bad_inputs(games_file, tmp_path):
    path, _ = games_file
    bad = tmp_path / "bad.json"
    bad.write_text('{"hello": 1}')
    r = run("model-score", bad, path)
    assert r.exit_code == 2 and "not a narrow-road Laplace model" in text(r)
    r = run("fit", tmp_path / "missing.json", "--out", tmp_path / "x.json")
    assert r.exit_code == 2 and "no such file" in text(r)
    r = run("fit", path, "--out", tmp_path / "x.json", "--behaviors", "nobody")
    assert r.exit_code == 2 and "nobody" in text(r)
    run("fit", path, "--out", tmp_path / "m.json")
    r = run("solve", "--model", tmp_path / "m.json", "--beta", "1.5", "--out", tmp_path / "p.json")
    assert r.exit_code == 2 and "beta must be in [0, 1]" in text(r)
    r = run("solve", "--model", tmp_path / "m.json", "--beta", "1", "--reward", "kind", "--out", tmp_path / "p.json")
    assert r.exit_code == 2 and "paper" in text(r)
    r = run("beta", bad)
    assert r.exit_code == 2


def test_beta_command(games_file):
    path, ds = games_file
    r = run("beta", path, "--json")
    assert r.exit_code == 0, r.output
    rows = {x["group"]: x for x in json.loads(r.output)["rows"]}
    a, h = ds.scores()
    assert rows["all"]["beta"] == pytest.approx((1 - np.corrcoef(a, h)[0, 1]) / 2)
    assert set(rows) >= {"all", "no collisions", "aggressiveBehavior", "stayer"}
    assert "beta" in run("beta", path).output


@pytest.mark.parametrize("reward", ["paper", "seed"])
def test_solve_writes_a_playable_policy_file(games_file, tmp_path, reward):
    from narrow_road.agents.table import TablePolicy, load_table
    from narrow_road.planning import SolvedPolicy, build_agent_mdp, evaluate, solve
    path, _ = games_file
    run("fit", path, "--out", tmp_path / "m.json")
    out = tmp_path / "p.json"
    r = run("solve", "--model", tmp_path / "m.json", "--beta", "0.5", "--reward", reward,
            "--name", "mine", "--out", out, "--json")
    assert r.exit_code == 0, r.output
    res = json.loads(r.output)
    doc = json.loads(out.read_text())
    meta = doc["narrow_road"]
    assert meta["beta"] == 0.5 and meta["reward"] == reward and meta["velocity"] is True
    assert meta["gamma"] == (0.999 if reward == "paper" else 0.995)
    m = LaplaceModel.load(tmp_path / "m.json")
    mdp = build_agent_mdp(m.model_cfg, m, 0.5, reward=reward)
    if reward == "paper":
        assert res["start_value"] == pytest.approx(solve(mdp).V[mdp.start], abs=1e-6)
    assert len(doc["mine"]) == 601
    # the table plays like the solved policy
    cfg = GridConfig()
    tab = TablePolicy(cfg, load_table(out, "mine"), "mine")
    sp = SolvedPolicy(mdp, solve(mdp))
    if reward == "paper":
        assert evaluate(cfg, tab, m).agent_score == pytest.approx(evaluate(cfg, sp, m).agent_score)


def test_on_study_export(study_export, tmp_path):
    r = run("fit", study_export, "--out", tmp_path / "m.json", "--json")
    assert r.exit_code == 0, r.output
    assert json.loads(r.output)["games"] == 328
    r = run("model-score", tmp_path / "m.json", study_export, "--json")
    assert json.loads(r.output)["moves"] == 3100
    r = run("beta", study_export, "--json")
    assert r.exit_code == 0
