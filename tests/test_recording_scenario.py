"""Scenario recordings: hand-worked geometry, the static road of every preset, and (once the env
exists) continuous rollouts read back with rerun.chunk.RrdReader: entity paths, one row per step."""
from __future__ import annotations

import numpy as np
import pytest
from rerun.chunk import RrdReader

from narrow_road.recording.scenario import box_corners, dashes, log_road
from narrow_road.recording.stream import open_recording, read_recording

road = pytest.importorskip("narrow_road.scenario.road")


def test_box_corners_hand_worked():
    # a 4 x 2 car at (10, 1) heading west (pi): corners 2 m ahead/behind and 1 m to each side
    c = box_corners(10.0, 1.0, np.pi, 4.0, 2.0)
    assert c.shape == (5, 2) and np.allclose(c[0], c[-1])
    assert np.allclose(sorted(map(tuple, np.round(c[:4], 9))), [(8, 0), (8, 2), (12, 0), (12, 2)])
    # heading +90 degrees: the long side is along y
    c = box_corners(0.0, 0.0, np.pi / 2, 4.0, 2.0)
    assert np.allclose(np.ptp(c, axis=0), [2.0, 4.0])


def test_dashes_hand_worked():
    d = dashes(0.0, 10.0, 1.5, dash=3.0, gap=2.0)
    assert [tuple(s[:, 0]) for s in d] == [(0.0, 3.0), (5.0, 8.0)]
    assert all(np.all(s[:, 1] == 1.5) for s in d)
    # the last dash is cut at the end of the interval
    assert [tuple(s[:, 0]) for s in dashes(0.0, 6.0, 0.0, dash=3.0, gap=2.0)] == [(0.0, 3.0), (5.0, 6.0)]


@pytest.mark.parametrize("name", road.PRESETS)
def test_static_road_of_every_preset(tmp_path, name):
    cfg = road.preset(name)
    p = tmp_path / f"{name}.rrd"
    with open_recording(p) as rec:
        log_road(rec, cfg)
    got = read_recording(p)
    for e in ("surface", "bays", "markings"):
        assert got[f"/world/road/{e}"].static == 1
    grid = cfg.grid_config()
    for chunk in RrdReader(p).store().stream():
        rb = chunk.to_record_batch()
        if chunk.entity_path == "/world/grid":
            labels = [x[0] if isinstance(x, list) else x for x in rb.column("Boxes2D:labels").to_pylist()[0]]
            assert len(labels) == int(grid.exists.sum())  # road cells + pull-over cells where bays are
            assert sum(lb.startswith("b") for lb in labels) == int(grid.bay_mask.sum())
        if chunk.entity_path == "/world/road/bays":
            assert rb.column("Boxes2D:labels").to_pylist()[0] == [f"bay {k + 1}" for k in range(len(cfg.bays))]


# ---- continuous rollouts ---------------------------------------------------------------------

def _scenario():
    pytest.importorskip("narrow_road.scenario.env")
    return pytest.importorskip("narrow_road.scenario.evaluate")


def _record_scenario(path, agent, episodes=1, seed=0, preset="passing-place", driver="pusher", **kw):
    from narrow_road.recording.blueprint import scenario_blueprint
    from narrow_road.recording.scenario import make_scenario_env, record_scenario_episodes

    env = make_scenario_env(preset, driver)
    env.reset(seed=seed)
    with open_recording(path, blueprint=scenario_blueprint(episodes, env.scenario), description="test") as rec:
        return env, record_scenario_episodes(rec, agent, env, episodes, seed, **kw)


EPISODE_LEAVES = ("scene/vehicles/agent", "scene/vehicles/human", "scene/headings/agent", "scene/headings/human",
                  "scene/labels/agent", "scene/labels/human",
                  "scene/cells/agent", "scene/cells/human", "series/speed/agent", "series/speed/human", "series/gap/gap", "series/ttc/ttc",
                  "series/scores/agent", "series/scores/human", "log/decisions", "log/driver", "log/outcome")


