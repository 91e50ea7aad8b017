"""Headless evaluation of the continuous scenario: determinism, workers, summaries, dataset records."""
import numpy as np
import pytest

from narrow_road.data.io import read_dataset, write_dataset
from narrow_road.data.records import Dataset
from narrow_road.data.validate import check_logs
from narrow_road.grid.rules import GridConfig
from scipy import stats as st

from narrow_road.scenario.evaluate import drive, episode_record, make_env, run_episode, summarise


def test_same_seed_same_drive_and_summary():
    a = drive("careful", "mixed", "passing-place", episodes=4, seed=5)
    b = drive("careful", "mixed", "passing-place", episodes=4, seed=5)
    assert a == b
    assert summarise(a) == summarise(b)
    assert [r["seed"] for r in a] == [5, 6, 7, 8]
    c = drive("careful", "mixed", "passing-place", episodes=4, seed=6)
    assert c[:3] == a[1:]                           # seeds, not positions in the run, fix an episode
    assert [r["driver"] for r in c] != [r["driver"] for r in a]


def test_workers_give_the_same_rows_as_one_process():
    one = drive("bay-careful", "tom", "shoulder", episodes=6, seed=3, workers=1)
    seen = []
    two = drive("bay-careful", "tom", "shoulder", episodes=6, seed=3, workers=2, progress=seen.append)
    assert two == one
    assert sum(seen) == 6


def test_summary_rates_and_intervals_by_hand():
    def row(outcome, first, t=None, gap=None, a=0.0, h=0.0):
        return {"outcome": outcome, "first": first, "time_to_pass": t, "min_gap": gap,
                "agent_score": a, "human_score": h}
    rows = [row("passed", "human", 20.0, 1.0, 1.0, 10.0), row("passed", "agent", 22.0, 2.0, 2.0, 10.0),
            row("collision", "", None, 0.0, 3.0, 10.0), row("deadlock", "", None, 5.0, 4.0, 10.0)]
    s = summarise(rows)
    assert s["episodes"] == 4
    assert s["success"]["rate"] == 0.5 and s["success"]["count"] == 2
    # Wilson 95% interval of 2 / 4
    assert s["success"]["lo"] == pytest.approx(0.1500, abs=1e-4)
    assert s["success"]["hi"] == pytest.approx(0.8500, abs=1e-4)
    assert s["collision"]["rate"] == 0.25 and s["deadlock"]["rate"] == 0.25 and s["timeout"]["count"] == 0
    assert s["timeout"]["lo"] == 0.0 and 0 < s["timeout"]["hi"] < 0.5
    assert s["agent_first"]["count"] == 1
    # mean +- t_{n-1} s / sqrt(n) (Student-t, narrow_road.stats); episodes without a time to pass are
    # left out (20 and 22: sd = sqrt(2), so the half-width is t_1 * sqrt(2) / sqrt(2) = 12.706)
    t1 = st.t.ppf(0.975, 1)
    assert t1 == pytest.approx(12.7062, abs=1e-4)
    assert s["time_to_pass"] == pytest.approx({"mean": 21.0, "lo": 21.0 - t1, "hi": 21.0 + t1, "n": 2})
    sd = np.std([1, 2, 3, 4], ddof=1)
    assert s["agent_score"]["mean"] == 2.5
    assert s["agent_score"]["hi"] - 2.5 == pytest.approx(st.t.ppf(0.975, 3) * sd / 2)
    assert s["human_score"]["lo"] == s["human_score"]["hi"] == 10.0


def test_summary_of_nothing_and_of_one_is_strict_json():
    import json
    empty = summarise([])
    assert empty["episodes"] == 0 and empty["success"] == {"rate": None, "lo": None, "hi": None, "count": 0}
    assert empty["agent_score"] == {"mean": None, "lo": None, "hi": None, "n": 0}
    one = summarise([{"outcome": "passed", "first": "human", "time_to_pass": 20.0, "min_gap": 1.0,
                      "agent_score": 5.0, "human_score": 7.0}])
    assert one["agent_score"] == {"mean": 5.0, "lo": None, "hi": None, "n": 1}    # one value: no spread
    assert one["success"]["rate"] == 1.0 and one["success"]["hi"] == 1.0
    json.dumps([empty, one], allow_nan=False)


def test_episode_records_are_valid_grid_logs_and_round_trip(tmp_path):
    env = make_env("passing-place", "pusher", scenario={"envelope": False})   # "push" can crash
    rows = [run_episode(env, "careful", s) for s in (0, 1)] + [run_episode(env, "push", 2)]
    recs = [episode_record(r, "careful" if r["seed"] < 2 else "push", "pusher") for r in rows]
    grid = GridConfig(n=6, bays=(4,))
    _, reasons = check_logs(grid, [(g.agent_cells, g.human_cells, g.agent_actions, g.human_actions) for g in recs])
    assert reasons == [None, None, None]
    assert [g.outcome for g in recs] == ["arrived", "arrived", "collision"]
    assert recs[2].agent_score == pytest.approx(rows[2]["agent_score"]) and recs[2].agent_score < -100
    for suffix in (".jsonl", ".parquet"):
        path = write_dataset(Dataset(recs, source="test"), tmp_path / f"drive{suffix}")
        back = read_dataset(path)
        assert back.skipped == [] and [g.game_id for g in back] == ["drive-passing-place-0", "drive-passing-place-1",
                                                                     "drive-passing-place-2"]
        for g, r in zip(back, recs):
            assert g.agent_actions.tolist() == r.agent_actions.tolist()
            assert g.human_cells.tolist() == r.human_cells.tolist()
            assert g.bays == (4,) and g.behavior == r.behavior
            assert g.extra["continuous"] is True and g.extra["driver_spec"] == "pusher"
            assert g.extra["outcome"] == rows[recs.index(r)]["outcome"]


def test_trace_samples_once_per_grid_step():
    env = make_env("passing-place", "yielder")
    row = run_episode(env, "careful", 4)
    times = [t[0] for t in row["trace"]]
    assert times[0] == 0.0
    assert np.allclose(np.diff(times), env.scenario.grid_step)        # 3 s: one column at 10 m/s
    assert all(len(t) == 5 for t in row["trace"])
    assert row["states"][0] == (5, 0)                                  # a6 and a1 after reset


def test_ray_local_cluster_gives_the_same_rows_as_one_process(ray_local):
    """`drive` fanned out over a local Ray cluster (the evaluation's executor) returns the rows of one
    process, in seed order."""
    from narrow_road.experiments.parallel import make_executor

    one = drive("careful", "pusher", "passing-place", episodes=6, seed=3)
    ex = make_executor(2, "local")      # joins the session's local cluster
    try:
        fanned = drive("careful", "pusher", "passing-place", episodes=6, seed=3, workers=2, executor=ex)
    finally:
        ex.close()
    assert [r["seed"] for r in fanned] == list(range(3, 9))
    assert fanned == one


def test_an_executor_error_is_raised_not_lost():
    class Failing:
        workers = 2

        def map(self, fn, items):
            yield 0, None, RuntimeError("node lost")

    with pytest.raises(RuntimeError, match="node lost"):
        drive("careful", "pusher", "passing-place", episodes=4, seed=0, executor=Failing())
