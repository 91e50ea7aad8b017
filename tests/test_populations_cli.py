"""CLI: ``populations`` and ``calibrate``."""
from __future__ import annotations

import json

import numpy as np
from typer.testing import CliRunner

from narrow_road.cli import app
from narrow_road.humans.calibrate import simulate_dataset
from narrow_road.humans.players import make_player
from narrow_road.humans.populations import Population, population_names
from narrow_road.grid.rules import GridConfig
from narrow_road.registry import make_humans

runner = CliRunner()


def test_populations_lists_every_shipped_population():
    r = runner.invoke(app, ["populations", "--json"])
    assert r.exit_code == 0, r.output
    got = json.loads(r.output)
    assert [d["name"] for d in got] == population_names()
    r = runner.invoke(app, ["populations", "mixed"])
    assert r.exit_code == 0 and "level-k" in r.output
    r = runner.invoke(app, ["populations", "nobody"])
    assert r.exit_code == 2 and "unknown population" in r.output


def test_calibrate_writes_a_population_usable_as_a_humans_spec(tmp_path):
    from narrow_road.data.io import write_dataset
    cfg = GridConfig()
    truth = Population([{"type": "yielder", "weight": 1, "params": {"reach": 3.0, "hesitation": 0.1, "eps": 0.1}}])
    ds = simulate_dataset(cfg, make_player("pusher", patience={"uniform": [0, 4]}), truth, 300,
                          np.random.default_rng(0))
    data = write_dataset(ds, tmp_path / "games.jsonl")
    out = tmp_path / "pop.json"
    r = runner.invoke(app, ["calibrate", str(data), "--out", str(out), "--types", "yielder,uniform", "--json"])
    assert r.exit_code == 0, r.output
    spec = json.loads(out.read_text())
    comps = {c["type"]: c for c in spec["components"]}
    assert comps["yielder"]["weight"] > 0.8 and abs(comps["yielder"]["params"]["reach"] - 3.0) < 0.5
    assert isinstance(make_humans(f"pop:{out}"), Population)
    r = runner.invoke(app, ["calibrate", str(data), "--out", str(out), "--types", "bully"])
    assert r.exit_code == 2 and "bully" in r.output
    r = runner.invoke(app, ["calibrate", str(tmp_path / "missing.json"), "--out", str(out)])
    assert r.exit_code == 2 and "not found" in r.output
