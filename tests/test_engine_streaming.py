"""The chunked engine: the same numbers as the unchunked one, independent of where chunks run, at
constant memory; --out datasets streamed atomically."""
from __future__ import annotations

import json
import tracemalloc

import numpy as np
import pytest

from narrow_road.data.io import DatasetError, DatasetWriter, read_dataset
from narrow_road.experiments.engine import run_episodes
from narrow_road.experiments.parallel import ProcessExecutor
from narrow_road.stats import ValueCounts
from narrow_road.experiments.streaming import (SummaryStream, chunk_streams, chunks, compare_streams,
                                               evaluate_many, evaluate_stream, run_chunk, ChunkJob)
from narrow_road.grid.rules import GridConfig
from narrow_road.registry import make_agent, make_humans

CFG = GridConfig()


def test_one_chunk_is_the_unchunked_engine():
    r = evaluate_stream(CFG, "sarl", "mixed", 3000, 4)
    e = run_episodes(CFG, make_agent("sarl", CFG), make_humans("mixed", CFG), 3000, 4, record=False)
    assert r.stream.counts["agent"] == ValueCounts.of(e.episodes.agent_score)
    assert r.stream.counts["welfare"] == ValueCounts.of(e.episodes.welfare)
    a, b = r.summary, e.summary
    assert (a.episodes, a.collision_rate, a.timeout_rate, a.first) == (b.episodes, b.collision_rate, b.timeout_rate,
                                                                      b.first)
    assert a.mean_steps == pytest.approx(b.mean_steps) and a.agent_score.mean == pytest.approx(b.agent_score.mean)
    assert a.agent_score.sd == pytest.approx(b.agent_score.sd, rel=1e-12)


def test_chunks_are_the_chunked_episodes_and_do_not_depend_on_the_workers():
    """Chunk k is run_episodes with chunk k's generators; the stream is their union, whether the chunks
    run here or in two worker processes (and in whatever order they finish)."""
    assert chunks(10, 4) == [(0, 0, 4), (1, 4, 4), (2, 8, 2)]
    local = evaluate_stream(CFG, "careful", "mixed", 5000, 7, chunk=2000)
    assert local.meta["chunks"] == 3
    eps = [run_chunk(ChunkJob(CFG, "careful", "mixed", 7, k, s, n)).episodes for k, s, n in chunks(5000, 2000)]
    ref = ValueCounts.of(np.concatenate([e.human_score for e in eps]))
    assert local.stream.counts["human"] == ref
    par = evaluate_many(CFG, ["careful", "aggressive"], "mixed", 5000, 7, chunk=2000, executor=ProcessExecutor(2))
    assert par[0].stream.to_dict() == local.stream.to_dict()
    assert par[0].summary.to_dict() == local.summary.to_dict()
    assert par[1].summary.agent == "aggressive"
    # chunks draw from distinct generators: no two chunks see the same participants' noise
    a, b = chunk_streams(7, 1)["humans_act"].random(4), chunk_streams(7, 2)["humans_act"].random(4)
    assert not np.allclose(a, b)
    assert np.array_equal(chunk_streams(7, 0)["humans_act"].random(4),
                          np.random.default_rng(np.random.SeedSequence(7).spawn(4)[1]).random(4))


def test_stream_round_trips_and_merges_in_any_order():
    r = evaluate_stream(CFG, "sarl", "mixed", 3000, 1, chunk=1000)
    s = SummaryStream.from_dict(json.loads(json.dumps(r.stream.to_dict())))
    assert s.summary().to_dict() == r.summary.to_dict()
    parts = [SummaryStream("a", "h", 1).add(run_chunk(ChunkJob(CFG, "sarl", "mixed", 1, k, st, n)).episodes)
             for k, st, n in chunks(3000, 1000)]
    fwd = parts[0].merge(parts[1]).merge(parts[2])
    rev = parts[2].merge(parts[1]).merge(parts[0])
    assert fwd.to_dict() == rev.to_dict()
    assert fwd.counts["agent"] == r.stream.counts["agent"]


def test_comparisons_from_streams():
    res = {a: evaluate_stream(CFG, a, "mixed", 4000, 0, chunk=1500) for a in ("sarl", "aggressive")}
    comps = compare_streams(res, "sarl", np.random.default_rng(0))
    assert [c.measure for c in comps] == ["agent", "human", "welfare"]
    d = comps[0]
    assert d.diff == pytest.approx(res["aggressive"].summary.agent_score.mean - res["sarl"].summary.agent_score.mean)
    assert d.diff_low < d.diff < d.diff_high and d.p_holm < 1e-6


