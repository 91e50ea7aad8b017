"""The toolkit's dataset format: round trips (jsonl, parquet), reader guarantees, atomic writes."""
from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from narrow_road.data.io import (
    DatasetError, export_to_dataset, read_dataset, read_games, record_to_dict, write_dataset,
)
from narrow_road.data.records import Dataset, GameRecord, Skipped
from narrow_road.grid.rules import (
    AGENT, HUMAN, OUTCOME_NAMES, RUNNING, GridConfig, advance, initial_state,
)

from test_data_study import entry, write


def random_game(cfg: GridConfig, rng, gid="sim-0") -> GameRecord:
    """Both players pick uniformly among their legal actions until the game ends."""
    s = initial_state(cfg, 1)
    cells, acts = [], []
    while s.outcome[0] == RUNNING:
        a = rng.choice(cfg.legal_actions(AGENT, int(s.agent[0]))) if not s.agent_home[0] else 1
        h = rng.choice(cfg.legal_actions(HUMAN, int(s.human[0])))
        cells.append((int(s.agent[0]), int(s.human[0])))
        acts.append((a, h))
        s = advance(cfg, s, a, h)
    c, a = np.array(cells), np.array(acts)
    return GameRecord(gid, "random", c[:, 0], c[:, 1], a[:, 0], a[:, 1], float(s.agent_score[0]),
                      float(s.human_score[0]), OUTCOME_NAMES[s.outcome[0]], n=cfg.n, bays=cfg.bays,
                      survey={"wisely_value": 3.0}, extra={"seed": np.int64(7), "t": int(s.t[0])})


def dicts(ds):
    return [record_to_dict(g) for g in ds.games]


@pytest.mark.parametrize("suffix", [".jsonl", ".parquet"])
def test_round_trip_of_the_shared_export(study_export, tmp_path, suffix):
    ds = export_to_dataset(study_export)
    p = write_dataset(ds, tmp_path / f"study{suffix}")
    back = read_dataset(p)
    assert dicts(back) == dicts(ds)
    assert [(s.game_id, s.reason) for s in back.skipped] == [(s.game_id, s.reason) for s in ds.skipped]
    for a, b in zip(ds.games, back.games):
        assert a.agent_cells.dtype == b.agent_cells.dtype and np.array_equal(a.human_actions, b.human_actions)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 8), suffix=st.sampled_from([".jsonl", ".parquet"]),
       bays=st.sampled_from([None, "some"]))
def test_round_trip_of_random_games(tmp_path_factory, seed, n, suffix, bays):
    rng = np.random.default_rng(seed)
    b = None if bays is None else tuple(sorted(rng.choice(np.arange(1, n + 1), size=2, replace=False).tolist()))
    cfg = GridConfig(n=n, bays=b, max_steps=40)
    ds = Dataset([random_game(cfg, rng, f"sim-{i}") for i in range(3)], [Skipped("x", "because")], "sim")
    p = write_dataset(ds, tmp_path_factory.mktemp("rt") / f"d{suffix}")
    back = read_dataset(p)
    assert dicts(back) == dicts(ds) and back.skipped == ds.skipped
    assert back.games[0].extra["seed"] == 7


def _jsonl(tmp_path, lines, header=None):
    header = header or {"format": "narrow-road-dataset", "version": 1, "n": 6, "bays": None,
                        "games": len(lines), "skipped": []}
    p = tmp_path / "d.jsonl"
    p.write_text("\n".join([json.dumps(header)] + [x if isinstance(x, str) else json.dumps(x) for x in lines]) + "\n")
    return p


def _good(tmp_path):
    from narrow_road.data.study import read_export
    return record_to_dict(read_export(write(tmp_path, {"g": entry()})).games[0])


