"""Grid recordings read back with rerun.chunk.RrdReader: entity paths, one row per step, hand-worked
games (texts, scores, action values), failures mid-episode, same seed -> same file contents."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from rerun.chunk import RrdReader

from narrow_road.grid.rules import ADVANCE, DOWN, STAY, GridConfig
from narrow_road.recording.blueprint import grid_blueprint
from narrow_road.recording.grid import record_grid_episodes
from narrow_road.recording.stream import RUN_ERROR, open_recording, read_recording

from _recording_policies import Always, FailAt, RandomLegal, Script


def _record(path, cfg, agent, humans, episodes=1, seed=0, **kw):
    with open_recording(path, blueprint=grid_blueprint(episodes, cfg.n), description="grid test") as rec:
        return record_grid_episodes(rec, cfg, agent, humans, episodes, seed, **kw)


def _column(path, entity, component):
    """All values of one component of one entity, in step order (read straight from the file)."""
    rows = []
    for chunk in RrdReader(path).store().stream():
        if chunk.entity_path == entity and not chunk.is_static:
            rb = chunk.to_record_batch()
            rows += list(zip(rb.column("step").to_pylist(), rb.column(component).to_pylist()))
    return [v for _, v in sorted(rows, key=lambda r: r[0])]


def test_hand_worked_pull_over(tmp_path):
    # n=3: the agent pulls over into b3 and waits; the human drives a1 -> a2 -> a3 and arrives at
    # step 2.  Human: -1 -1 +30 = 28.  Agent: two moves (-2) + credit of its remaining path from b3
    # (2 columns + 1 from the bay = -3) + 30 = 25.
    cfg = GridConfig(n=3)
    p = tmp_path / "pull.rrd"
    out = _record(p, cfg, Script([DOWN, STAY]), Always(ADVANCE))
    assert [(o.steps, o.outcome, o.agent_score, o.human_score) for o in out] == [(2, "arrived", 25.0, 28.0)]
    got = read_recording(p, with_text=True)
    assert got["/world/board/road"].static == 1 and got["/world/board/bays"].static == 1
    assert got["/episode/0/scene/agent"].times["step"] == [0, 1, 2]
    assert got["/episode/0/scene/human"].times["step"] == [0, 1, 2]
    assert got["/episode/0/log/moves"].times["text"] == [
        "step 0: agent down (a3->b3), human right (a1->a2)",
        "step 1: agent stay (b3->b3), human right (a2->a3)",
    ]
    assert got["/episode/0/log/outcome"].times["step"] == [2]
    assert "/episode/0/decision/values" not in got  # Script has no action values
    assert [v[0] for v in _column(p, "/episode/0/series/scores/agent", "Scalars:scalars")] == [0, -1, 25]
    assert [v[0] for v in _column(p, "/episode/0/series/scores/human", "Scalars:scalars")] == [0, -1, 28]
    assert _column(p, "/episode/0/scene/agent", "Points2D:positions") == [[[2, 0]], [[2, 1]], [[2, 1]]]
    assert _column(p, "/episode/0/scene/human", "Points2D:labels") == [["human a1"], ["human a2"], ["human a3"]]


def test_head_on_collision_and_board_without_bays_row(tmp_path):
    # bays only at column 2 of 4: the board has 4 road cells and one pull-over cell b2
    cfg = GridConfig(n=4, bays=(2,))
    p = tmp_path / "crash.rrd"
    out = _record(p, cfg, Always(ADVANCE), Always(ADVANCE))
    # a4->a3 / a1->a2, then a3->a2 / a2->a3: a head-on swap on the road at step 2
    assert [(o.steps, o.outcome) for o in out] == [(2, "collision")]
    assert _column(p, "/world/board/bays", "Boxes2D:centers") == []  # static: not in temporal rows
    for chunk in RrdReader(p).store().stream():
        if chunk.entity_path == "/world/board/bays":
            assert chunk.to_record_batch().column("Boxes2D:labels").to_pylist() == [["b2"]]
        if chunk.entity_path == "/world/board/road":
            assert chunk.to_record_batch().column("Boxes2D:labels").to_pylist() == [["a1", "a2", "a3", "a4"]]
    got = read_recording(p, with_text=True)
    assert "collision after 2 steps" in got["/episode/0/log/outcome"].times["text"][0]


def test_action_values_as_bars_with_illegal_actions_nan(tmp_path):
    cfg = GridConfig(n=4, bays=(4,))
    p = tmp_path / "vals.rrd"
    out = _record(p, cfg, RandomLegal(), Always(ADVANCE), seed=3)
    T = out[0].steps
    bars = _column(p, "/episode/0/decision/values", "BarChart:values")
    assert len(bars) == T
    # at the start (a4, which has a bay) the agent may advance/stay/down but not go up
    first = np.array(bars[0][0]["buffer"], dtype=float)
    assert bars[0][0]["shape"] == [4]
    assert first[:3].tolist() == [0.0, 1.0, 2.0] and np.isnan(first[3])


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n=st.integers(3, 7), bays=st.one_of(st.none(), st.sets(st.integers(1, 7), min_size=1, max_size=3)),
       episodes=st.integers(1, 4), seed=st.integers(0, 2**16))
def test_one_row_per_step_for_random_games(tmp_path, n, bays, episodes, seed):
    bays = None if bays is None else tuple(b for b in bays if b <= n) or None
    cfg = GridConfig(n=n, bays=bays, max_steps=25)
    p = tmp_path / f"r-{n}-{seed}.rrd"
    done = []
    out = _record(p, cfg, RandomLegal(), RandomLegal(), episodes=episodes, seed=seed, progress=done.append)
    assert sum(done) == episodes
    got = read_recording(p)
    assert {e for e in got if e.startswith("/episode/")} == {
        f"/episode/{k}/{leaf}" for k in range(episodes)
        for leaf in ("scene/agent", "scene/human", "series/scores/agent", "series/scores/human",
                     "log/moves", "log/outcome", "decision/values")}
    for o in out:
        ep = f"/episode/{o.episode}"
        steps = list(range(o.steps + 1))
        for leaf in ("scene/agent", "scene/human", "series/scores/agent", "series/scores/human"):
            assert got[f"{ep}/{leaf}"].times["step"] == steps
        assert got[f"{ep}/log/moves"].times["step"] == steps[:-1]
        assert got[f"{ep}/decision/values"].times["step"] == steps[:-1]
        assert got[f"{ep}/log/outcome"].times["step"] == [o.steps]
        assert o.steps <= cfg.max_steps


def test_same_seed_same_recording(tmp_path):
    cfg = GridConfig(n=5, bays=(3,))
    a = _record(tmp_path / "a.rrd", cfg, RandomLegal(), RandomLegal(), episodes=3, seed=11)
    b = _record(tmp_path / "b.rrd", cfg, RandomLegal(), RandomLegal(), episodes=3, seed=11)
    assert a == b
    ta = read_recording(tmp_path / "a.rrd", with_text=True)
    tb = read_recording(tmp_path / "b.rrd", with_text=True)
    assert ta["/episode/2/log/moves"].times == tb["/episode/2/log/moves"].times


def test_matches_the_evaluation_engine(tmp_path):
    engine = pytest.importorskip("narrow_road.experiments.engine")
    cfg = GridConfig(n=6, bays=(3, 4))
    out = _record(tmp_path / "e.rrd", cfg, RandomLegal(), RandomLegal(), episodes=6, seed=5)
    res = engine.run_episodes(cfg, RandomLegal(), RandomLegal(), 6, 5, compact=False)
    ep = res.episodes
    assert [o.agent_score for o in out] == ep.agent_score.tolist()
    assert [o.human_score for o in out] == ep.human_score.tolist()
    assert [o.steps for o in out] == ep.steps.tolist()


def test_policy_failing_mid_episode_leaves_a_readable_file(tmp_path):
    cfg = GridConfig(n=6)
    p = tmp_path / "crash.rrd"
    with pytest.raises(RuntimeError, match="crashed at step 2"):
        _record(p, cfg, FailAt(2), Always(STAY), episodes=2)
    assert not p.exists()                   # a failed run goes to crash.partial.rrd
    p = tmp_path / "crash.partial.rrd"
    RrdReader(p).store()  # footer present
    got = read_recording(p, with_text=True)
    for k in range(2):
        assert got[f"/episode/{k}/scene/agent"].times["step"] == [0, 1, 2]  # states up to the failure
        assert got[f"/episode/{k}/log/moves"].times["step"] == [0, 1]
        assert f"/episode/{k}/log/outcome" not in got
    assert got["/" + RUN_ERROR].static == 1
    assert [f.name for f in tmp_path.iterdir()] == ["crash.partial.rrd"]


def test_bad_arguments(tmp_path):
    cfg = GridConfig(n=4)
    with open_recording(tmp_path / "x.rrd") as rec:
        with pytest.raises(ValueError, match="episodes must be >= 1"):
            record_grid_episodes(rec, cfg, RandomLegal(), RandomLegal(), 0, 0)
        with pytest.raises(ValueError, match="seed must be a non-negative integer"):
            record_grid_episodes(rec, cfg, RandomLegal(), RandomLegal(), 1, -1)


def test_participant_of_a_population_is_logged(tmp_path):
    class Typed(Always):
        def participant_types(self):
            return [{"component": 0, "type": "yielder", "reach": 0.5}, {"component": 1, "type": "pusher"}]

    p = tmp_path / "who.rrd"
    out = _record(p, GridConfig(n=4), Always(ADVANCE), Typed(STAY), episodes=2)
    assert [o.participant for o in out] == ["yielder(reach=0.5)", "pusher"]
    got = read_recording(p, with_text=True)
    assert got["/episode/0/log/participant"].times["text"] == ["human participant: yielder(reach=0.5)"]
    assert got["/episode/1/log/participant"].times["step"] == [0]
    # a policy without participant metadata logs none
    _record(tmp_path / "none.rrd", GridConfig(n=4), Always(ADVANCE), Always(STAY))
    assert "/episode/0/log/participant" not in read_recording(tmp_path / "none.rrd")


def test_blueprint_views_point_at_the_recorded_entities(tmp_path):
    from _recording_helpers import check_blueprint_points_at_data

    p = tmp_path / "bp.rrd"
    _record(p, GridConfig(n=5), RandomLegal(), RandomLegal(), episodes=3, seed=2)
    views = check_blueprint_points_at_data(p, set(read_recording(p)))
    kinds = sorted(v["class"] for v in views)
    assert kinds == sorted(["2D", "TimeSeries", "BarChart", "TextLog"] * 3)  # one tab per episode


def test_recording_in_chunks_is_the_chunked_engine(tmp_path):
    """7 episodes recorded 3 at a time: episode k is episode k of the engine's chunks (chunk 3, the full
    batch stepped as the recorder does), and the file holds every episode once."""
    from narrow_road.experiments import streaming
    from narrow_road.recording import grid as rgrid
    from narrow_road.registry import make_agent, make_humans
    cfg = GridConfig()
    for k in (0, 1, 5):
        a, b = rgrid.chunk_streams(9, k), streaming.chunk_streams(9, k)
        assert all(np.array_equal(a[s].random(3), b[s].random(3)) for s in a)
    p = tmp_path / "c.rrd"
    with open_recording(p) as rec:
        got = rgrid.record_grid_episodes(rec, cfg, make_agent("careful", cfg), make_humans("mixed", cfg), 7, 9,
                                         chunk=3)
    assert [g.episode for g in got] == list(range(7))
    ref = []
    from narrow_road.experiments.engine import run_episodes
    for k, first, n in streaming.chunks(7, 3):
        e = run_episodes(cfg, make_agent("careful", cfg), make_humans("mixed", cfg), n, 9, record=False,
                         compact=False, streams=streaming.chunk_streams(9, k)).episodes
        ref += list(zip(e.steps.tolist(), e.agent_score.tolist(), e.human_score.tolist()))
    assert [(g.steps, g.agent_score, g.human_score) for g in got] == ref
    rows = read_recording(p)
    assert all(rows[f"/episode/{k}/scene/agent"].rows() == got[k].steps + 1 for k in range(7))