def test_memory_is_set_by_the_chunk_not_the_episodes():
    from narrow_road.experiments.tabulate import maybe_tabulate
    agent, humans = maybe_tabulate(make_agent("sarl", CFG), CFG, 0), make_humans("uniform-random", CFG)
    evaluate_stream(CFG, agent, humans, 50, 0)                # warm caches (tables) outside the measurement

    def peak(episodes, chunk):
        tracemalloc.start()
        evaluate_stream(CFG, agent, humans, episodes, 0, chunk=chunk)
        p = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return p
    small, big = peak(2_000, 2_000), peak(12_000, 2_000)
    unchunked = peak(12_000, 12_000)
    assert big < 1.3 * small and unchunked > 2.5 * small, (small, big, unchunked)


@pytest.mark.parametrize("suffix", [".jsonl", ".parquet"])
def test_dataset_writer_streams_chunks_atomically(tmp_path, suffix):
    out = tmp_path / f"games{suffix}"
    games = []
    with DatasetWriter(out, games=900, n=6, source="test") as w:
        r = evaluate_stream(CFG, "sarl", "mixed", 900, 3, chunk=400, record=True,
                            on_chunk=lambda k, res: (w.write(res.dataset.games), games.extend(res.dataset.games)))
        assert not out.exists()                      # nothing at --out until every game is in
    ds = read_dataset(out)
    assert len(ds.games) == 900 and not ds.skipped
    assert len({g.game_id for g in ds.games}) == 900 and ds.games[0].game_id == "sarl-s3-000"
    assert ds.games[-1].game_id == "sarl-s3-899" and ds.games[450].extra["episode"] == 450
    assert np.mean([g.agent_score for g in ds.games]) == pytest.approx(r.summary.agent_score.mean)
    # a failure half way (or Ctrl-C) leaves the earlier file as it was and no temporary file behind
    before = out.read_bytes()
    for exc in (RuntimeError("boom"), KeyboardInterrupt()):
        with pytest.raises(type(exc)):
            with DatasetWriter(out, games=900, n=6) as w:
                w.write(games[:400])
                raise exc
        assert out.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == [out.name]
    with pytest.raises(DatasetError, match="header says 900"):
        with DatasetWriter(out, games=900, n=6) as w:
            w.write(games[:10])
    assert out.read_bytes() == before


def test_ray_local_cluster_gives_the_local_numbers(ray_local):
    from narrow_road.experiments.parallel import make_executor
    local = evaluate_many(CFG, ["sarl", "careful"], "mixed", 3000, 5, chunk=1000)
    ex = make_executor(2, "local")       # joins the session's local cluster
    try:
        remote = evaluate_many(CFG, ["sarl", "careful"], "mixed", 3000, 5, chunk=1000, executor=ex)
    finally:
        ex.close()
    assert ray_local.is_initialized()
    assert [r.stream.to_dict() for r in remote] == [r.stream.to_dict() for r in local]
    assert all(r.meta["distributed"] for r in remote)


def test_cli_evaluate_streams_out_and_its_numbers_do_not_depend_on_workers(tmp_path):
    from typer.testing import CliRunner

    from narrow_road.cli import app
    out = tmp_path / "games.jsonl"
    base = ["evaluate", "--agent", "careful", "--agent", "aggressive", "--episodes", "700", "--chunk", "300",
            "--seed", "2", "--json"]
    r = CliRunner().invoke(app, base + ["--out", str(out)])
    assert r.exit_code == 0, r.output
    one = json.loads(r.stdout)
    ds = read_dataset(out)
    assert len(ds.games) == 1400 and not ds.skipped
    r2 = CliRunner().invoke(app, base + ["--workers", "2"])
    assert r2.exit_code == 0, r2.output
    two = json.loads(r2.stdout)
    assert two["summaries"] == one["summaries"] and two["comparisons"] == one["comparisons"]
    careful = [g for g in ds.games if g.behavior == "careful"]
    assert np.mean([g.human_score for g in careful]) == pytest.approx(one["summaries"][0]["human_score"]["mean"])
    r3 = CliRunner().invoke(app, base + ["--out", str(tmp_path / "x.csv")])
    assert r3.exit_code != 0 and "jsonl" in r3.output
