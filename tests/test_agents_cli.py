"""CLI commands agents / predict / equilibrium through typer's CliRunner."""
from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from narrow_road.cli import app
from narrow_road.grid.rules import GridConfig
from narrow_road.humans.laplace import LaplaceModel

runner = CliRunner()


def run(*args):
    return runner.invoke(app, list(args))


def test_agents_lists_names_with_help():
    r = run("agents", "--json")
    assert r.exit_code == 0, r.output
    rows = {x["name"]: x["help"] for x in json.loads(r.output)["agents"]}
    for n in ("careful", "semi-careful", "aggressive", "semi-aggressive", "random", "fresh-random", "vi",
              "vel-vi", "social-vi", "sarl", "altruist", "table:..."):
        assert n in rows and rows[n]
    r = run("agents")
    assert r.exit_code == 0 and "careful" in r.output


@pytest.fixture()
def model_file(tmp_path):
    p = tmp_path / "uniform.json"
    LaplaceModel.uniform(GridConfig(), velocity=True).save(p)
    return p


def test_predict_json(model_file):
    r = run("predict", "--model", str(model_file), "--agent", "aggressive", "--agent", "careful", "--json")
    assert r.exit_code == 0, r.output
    out = json.loads(r.output)
    rows = {x["agent"]: x for x in out["predictions"]}
    agg = rows["aggressive"]
    assert agg["welfare"] == pytest.approx(agg["agent_score"] + agg["human_score"])
    assert 0 < agg["collision_prob"] < 1
    assert rows["careful"]["collision_prob"] < agg["collision_prob"]   # yielding is safer against random humans


def test_predict_planned_agent_solves_against_the_model(model_file):
    r = run("predict", "--model", str(model_file), "--agent", "vel-vi", "--json")
    assert r.exit_code == 0, r.output
    row = json.loads(r.output)["predictions"][0]
    assert row["beta"] == 1.0
    r2 = run("predict", "--model", str(model_file), "--agent", "aggressive", "--json")
    # the planner, solved against this very model, does at least as well as a fixed rule
    assert row["agent_score"] >= json.loads(r2.output)["predictions"][0]["agent_score"] - 1e-9


def test_predict_bad_inputs(model_file, tmp_path):
    r = run("predict", "--model", str(model_file), "--agent", "reckless")
    assert r.exit_code == 2 and "careful" in r.output          # lists the valid names
    r = run("predict", "--model", str(tmp_path / "none.json"), "--agent", "careful")
    assert r.exit_code == 2 and "none.json" in r.output


def test_equilibrium_json_reports_the_theorem_pair():
    r = run("equilibrium", "--json")
    assert r.exit_code == 0, r.output
    pairs = {(p["agent_strategy"], p["human_strategy"]): p for p in json.loads(r.output)["pairs"]}
    ab = pairs[("theorem-A", "theorem-B")]
    assert ab["nash"] and ab["agent"]["exploitability"] == pytest.approx(0) and \
        ab["human"]["exploitability"] == pytest.approx(0)
    assert pairs[("theorem-B", "theorem-A")]["subgame_perfect"]
    study = pairs[("aggressive", "careful")]
    assert study["human"]["exploitability"] == pytest.approx(1.0)


def test_equilibrium_any_two_specs_and_errors():
    r = run("equilibrium", "--agent", "semi-aggressive", "--human", "semi-careful", "--json")
    assert r.exit_code == 0, r.output
    last = json.loads(r.output)["pairs"][-1]
    assert (last["agent_strategy"], last["human_strategy"]) == ("semi-aggressive", "semi-careful")
    assert last["agent"]["best_response"] >= last["agent"]["value"]
    r = run("equilibrium", "--agent", "careful")
    assert r.exit_code == 2 and "--human" in r.output
    r = run("equilibrium", "--agent", "careful", "--human", "vel-vi")
    assert r.exit_code == 2 and "human side" in r.output
    r = run("equilibrium")
    assert r.exit_code == 0 and "theorem-A" in r.output


def test_equilibrium_classifies_trajectories(study_export):
    r = run("equilibrium", "--trajectories", str(study_export), "--json")
    assert r.exit_code == 0, r.output
    t = json.loads(r.output)["trajectories"]
    assert t["games"] == 328
    assert sum(x["count"] for x in t["rates"] if x["label"] in ("careful", "aggressive", "both", "neither")) == 328


def test_equilibrium_under_the_papers_rules():
    r = run("equilibrium", "--rules", "paper", "--json")
    assert r.exit_code == 0, r.output
    out = json.loads(r.output)
    assert out["rules"] == "paper"
    assert all(p["subgame_perfect"] for p in out["pairs"] if p["agent_strategy"].startswith("theorem"))
    r = run("equilibrium", "--rules", "road")
    assert r.exit_code == 2 and "web or paper" in r.output
