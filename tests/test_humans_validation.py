"""Validation by outcomes (narrow_road.humans.validation, `narrow-road validate-humans`): outcome features
on hand-worked games, a known population recovered within noise on synthetic data, errors."""
from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from narrow_road.agents.table import table_from_policy
from narrow_road.data.records import Dataset, GameRecord
from narrow_road.experiments.collect import DATA_GATHERING, STUDY_NAMES, collect
from narrow_road.experiments.engine import run_episodes
from narrow_road.grid.rules import ADVANCE, DOWN, FIRST_AGENT, STAY, UP, GridConfig, parse_cell
from narrow_road.humans.validation import (
    ValidationError, compare, dist_ll, dist_ll_reference, game_features, validate,
)
from narrow_road.registry import make_agent, make_humans

CFG = GridConfig()


def test_features_of_a_hand_worked_game():
    c = lambda s: parse_cell(CFG, s)  # noqa: E731
    # the agent pulls into b5 and waits; the human drives a1 -> a6 through; then the agent goes home
    agent_cells = [c("a6"), c("a5"), c("b5"), c("b5"), c("b5"), c("b5"), c("a5"), c("a4"), c("a3"), c("a2")]
    agent_acts = [ADVANCE, DOWN, STAY, STAY, STAY, UP, ADVANCE, ADVANCE, ADVANCE, ADVANCE]
    human_cells = [c("a1"), c("a2"), c("a3"), c("a4"), c("a5"), c("a6"), c("a6"), c("a6"), c("a6"), c("a6")]
    human_acts = [ADVANCE] * 5 + [STAY] * 5
    g = GameRecord("g", "X", np.array(agent_cells), np.array(human_cells), np.array(agent_acts),
                   np.array(human_acts), agent_score=0.0, human_score=0.0)
    f = game_features([g], CFG)
    assert f.outcome[0] == 0 and f.steps[0] == 10
    assert f.first[0] == 2                             # the human got through first
    assert f.agent_wait[0] == 1 + c("a5")              # its first non-advance move: down from a5
    assert f.human_wait[0] == 0                        # never waited before arriving
    # the same game through the engine's rules gives the engine's scores
    from narrow_road.data.replay import replay
    r = replay(Dataset([g])).games[0]
    assert (f.agent_score[0], f.human_score[0]) == (r.agent_score, r.human_score)


def test_features_agree_with_the_engine_on_simulated_games():
    res = run_episodes(CFG, make_agent("semi-aggressive", CFG), make_humans("mixed", CFG), 300, 4, record=True)
    f = game_features(res.dataset.games, CFG)
    ep = res.episodes
    np.testing.assert_array_equal(f.agent_score, ep.agent_score)
    np.testing.assert_array_equal(f.steps, ep.steps)
    np.testing.assert_array_equal(f.first, ep.first)
    assert (f.first == FIRST_AGENT).any()


def test_compare_covers_a_sample_of_the_simulated_distribution_itself():
    res = run_episodes(CFG, make_agent("aggressive", CFG), make_humans("mixed", CFG), 4000, 1, record=True)
    sim = game_features(res.dataset.games, CFG)
    sub = game_features(res.dataset.games[:90], CFG)
    q = compare(sub, sim, np.random.default_rng(0))
    for name, d in q.items():
        assert d["pi_low"] <= d["pred"] <= d["pi_high"], name
        assert d["real_low"] <= d["real"] <= d["real_high"], name
    assert q["agent_score"]["covered"] and q["collision_rate"]["covered"]
    # a sample of the simulated games scores at least as well as their own leave-one-out histograms
    assert dist_ll(sub, sim, CFG)["total"] >= dist_ll_reference(sub, CFG)["total"] - 0.5


@pytest.fixture(scope="module")
def synthetic():
    """Games of a known population against the four data-gathering agents, like the study's."""
    ds = collect(CFG, DATA_GATHERING, humans="mixed", episodes_per_agent=90, seed=11)
    tables = {STUDY_NAMES[a]: table_from_policy(make_agent(a, CFG), CFG) for a in DATA_GATHERING}
    return ds, tables


