"""Sweeps (narrow_road.experiments.sweep): two-cell runs, resume, interruption, workers, Ray, config errors,
CLI, each game stored once (summaries by default)."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from narrow_road.cli import app
from narrow_road.data.io import read_dataset
from narrow_road.experiments.engine import run_episodes
from narrow_road.grid.rules import GridConfig
from narrow_road.registry import make_agent, make_humans
from narrow_road.experiments import sweep as sweep_mod
from narrow_road.experiments.sweep import SweepError, cell_paths, finished, load_sweep, parse_sweep, run_sweep

EPISODES = 150

TOML = f"""
name = "two"
episodes = {EPISODES}
games = true

[grid]
agents = ["careful", "aggressive"]
populations = ["mixed"]
seeds = [3]
"""


def two_cell(tmp_path, name="sw"):
    cfg = tmp_path / "two.toml"
    cfg.write_text(TOML)
    return load_sweep(cfg, out=tmp_path / name)


def cell_mtimes(sw):
    return {c["id"]: cell_paths(sw.out, c["id"])[0].stat().st_mtime_ns for c in sw.cells}


def test_two_cell_sweep_writes_dataset_and_summary(tmp_path):
    sw = two_cell(tmp_path)
    res = run_sweep(sw)
    assert (res.ran, res.skipped, len(res.rows)) == (2, 0, 2)
    ds = read_dataset(res.dataset)
    assert len(ds.games) == 2 * EPISODES and not ds.skipped
    for cell, row in zip(sw.cells, res.rows):
        games = [g for g in ds.games if g.extra["cell"] == cell["id"]]
        assert len(games) == EPISODES and all(g.game_id.startswith(cell["id"] + "/") for g in games)
        # the summary row is the mean of the cell's recorded games ...
        assert row["agent_score"] == pytest.approx(np.mean([g.agent_score for g in games]))
        assert row["human_score"] == pytest.approx(np.mean([g.human_score for g in games]))
        # ... and the engine's own result for that agent, population and seed (same seed, same result)
        cfg = GridConfig()
        direct = run_episodes(cfg, make_agent(cell["agent"], cfg), make_humans("mixed", cfg), EPISODES, 3,
                              record=False)
        assert row["agent_score"] == pytest.approx(direct.summary.agent_score.mean)
        assert row["collision_rate"] == pytest.approx(direct.summary.collision_rate.rate)
    lines = res.csv.read_text().splitlines()
    assert len(lines) == 3 and lines[0].startswith("cell,kind,agent,population,beta,seed")
    assert [ln.split(",")[2] for ln in lines[1:]] == ["careful", "aggressive"]
    summary = json.loads(res.json.read_text())
    assert [r["cell"] for r in summary["cells"]] == [c["id"] for c in sw.cells]


def test_rerun_skips_finished_cells(tmp_path):
    sw = two_cell(tmp_path)
    first = run_sweep(sw)
    before, csv_before = cell_mtimes(sw), first.csv.read_text()
    again = run_sweep(two_cell(tmp_path))
    assert (again.ran, again.skipped) == (0, 2)
    assert cell_mtimes(sw) == before
    assert again.rows == first.rows and again.csv.read_text() == csv_before


def test_deleting_one_cell_reruns_only_that_cell(tmp_path):
    sw = two_cell(tmp_path)
    first = run_sweep(sw)
    before = cell_mtimes(sw)
    data_before = first.dataset.read_bytes()
    keep, gone = sw.cells
    cell_paths(sw.out, gone["id"])[0].unlink()
    res = run_sweep(two_cell(tmp_path))
    assert (res.ran, res.skipped) == (1, 1)
    assert cell_paths(sw.out, keep["id"])[0].stat().st_mtime_ns == before[keep["id"]]
    assert res.rows == first.rows and res.dataset.read_bytes() == data_before
    # the kept cell's games were copied from the dataset, not stored twice
    assert not list((sw.out / "cells").glob("*.jsonl"))
    # a truncated dataset makes the cells whose games it held unfinished
    res.dataset.write_bytes(res.dataset.read_bytes()[:-10])
    assert finished(sw.out, keep) is None
    assert run_sweep(two_cell(tmp_path)).ran == 2


@pytest.mark.parametrize("workers", [1, 2])
def test_interrupted_sweep_keeps_the_first_cell_and_resumes(tmp_path, workers):
    sw = two_cell(tmp_path)
    done = []

    def stop(cell, stored):
        done.append(cell)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(sw, workers=workers, on_cell=stop)
    (first,) = done
    (second,) = [c for c in sw.cells if c is not first]
    assert finished(sw.out, first) is not None and finished(sw.out, second) is None
    assert not (sw.out / "summary.csv").exists()
    res = run_sweep(two_cell(tmp_path))
    assert (res.ran, res.skipped) == (1, 1)
    clean = run_sweep(two_cell(tmp_path, "clean"))
    assert res.csv.read_text() == clean.csv.read_text()
    assert res.dataset.read_bytes() == clean.dataset.read_bytes()


def test_a_failing_cell_is_reported_and_the_others_kept(tmp_path, monkeypatch):
    sw = two_cell(tmp_path)
    real = sweep_mod.run_cell

    def flaky(cell):
        if cell["agent"] == "aggressive":
            raise RuntimeError("worker lost")
        return real(cell)

    monkeypatch.setattr(sweep_mod, "run_cell", flaky)
    with pytest.raises(SweepError, match=r"(?s)1 of 2 cells failed.*aggressive.*worker lost"):
        run_sweep(sw)
    assert finished(sw.out, sw.cells[0]) is not None
    monkeypatch.setattr(sweep_mod, "run_cell", real)
    res = run_sweep(two_cell(tmp_path))
    assert (res.ran, res.skipped) == (1, 1)


def test_workers_2_equals_workers_1(tmp_path):
    one = run_sweep(two_cell(tmp_path, "w1"), workers=1)
    two = run_sweep(two_cell(tmp_path, "w2"), workers=2)
    assert two.ran == 2
    assert one.csv.read_text() == two.csv.read_text()
    assert one.dataset.read_bytes() == two.dataset.read_bytes()


def test_betas_cross_only_the_beta_agents_and_weight_the_score(tmp_path):
    sw = parse_sweep({"name": "b", "episodes": 40, "record": False,
                      "grid": {"agents": ["social-vi", "careful"], "populations": ["cautious"],
                               "betas": [0.0, 1.0], "seeds": [0]}}, out=tmp_path / "b")
    assert [(c["agent"], c["beta"]) for c in sw.cells] == [("social-vi", 0.0), ("social-vi", 1.0), ("careful", None)]
    res = run_sweep(sw)
    assert res.dataset is None and not (sw.out / "dataset.jsonl").exists()
    for r in res.rows:
        if r["beta"] is None:
            assert r["weighted_score"] is None
        else:
            assert r["weighted_score"] == pytest.approx(r["beta"] * r["agent_score"]
                                                        + (1 - r["beta"]) * r["human_score"])
    # a changed setting is a different cell: nothing stale is reused
    sw2 = parse_sweep({"name": "b", "episodes": 41, "record": False,
                       "grid": {"agents": ["careful"], "populations": ["cautious"], "seeds": [0]}}, out=tmp_path / "b")
    assert sw2.cells[0]["id"] != sw.cells[2]["id"]
    assert run_sweep(sw2).ran == 1


def test_json_and_toml_configs_give_the_same_cells(tmp_path):
    (tmp_path / "c.json").write_text(json.dumps({"name": "two", "episodes": EPISODES, "games": True, "grid": {
        "agents": ["careful", "aggressive"], "populations": ["mixed"], "seeds": [3]}}))
    a = load_sweep(tmp_path / "c.json", out=tmp_path / "x")
    b = two_cell(tmp_path, "x")
    assert [c["id"] for c in a.cells] == [c["id"] for c in b.cells]


GOOD = {"agents": ["careful"], "populations": ["mixed"], "seeds": [0]}


@pytest.mark.parametrize("cfg, field, forms", [
    ({"grid": GOOD, "episods": 10}, "episods", "valid keys: name, kind, episodes"),
    ({"grid": {**GOOD, "seed": [0]}}, "seed", "valid keys: agents, populations, betas, seeds"),
    ({"grid": {**GOOD, "agents": []}}, "grid.agents is empty", "list of agent SPECs"),
    ({"grid": {**GOOD, "populations": []}}, "grid.populations is empty", "list of humans SPECs"),
    ({"grid": {**GOOD, "seeds": []}}, "grid.seeds is empty", "non-negative integers"),
    ({"grid": {"agents": ["careful"], "seeds": [0]}}, "grid.populations is missing", "humans SPECs"),
    ({"grid": {**GOOD, "agents": ["careful", "nope"]}}, r"grid.agents\[1\]", "Valid: aggressive"),
    ({"grid": {**GOOD, "populations": ["mixd"]}}, r"grid.populations\[0\]", "assertive, cautious, mixed"),
    ({"grid": {**GOOD, "agents": ["sarl"], "betas": [0.5, 1.5]}}, r"grid.betas\[1\] = 1.5", r"\[0, 1\]"),
    ({"grid": {**GOOD, "agents": ["sarl"], "betas": [-0.1]}}, r"grid.betas\[0\]", r"\[0, 1\]"),
    ({"grid": {**GOOD, "agents": ["sarl"], "betas": []}}, "grid.betas is empty", r"\[0, 1\]"),
    ({"grid": {**GOOD, "betas": [0.5]}}, "grid.betas", "agents with a beta: vi"),
    ({"grid": {**GOOD, "seeds": [0, -1]}}, r"grid.seeds\[1\]", "non-negative integers"),
    ({"grid": GOOD, "kind": "search"}, "kind", "'evaluate', 'train'"),
    ({"grid": GOOD, "episodes": 0}, "episodes", "positive integer"),
    ({"grid": GOOD, "dataset": "csv"}, "dataset", "jsonl, parquet"),
    ({"grid": GOOD, "board": {"n": 2}}, "board.n", "integer >= 3"),
    ({"grid": GOOD, "board": {"cols": 6}}, "cols", "valid keys: n, bays, max_steps"),
    ({"grid": GOOD, "kind": "train", "train": {"algo": "sac"}}, "train.algo", "ppo, dqn, maskable-ppo"),
    ({"kind": "train", "grid": GOOD}, "grid.agents is not used", "train"),
    ({"episodes": 5}, r"\[grid\] is missing", "populations, seeds"),
])
def test_config_errors_name_the_field_and_the_valid_forms(cfg, field, forms):
    with pytest.raises(SweepError) as e:
        parse_sweep(cfg)
    msg = str(e.value)
    import re
    assert re.search(field, msg), msg
    assert re.search(forms, msg), msg


def test_config_file_errors(tmp_path):
    (tmp_path / "a.yaml").write_text("x: 1")
    with pytest.raises(SweepError, match=r"unknown format '.yaml'; valid: .toml or .json"):
        load_sweep(tmp_path / "a.yaml")
    (tmp_path / "b.toml").write_text("grid = [")
    with pytest.raises(SweepError, match="not valid TOML"):
        load_sweep(tmp_path / "b.toml")
    with pytest.raises(SweepError, match="no such file"):
        load_sweep(tmp_path / "missing.json")


def test_cli_json_output(tmp_path):
    cfg = tmp_path / "two.toml"
    cfg.write_text(TOML)
    runner = CliRunner()
    r = runner.invoke(app, ["sweep", str(cfg), "--out", str(tmp_path / "cli"), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert (d["cells"], d["ran"], d["done_before"]) == (2, 2, 0)
    assert [s["agent"] for s in d["summary"]] == ["careful", "aggressive"]
    assert d["csv"] == str(tmp_path / "cli" / "summary.csv")
    d2 = json.loads(runner.invoke(app, ["sweep", str(cfg), "--out", str(tmp_path / "cli"), "--json"]).stdout)
    assert (d2["ran"], d2["done_before"]) == (0, 2) and d2["summary"] == d["summary"]
    bad = tmp_path / "bad.toml"
    bad.write_text(TOML.replace('"mixed"', '"mixd"'))
    r = runner.invoke(app, ["sweep", str(bad), "--json"])
    assert r.exit_code != 0 and "grid.populations[0]" in r.output


def test_ray_local_two_cell_sweep_equals_local(tmp_path):
    pytest.importorskip("ray", reason="Ray is not installed (optional extra: pip install 'narrow-road[ray]')")
    local = run_sweep(two_cell(tmp_path, "local"))
    ray_res = run_sweep(two_cell(tmp_path, "ray"), workers=2, ray_address="local")
    assert (ray_res.ran, ray_res.skipped) == (2, 0)
    assert ray_res.csv.read_text() == local.csv.read_text()
    assert ray_res.dataset.read_bytes() == local.dataset.read_bytes()
    shutil.rmtree(tmp_path / "ray" / "cells")
    assert not finished(tmp_path / "ray", two_cell(tmp_path, "ray").cells[0])


def test_training_sweep_trains_evaluates_and_resumes(tmp_path):
    pytest.importorskip("stable_baselines3")
    cfg = {"name": "tr", "kind": "train", "episodes": 30, "games": True,
           "train": {"algo": "ppo", "steps": 64, "n_envs": 1,
                     "hyperparams": {"n_steps": 32, "batch_size": 32, "n_epochs": 1}},
           "grid": {"populations": ["cautious"], "seeds": [0, 1]}}
    sw = parse_sweep(cfg, out=tmp_path / "tr")
    res = run_sweep(sw)
    assert res.ran == 2 and [r["seed"] for r in res.rows] == [0, 1] and [r["beta"] for r in res.rows] == [1.0, 1.0]
    for c, r in zip(sw.cells, res.rows):
        man = json.loads((tmp_path / "tr" / "policies" / c["id"] / "manifest.json").read_text())
        assert man["seed"] == c["seed"] and man["population"] == "cautious"
        assert r["agent"] == f"sb3:{c['id']}"
    assert len(read_dataset(res.dataset).games) == 60
    again = run_sweep(parse_sweep(cfg, out=tmp_path / "tr"))
    assert (again.ran, again.skipped) == (0, 2) and again.rows == res.rows


@pytest.mark.parametrize("name, kind, cells", [("sweep_beta.toml", "evaluate", 108), ("sweep_train.toml", "train", 12)])
def test_example_configs_are_valid(name, kind, cells):
    from pathlib import Path
    sw = load_sweep(Path(__file__).resolve().parents[1] / "scripts" / name)
    assert sw.kind == kind and len(sw.cells) == cells


def test_parquet_dataset_holds_the_same_games(tmp_path):
    j = run_sweep(two_cell(tmp_path, "j"))
    cfg = tmp_path / "p.toml"
    cfg.write_text(TOML.replace('episodes', 'dataset = "parquet"\nepisodes'))
    p = run_sweep(load_sweep(cfg, out=tmp_path / "p"))
    assert p.dataset.suffix == ".parquet"
    a, b = read_dataset(j.dataset), read_dataset(p.dataset)
    assert not b.skipped and len(b.games) == len(a.games)
    assert [(g.game_id, g.agent_score, g.outcome, g.extra["cell"]) for g in a.games] == \
        [(g.game_id, g.agent_score, g.outcome, g.extra["cell"]) for g in b.games]
    assert all((x.agent_cells == y.agent_cells).all() for x, y in zip(a.games, b.games))


def _sizes(out):
    return {p.relative_to(out).as_posix(): p.stat().st_size for p in out.rglob("*") if p.is_file()}


def test_summaries_by_default_and_each_game_stored_once(tmp_path):
    (tmp_path / "s.toml").write_text(TOML.replace("games = true\n", ""))
    summ = run_sweep(load_sweep(tmp_path / "s.toml", out=tmp_path / "s"))
    assert summ.dataset is None and not any(p.endswith((".jsonl", ".parquet")) for p in _sizes(summ.out))
    full = run_sweep(two_cell(tmp_path, "g"))
    assert summ.rows == [{**r, "cell": s["cell"]} for r, s in zip(full.rows, summ.rows)]
    sizes = _sizes(full.out)
    games = [p for p in sizes if p.endswith(".jsonl")]
    assert games == ["dataset.jsonl"]              # no per-cell copy left beside the dataset
    # the summary-only folder is a small fraction of the one holding the games
    assert sum(_sizes(summ.out).values()) < 0.2 * sum(sizes.values())
    idx = json.loads(full.json.read_text())["dataset_cells"]
    data = full.dataset.read_bytes()
    for c in full.rows:                             # the index points at each cell's own games
        a, b, n = idx[c["cell"]]
        lines = data[a:b].decode().splitlines()
        assert len(lines) == n == EPISODES and all(json.loads(x)["extra"]["cell"] == c["cell"] for x in lines)


def test_games_flag_and_config_key(tmp_path):
    (tmp_path / "s.toml").write_text(TOML.replace("games = true\n", ""))
    runner = CliRunner()
    r = runner.invoke(app, ["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "a"), "--games", "--json"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "a" / "dataset.jsonl").is_file()
    r = runner.invoke(app, ["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "b"), "--json"])
    assert r.exit_code == 0 and not (tmp_path / "b" / "dataset.jsonl").exists()
    assert parse_sweep({"grid": GOOD, "record": True}).record          # the older name still works
    with pytest.raises(SweepError, match="disagree"):
        parse_sweep({"grid": GOOD, "record": True, "games": False})
    with pytest.raises(SweepError, match="games must be true or false"):
        parse_sweep({"grid": GOOD, "games": "yes"})


@pytest.mark.parametrize("fmt", ["jsonl", "parquet"])
def test_a_grown_grid_keeps_the_earlier_games_and_equals_a_clean_run(tmp_path, fmt):
    text = TOML.replace("episodes", f'dataset = "{fmt}"\nepisodes')
    (tmp_path / "one.toml").write_text(text)
    (tmp_path / "two.toml").write_text(text.replace("seeds = [3]", "seeds = [3, 4]"))
    run_sweep(load_sweep(tmp_path / "one.toml", out=tmp_path / "r"))
    grown = run_sweep(load_sweep(tmp_path / "two.toml", out=tmp_path / "r"))
    assert (grown.ran, grown.skipped) == (2, 2)
    clean = run_sweep(load_sweep(tmp_path / "two.toml", out=tmp_path / "clean"))
    assert grown.csv.read_text() == clean.csv.read_text()
    a, b = read_dataset(grown.dataset), read_dataset(clean.dataset)
    assert [(g.game_id, g.agent_score, g.extra["cell"]) for g in a.games] == \
        [(g.game_id, g.agent_score, g.extra["cell"]) for g in b.games]