def test_bad_lines_are_skipped_with_line_numbers(tmp_path):
    good = _good(tmp_path)
    bad = {
        "not json": "{oops",
        "missing cells": {k: v for k, v in good.items() if k != "agent_cells"} | {"game_id": "m"},
        "illegal": good | {"game_id": "i", "agent_actions": ["up"] + good["agent_actions"][1:]},
        "jump": good | {"game_id": "j", "human_cells": ["a1", "a3", "a3", "a4", "a5"]},
        "lengths": good | {"game_id": "l", "human_actions": good["human_actions"][:-1]},
        "outcome": good | {"game_id": "o", "outcome": "won"},
        "unknown field": good | {"game_id": "u", "colour": "red"},
        "one score": good | {"game_id": "s", "agent_score": None},
        "bad cell": good | {"game_id": "c", "agent_cells": ["z6"] + good["agent_cells"][1:]},
        "bad n": good | {"game_id": "n", "n": 2},
    }
    p = _jsonl(tmp_path, [good] + list(bad.values()) + [good | {"game_id": "g2"}])
    ds = read_dataset(p)
    assert [g.game_id for g in ds.games] == ["g", "g2"]
    assert len(ds.skipped) == len(bad)
    want = ["not JSON", "is not a list of strings", "illegal action", "does not follow", "differ in length",
            "outcome 'won'", "unknown field", "only one of", "unparseable move", "GridConfig.n"]
    for k, (s, w) in enumerate(zip(ds.skipped, want)):
        assert s.reason.startswith(f"line {k + 3}: ") and w in s.reason, s


def test_truncated_file_is_reported(tmp_path):
    good = _good(tmp_path)
    p = _jsonl(tmp_path, [good], header={"format": "narrow-road-dataset", "version": 1, "n": 6, "games": 3})
    ds = read_dataset(p)
    assert len(ds.games) == 1 and "header says 3 games but the file holds 1" in ds.skipped[-1].reason


@pytest.mark.parametrize("content, want", [
    ("", "empty file"),
    ("{not json\n", "not JSON"),
    ('{"format": "other"}\n', "no narrow-road dataset header"),
    ('{"format": "narrow-road-dataset", "version": 99}\n', "version 99 is not supported"),
])
def test_not_a_dataset(tmp_path, content, want):
    p = tmp_path / "x.jsonl"
    p.write_text(content)
    with pytest.raises(DatasetError, match=want):
        read_dataset(p)


def test_bad_paths(tmp_path):
    with pytest.raises(DatasetError, match="unknown dataset format"):
        read_dataset(tmp_path / "x.csv")
    with pytest.raises(DatasetError, match="no such file"):
        read_dataset(tmp_path / "x.jsonl")
    (tmp_path / "x.parquet").write_text("not parquet")
    with pytest.raises(DatasetError, match="not a Parquet file"):
        read_dataset(tmp_path / "x.parquet")
    pq.write_table(pa.table({"a": [1]}), tmp_path / "y.parquet")
    with pytest.raises(DatasetError, match="without a narrow-road dataset header"):
        read_dataset(tmp_path / "y.parquet")


def test_bad_parquet_rows_are_skipped_with_row_numbers(tmp_path):
    ds = read_dataset(_jsonl(tmp_path, [_good(tmp_path)]))
    p = write_dataset(ds, tmp_path / "d.parquet")
    t = pq.read_table(p)
    rows = t.to_pylist()
    rows.append(rows[0] | {"game_id": "bad", "human_cells": ["a1", "a1", "a1", "a1", "a1"]})
    rows.append(rows[0] | {"game_id": "badjson", "extra": "{nope"})
    pq.write_table(pa.Table.from_pylist(rows, schema=t.schema), p)
    back = read_dataset(p)
    assert [g.game_id for g in back.games] == ["g"]
    reasons = {s.game_id: s.reason for s in back.skipped}
    assert reasons["bad"].startswith("row 2: move 2") and reasons["badjson"].startswith("row 3: extra is not JSON")


def test_writes_are_atomic(tmp_path):
    ds = read_dataset(_jsonl(tmp_path, [_good(tmp_path)]))
    out = tmp_path / "out.jsonl"
    write_dataset(ds, out)
    before = out.read_bytes()
    ds.games[0].extra["bad"] = object()
    with pytest.raises(TypeError):
        write_dataset(ds, out)
    assert out.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["d.jsonl", "export.json", "out.jsonl"]


def test_read_games_takes_exports_and_datasets(study_export, tmp_path):
    a = read_games(study_export)
    b = read_games(write_dataset(a, tmp_path / "s.jsonl"))
    assert dicts(a) == dicts(b)


@pytest.mark.parametrize("suffix", [".jsonl", ".parquet"])
def test_mixed_boards_in_one_file(tmp_path, suffix):
    rng = np.random.default_rng(3)
    games = [random_game(GridConfig(n=4), rng, "four"), random_game(GridConfig(n=7, bays=(2, 6)), rng, "seven")]
    ds = Dataset(games, [], "mixed")
    back = read_dataset(write_dataset(ds, tmp_path / f"m{suffix}"))
    assert dicts(back) == dicts(ds) and [(g.n, g.bays) for g in back] == [(4, None), (7, (2, 6))]