def test_the_known_population_scores_within_noise_and_a_wrong_one_does_not(synthetic):
    ds, tables = synthetic
    rep = validate(ds, ["mixed", "uniform-random"], simulate=run_episodes, tables=tables, episodes=2000, seed=0, folds=0,
                   in_sample=False)
    truth, wrong = (next(s for s in rep.summaries if s.model == m) for m in ("mixed", "uniform-random"))
    assert not truth.refitted and truth.agents == 4
    assert truth.chi2_critical == pytest.approx(9.4877, abs=1e-3)
    assert truth.chi2_score < 13.28 and truth.chi2_collisions < 13.28     # chi-square(4) 99% point
    assert truth.coverage_score >= 0.75 and truth.coverage_collision >= 0.75
    assert truth.score_mae < 3 * truth.score_mae_noise
    assert wrong.chi2_score > 3 * truth.chi2_critical and wrong.score_mae > truth.score_mae
    assert wrong.dist_ll < truth.dist_ll
    assert all(p["verdict"] == "table" for p in rep.played)


def test_a_recipe_is_refitted_per_fold(synthetic):
    ds, tables = synthetic
    seen = []
    from narrow_road.humans.recipe import RECIPES, Recipe

    def fit(d, cfg, rng):
        seen.append(sorted({g.behavior for g in d.games}))
        return RECIPES["laplace-vel"].fit(d, cfg, rng)

    rep = validate(ds, [Recipe("spy", fit, "laplace-vel, recording its folds")], simulate=run_episodes, tables=tables,
                   episodes=300, seed=0, folds=3)
    b = sorted(STUDY_NAMES[a] for a in DATA_GATHERING)
    assert seen[:4] == [[x for x in b if x != h] for h in b]      # leave one agent out
    assert seen[4] == b and len(seen) == 4 + 1 + 3                 # in-sample, then the 3 move folds
    s = {x.kind: x for x in rep.summaries}
    assert s["loao"].refitted and np.isfinite(s["loao"].move_ll) and "3-fold" in s["loao"].move_ll_kind
    assert all(r.fit_games < len(ds.games) for r in rep.rows if r.kind == "loao")


def test_bad_data_gets_a_clear_error(synthetic):
    ds, _ = synthetic
    one = Dataset([g for g in ds.games if g.behavior == "aggressiveBehavior"])
    with pytest.raises(ValidationError, match="at least two behaviors.*has 1 \\(aggressiveBehavior\\)"):
        validate(one, ["mixed"], simulate=run_episodes, episodes=50, folds=0)
    few = Dataset([g for g in ds.games if g.behavior != "randomBehavior"]
                  + [g for g in ds.games if g.behavior == "randomBehavior"][:4])
    with pytest.raises(ValidationError, match="'randomBehavior' has only 4 scored games"):
        validate(few, ["mixed"], simulate=run_episodes, episodes=50, folds=0)


def test_cli_errors_are_one_line(tmp_path, synthetic):
    from narrow_road.cli import app
    from narrow_road.data.io import write_dataset
    ds, _ = synthetic
    data = tmp_path / "games.jsonl"
    write_dataset(Dataset([g for g in ds.games if g.behavior == "aggressiveBehavior"]), data)
    r = CliRunner().invoke(app, ["validate-humans", str(data), "--humans", "mixed", "--folds", "0"])
    assert r.exit_code == 2 and "at least two behaviors" in r.output and "Traceback" not in r.output
    wrong = tmp_path / "not-a-model.json"
    wrong.write_text(json.dumps({"semiCarefulBehavior": {"a6 a1,a-9 a-9": "left"}}))
    for spec in (f"model:{wrong}", f"pop:{wrong}", f"bc:{wrong}", "no-such-model"):
        r = CliRunner().invoke(app, ["validate-humans", str(data), "--humans", spec])
        assert r.exit_code == 2 and "error:" in r.output and "Traceback" not in r.output, (spec, r.output)
        assert len(r.output.strip().splitlines()) <= 3, r.output


def test_cli_writes_json_csv_and_figure(tmp_path, synthetic):
    from narrow_road.cli import app
    from narrow_road.data.io import write_dataset
    ds, _ = synthetic
    data = tmp_path / "games.jsonl"
    write_dataset(ds, data)
    out = tmp_path / "val"
    r = CliRunner().invoke(app, ["validate-humans", str(data), "--humans", "laplace", "--humans", "mixed",
                                 "--episodes", "100", "--folds", "2", "--json", "--out", str(out)])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert {s["model"] for s in d["summaries"]} == {"laplace", "mixed"}
    assert {(p.name) for p in out.iterdir()} == {"validation.json", "validation.csv", "validation.png"}
    assert (out / "validation.png").read_bytes()[:4] == b"\x89PNG"
    lines = (out / "validation.csv").read_text().splitlines()
    assert lines[0].startswith("model,kind,behavior,quantity") and len(lines) == 1 + 3 * 4 * 6     # laplace: loao + in-sample; mixed: loao