@pytest.mark.parametrize("preset", ["passing-place", "shoulder"])
def test_scenario_recording_paths_and_one_row_per_step(tmp_path, preset):
    ev = _scenario()
    p = tmp_path / "s.rrd"
    env, out = _record_scenario(p, "bay-careful", episodes=2, seed=4, preset=preset)
    got = read_recording(p)
    assert {e for e in got if e.startswith("/episode/")} == {
        f"/episode/{k}/{leaf}" for k in range(2) for leaf in EPISODE_LEAVES}
    dt = env.unwrapped.step_seconds
    for o in out:
        ep = f"/episode/{o.episode}"
        steps = list(range(o.steps + 1))
        for leaf in ("scene/cells/agent", "scene/cells/human", "series/scores/agent", "series/scores/human"):
            assert got[f"{ep}/{leaf}"].times["step"] == steps, leaf
        sim = np.array(got[f"{ep}/scene/cells/agent"].times["sim_time"])
        assert np.allclose(sim[:-1], np.array(steps[:-1]) * dt)  # the last step may end early
        assert np.isclose(sim[-1], o.time) and sim[-2] < sim[-1] <= steps[-1] * dt + 1e-9
        for name in ("agent", "human"):
            speed = got[f"{ep}/series/speed/{name}"].times["step"]
            box = got[f"{ep}/scene/vehicles/{name}"].times["step"]
            assert speed == steps[:len(speed)]  # drawn from the start until it leaves the road
            # a car that arrived gets one Clear row at the step it left; otherwise one row per step
            assert box == (speed + [len(speed)] if len(speed) < len(steps) else steps)
            assert got[f"{ep}/scene/labels/{name}"].times["step"] == box     # the speed label beside the road
        both = min(got[f"{ep}/series/speed/agent"].rows(), got[f"{ep}/series/speed/human"].rows())
        assert got[f"{ep}/series/gap/gap"].rows() == got[f"{ep}/series/ttc/ttc"].rows() == both
        assert got[f"{ep}/log/outcome"].times["step"] == [o.steps]
        # the same episode as drive's: seeds seed, seed + 1, ...
        row = ev.run_episode(ev.make_env(preset, "pusher"), "bay-careful", o.seed)
        assert (row["outcome"], row["agent_score"], row["human_score"]) == (o.outcome, o.agent_score, o.human_score)
        assert got[f"{ep}/log/decisions"].rows() >= row["epochs"]


def test_scenario_decisions_and_values(tmp_path):
    _scenario()
    from _recording_policies import RandomLegal

    p = tmp_path / "v.rrd"
    _, out = _record_scenario(p, RandomLegal(), seed=1)
    got = read_recording(p, with_text=True)
    texts = got["/episode/0/log/decisions"].times["text"]
    assert texts[0].startswith("t=0.0s agent ")
    assert all("values advance=0.00 stay=1.00" in t for t in texts)  # RandomLegal's made-up values
    assert got["/episode/0/decision/values"].rows() == got["/episode/0/log/decisions"].rows()
    assert texts == sorted(texts, key=lambda t: float(t[2:t.index("s ")]))  # in time order


def test_scenario_failure_mid_episode_leaves_a_readable_file(tmp_path):
    _scenario()
    from _recording_policies import FailAt

    p = tmp_path / "crash.rrd"
    with pytest.raises(RuntimeError, match="crashed"):
        _record_scenario(p, FailAt(1))  # raises at its first decision after one grid step
    assert not p.exists()
    p = tmp_path / "crash.partial.rrd"      # a failed run's finalised file
    RrdReader(p).store()
    got = read_recording(p)
    steps = got["/episode/0/scene/cells/agent"].times["step"]
    assert len(steps) > 2 and steps == list(range(len(steps)))
    assert "/episode/0/log/outcome" not in got and got["/run/error"].static == 1


def test_scenario_same_seed_same_recording(tmp_path):
    _scenario()
    _, a = _record_scenario(tmp_path / "a.rrd", "bay-careful", seed=7, driver="tom")
    _, b = _record_scenario(tmp_path / "b.rrd", "bay-careful", seed=7, driver="tom")
    assert a == b
    ta = read_recording(tmp_path / "a.rrd", with_text=True)["/episode/0/log/decisions"].times
    tb = read_recording(tmp_path / "b.rrd", with_text=True)["/episode/0/log/decisions"].times
    assert ta == tb


def test_scenario_frames_are_logged(tmp_path):
    _scenario()
    from narrow_road.recording.scenario import make_scenario_env, record_scenario_episodes

    env = make_scenario_env("passing-place", "yielder", frames=True)
    env.reset(seed=0)
    p = tmp_path / "f.rrd"
    with open_recording(p) as rec:
        out = record_scenario_episodes(rec, "bay-careful", env, 1, 0, frames=True)
    got = read_recording(p)
    assert got["/episode/0/frame"].times["step"] == list(range(out[0].steps + 1))
    env2 = make_scenario_env("passing-place", "yielder")
    with open_recording(tmp_path / "g.rrd") as rec, pytest.raises(ValueError, match="rgb_array"):
        record_scenario_episodes(rec, "bay-careful", env2, 1, 0, frames=True)


def test_scenario_blueprint_views_point_at_the_recorded_entities(tmp_path):
    _scenario()
    from _recording_helpers import check_blueprint_points_at_data
    from _recording_policies import RandomLegal

    p = tmp_path / "bp.rrd"
    _record_scenario(p, RandomLegal(), episodes=2, seed=0)
    views = check_blueprint_points_at_data(p, set(read_recording(p)))
    assert sorted(v["class"] for v in views).count("TimeSeries") == 2 * 4  # speed, gap, ttc, scores
