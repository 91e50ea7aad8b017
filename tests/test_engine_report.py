"""`reproduce` end to end (embedded default and the shared export), section degradation, and the CLI."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from narrow_road.cli import app
from narrow_road.experiments.report import PAPER_SCORES, ReportOptions, reproduce

SMALL = dict(episodes=200, sweep_episodes=100, collect_episodes=60, sweep_betas=(0.0, 0.5, 1.0),
             validation_models=("laplace-vel",))


def _check_artefacts(res, out: Path):
    assert res.report == out / "report.md" and res.report.is_file()
    for p in res.artefacts:
        assert Path(p).is_file(), p
    md = res.report.read_text()
    # every figure and file the report links exists
    for link in re.findall(r"\]\(([^)]+)\)", md):
        assert (out / link).is_file(), link
    nums = json.loads((out / "numbers.json").read_text())
    assert nums["sections"] == res.sections
    return md, nums


def test_reproduce_embedded_default(tmp_path):
    # no export: the games are collected from a population. A fixed one (scored as is) keeps this test quick;
    # the default population (`study`, refitted per fold) is exercised on the real export below.
    res = reproduce(ReportOptions(out=tmp_path, population="mixed", **SMALL))
    md, nums = _check_artefacts(res, tmp_path)
    for key in ("data", "paper_table", "models", "beta", "agents", "evaluation", "beta_sweep", "verdict"):
        assert res.sections[key] == "ok", (key, res.sections[key], nums.get("errors", {}).get(key))
    assert res.sections["survey"].startswith("not available")       # synthetic games carry no survey
    assert "_Not available: the games carry no survey" in md
    for f in ("figures/scores.png", "figures/beta_sweep.png", "results.csv", "beta_sweep.csv", "collected.jsonl"):
        assert (tmp_path / f).is_file(), f
    # the paper's reference numbers are printed as the paper's
    assert "-2.29" in md and "paper" in md.lower()
    ev = nums["evaluation"]["summaries"]
    assert set(ev) >= {"careful", "aggressive", "sarl", "vel-vi"}
    assert all(v["episodes"] == SMALL["episodes"] for v in ev.values())
    # the collected data is the study's four behaviors
    assert set(nums["data_rows"]) == {"randomBehavior", "semiCarefulBehavior", "aggressiveBehavior",
                                      "semiAggressiveBehavior"}
    sweep = nums["beta_sweep"]
    assert sweep and all(len(d) >= 3 for d in sweep.values())


def test_the_default_population_is_study():
    from narrow_road.experiments.report import _available_population
    from narrow_road.grid.rules import GridConfig
    assert ReportOptions().population is None and _available_population(None, GridConfig())[0] == "study"


def test_reproduce_on_the_study_export(study_export, tmp_path):
    # `study-fit` (a fixed file, scored as is): the default `study` is refitted in each of the validation's
    # five folds, about a minute a fold on a loaded 2-core machine (refitting a recipe per fold:
    # test_humans_validation; the study model's no-timeout prior: test_humans_conditional)
    res = reproduce(ReportOptions(export=study_export, out=tmp_path, population="study-fit", **SMALL))
    md, nums = _check_artefacts(res, tmp_path)
    for key in ("data", "models", "beta", "evaluation", "survey", "verdict"):
        assert res.sections[key] == "ok", (key, res.sections[key], nums.get("errors", {}).get(key))
    # the data rows are the export's real games: mean scores recomputed from the games themselves
    from narrow_road.data.study import read_export
    ds = read_export(study_export).dataset.scored()
    agg = [g.agent_score for g in ds.games if g.behavior == "aggressiveBehavior"]
    assert nums["data_rows"]["aggressiveBehavior"]["agent"]["mean"] == pytest.approx(np.mean(agg))
    assert nums["data_rows"]["aggressiveBehavior"]["n"] == len(agg)
    assert nums["data"]["source"] == "export"
    assert (tmp_path / "survey.csv").is_file()
    assert not (tmp_path / "collected.jsonl").exists()
    # the paper's Careful row is the semi-careful games: its marker is drawn there, not on `careful`
    # how human are the simulated humans: leave one agent out against the agents as played
    assert res.sections["validation"] == "ok", nums.get("errors", {}).get("validation")
    val = nums["validation"]
    assert {s["model"] for s in val["summaries"]} == {nums["population"], "laplace-vel"}
    assert {p["behavior"]: p["verdict"] for p in val["played"]}["randomBehavior"] == "not-table"
    assert (tmp_path / "figures" / "validation.png").is_file() and (tmp_path / "validation.csv").is_file()
    assert "How human are the simulated humans" in md and "SARL's advantage" in md
    # the real-games comparison predicts the random agent as played, not the fixed random table
    from narrow_road.agents.played import played_agent
    from narrow_road.humans.laplace import LaplaceModel
    from narrow_road.planning import evaluate
    model = LaplaceModel.fit(ds, velocity=True)
    want = evaluate(ds.games[0].cfg, played_agent(study_export, "randomBehavior"), model).agent
    assert nums["predictions"]["random"]["predicted"]["velocity"] == pytest.approx(want)
    assert nums["paper_markers"]["careful"] == "semi-careful"
    # one value of beta: the one SARL is solved with is the one every place shows
    from narrow_road.experiments.report import beta_str, beta_value
    from narrow_road.planning import beta_report
    b = beta_value(beta_report(ds).all.beta)
    assert nums["beta_used"] == b and nums["agents"]["solved"]["sarl"]["beta"] == b
    assert f"β = {beta_str(b)}" in md
    # the sweep under both rewards, and why it is flat
    an = nums["beta_sweep_analysis"]
    assert set(an) == {"paper", "seed"} and set(nums["beta_sweep_seed"]) == set(nums["beta_sweep"])
    for reward, t in (("paper", nums["beta_sweep"]), ("seed", nums["beta_sweep_seed"])):
        for pop, d in t.items():       # "flat" is exactly "every beta gave the same means"
            same = len({(round(v["agent"], 9), round(v["human"], 9)) for v in d.values()}) == 1
            assert (pop in an[reward]["flat_on"]) == same
    if len(an["paper"]["flat_on"]) == len(nums["beta_sweep"]):
        assert "flat on every population" in md and "remaining path" in md and not nums["beta_sweep_best"]
    # identical rows are named and explained
    for g in nums["identical_rows"]:
        assert all(f"`{k}`" in md for k in g["agents"])


def test_sections_degrade_when_a_dependency_is_missing(tmp_path, monkeypatch):
    monkeypatch.setattr("narrow_road.experiments.report.exact_evaluate",
                        lambda *a, **k: (_ for _ in ()).throw(RuntimeError("no exact evaluation")))
    monkeypatch.setattr("narrow_road.experiments.report._beta_sweep",
                        lambda *a: (_ for _ in ()).throw(RuntimeError("sweep broke")))
    # a fixed population (scored as is, not refitted) and no learned agents: degradation is what is tested here
    import io

    from rich.console import Console
    log = io.StringIO()      # not a terminal (a pipe, a CI log): one line per section, with its status
    res = reproduce(ReportOptions(out=tmp_path, population="mixed", learned=False, **SMALL),
                    console=Console(file=log, width=200))
    lines = log.getvalue().splitlines()
    assert any(line.startswith("report: ") and line.endswith(" ...") for line in lines)
    assert any("not available: RuntimeError: sweep broke" in line and line.startswith("report: ") for line in lines)
    assert sum(line.startswith("report: ") and ": ok (" in line for line in lines) >= 3
    assert res.sections["predictions"].startswith("not available")
    assert res.sections["beta_sweep"] == "not available: RuntimeError: sweep broke"
    assert res.sections["evaluation"] == "ok"
    md = res.report.read_text()
    assert "_Not available: RuntimeError: sweep broke_" in md


def test_cli_evaluate_json_and_collect_round_trip(tmp_path):
    r = CliRunner().invoke(app, ["evaluate", "--agent", "careful", "--agent", "aggressive", "--humans", "mixed",
                                 "--episodes", "300", "--seed", "2", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert [s["agent"] for s in d["summaries"]] == ["careful", "aggressive"]
    assert d["baseline"] == "careful" and len(d["comparisons"]) == 3
    assert all(0 <= c["p_holm"] <= 1 for c in d["comparisons"])

    out = tmp_path / "c.jsonl"
    r = CliRunner().invoke(app, ["collect", "--humans", "cautious", "--episodes", "20", "--seed", "1", "--out",
                                 str(out), "--json"])
    assert r.exit_code == 0, r.output
    from narrow_road.data.io import read_dataset
    from narrow_road.humans.laplace import LaplaceModel
    ds = read_dataset(out)
    assert len(ds) == 80
    assert ds.behaviors() == ["aggressiveBehavior", "randomBehavior", "semiAggressiveBehavior",
                              "semiCarefulBehavior"]
    m = LaplaceModel.fit(ds, velocity=True)       # fit runs on it unchanged
    assert m.moves == sum(g.steps for g in ds)


def test_cli_errors_are_clear():
    r = CliRunner().invoke(app, ["evaluate", "--agent", "no-such-agent", "--episodes", "10"])
    assert r.exit_code == 2 and "unknown agent SPEC" in r.output
    r = CliRunner().invoke(app, ["evaluate", "--agent", "careful", "--humans", "nobody", "--episodes", "10"])
    assert r.exit_code == 2 and "unknown humans SPEC" in r.output


def test_parallel_results_do_not_depend_on_workers():
    from narrow_road.experiments.parallel import grid_tasks, run_tasks
    tasks = grid_tasks(["careful", "random"], ["mixed", "uniform-random"], [0, 1], 300)
    one = run_tasks(tasks, workers=1)
    two = run_tasks(tasks, workers=2)
    for a, b in zip(one, two):
        assert a.summary.to_dict() == b.summary.to_dict()
        np.testing.assert_array_equal(a.episodes.agent_score, b.episodes.agent_score)
    assert one[0].summary.to_dict() != one[1].summary.to_dict()   # different seeds differ


def test_paper_reference_table_is_the_papers():
    # the paper's welfare column is agent + human to rounding
    for k, (a, h, w) in PAPER_SCORES.items():
        assert abs(a + h - w) <= 0.011, k


def test_rank_shares_ties_and_names_the_tied_agents():
    from types import SimpleNamespace as NS
    from narrow_road.experiments.report import _rank

    def row(a):
        return NS(summary=NS(agent_score=NS(mean=a)))
    ev = {"vi": row(13.7), "vel-vi": row(15.08), "sarl": row(15.08), "careful": row(7.5), "x": row(16.0)}
    assert _rank(ev, "sarl", "agent_score") == (2, ["vel-vi"])
    assert _rank(ev, "x", "agent_score") == (1, [])
    assert _rank(ev, "careful", "agent_score") == (5, [])


def test_learned_agents_are_the_fixed_named_shipped_policies(tmp_path, monkeypatch):
    import shutil
    from narrow_road.experiments.report import REPORT_LEARNED, _learned_agents
    from narrow_road.grid.rules import GridConfig
    from narrow_road.files import SHIPPED_POLICIES
    # a user's own policy folder in the working directory changes nothing
    monkeypatch.chdir(tmp_path)
    shutil.copytree(SHIPPED_POLICIES / "ppo-mixed", tmp_path / "policies" / "my-ppo")
    notes = []
    got = _learned_agents(GridConfig(n=6), notes)
    assert set(got) == {f"sb3:{n}" for n in REPORT_LEARNED}
    assert not any(k.startswith("sb3:ppo-human") or k == "sb3:ppo-narrowroad" for k in got)   # other env / side
    assert notes == []
    assert _learned_agents(GridConfig(n=5), []) == {}                  # trained on n=6 only
    assert _learned_agents(GridConfig(n=6, bays=(4,)), []) == {}
