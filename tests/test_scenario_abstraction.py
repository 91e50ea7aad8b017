"""The abstraction: hand-placed cars -> cells, the velocity state, grid logs of continuous episodes."""
import numpy as np
import pytest

from narrow_road.data.validate import check_logs
from narrow_road.grid.rules import ADVANCE, AGENT, DOWN, HUMAN, NONE, STAY, UP, parse_cell
from narrow_road.scenario.abstraction import Abstraction, cells, grid_log
from narrow_road.scenario.env import NarrowRoadEnv
from narrow_road.scenario.road import preset


def names(cfg, xs, ys):
    grid = cfg.grid_config()
    return [("ab"[c // grid.n]) + str(c % grid.n + 1) for c in cells(cfg, xs, ys)]


def test_hand_placed_cars_map_to_cells():
    cfg = preset("passing-place")          # 6 columns of 30 m, a bay at 90..120 (column 4)
    yb = cfg.bay_offset
    assert names(cfg, [165.0, 15.0, 0.0, 180.0], [0, 0, 0, 0]) == ["a6", "a1", "a1", "a6"]
    assert names(cfg, [100.0, 100.0, 119.9, 90.0], [yb, 0.5, yb, 0.0]) == ["b4", "a4", "b4", "a4"]
    # half-way across to the bay counts as pulled over; less does not
    assert names(cfg, [100.0, 100.0], [yb / 2 + 0.01, yb / 2 - 0.01]) == ["b4", "a4"]
    # a car beside a bay but in the next column is counted in the bay's column
    assert names(cfg, [121.0], [yb]) == ["b4"]
    # no bay there: the road row
    assert names(cfg, [50.0], [yb]) == ["a2"]


def test_cells_on_the_paper_grid_and_several_bays():
    sh = preset("shoulder")
    assert names(sh, [15.0, 45.0, 175.0], [sh.bay_offset] * 3) == ["b1", "b2", "b6"]
    pp = preset("passing-places")          # 10 columns, bays in columns 3, 6, 9
    assert names(pp, [70.0, 160.0, 250.0, 100.0], [pp.bay_offset] * 4) == ["b3", "b6", "b9", "a4"]


def test_previous_cells_are_one_grid_step_ago():
    cfg = preset("passing-place")          # grid step: 30 m at 10 m/s = 3 s
    ab = Abstraction(cfg, 0.5)             # 6 env steps per grid step
    assert ab.lag == 6
    grid = cfg.grid_config()
    ab.update(5, 0, 0.0)
    s = ab.state()
    assert (s.agent, s.human, s.agent_prev, s.human_prev) == (5, 0, NONE, NONE)
    for k in range(1, 7):
        ab.update(5 if k < 4 else 4, 0, 0.5 * k)
    s = ab.state()
    assert (s.agent, s.human, s.agent_prev, s.human_prev, s.t) == (4, 0, 5, 0, 1)
    obs = ab.observation(HUMAN)
    assert obs.me[0] == 0 and obs.other[0] == 4 and obs.me_prev[0] == 0 and obs.other_prev[0] == 5
    assert obs.gap()[0] == 4 and obs.legal[0].tolist() == grid.legal[HUMAN, 0].tolist()


def test_env_reports_cells_of_placed_cars():
    env = NarrowRoadEnv(config={"preset": "passing-place"})
    env.reset(seed=0)
    a, h = env.cars
    a.position[:] = [100.0, env.scenario.bay_offset]
    h.position[:] = [70.0, 0.0]
    assert env._cells() == (parse_cell(env.grid, "b4"), parse_cell(env.grid, "a3"))


def test_grid_log_splits_moves_and_stops_at_the_end_of_the_grid_game():
    grid = preset("passing-place").grid_config()
    c = lambda s: parse_cell(grid, s)  # noqa: E731
    states = [(c("a6"), c("a1")), (c("a6"), c("a1")), (c("a5"), c("a2")), (c("a4"), c("a2")),
              (c("b4"), c("a3")), (c("b4"), c("a4")), (c("a3"), c("a5")),   # b4 -> a3 needs up + left
              (c("a3"), c("a6")), (c("a2"), c("a6"))]                          # human home: game over
    ac, hc, aa, ha, outcome = grid_log(grid, states)
    assert aa.tolist() == [ADVANCE, ADVANCE, DOWN, STAY, UP, ADVANCE, STAY]
    assert ha.tolist() == [ADVANCE, STAY, ADVANCE, ADVANCE, ADVANCE, STAY, ADVANCE]
    assert outcome == "arrived"
    assert ac[0] == c("a6") and hc[-1] == c("a5")
    _, reasons = check_logs(grid, [(ac, hc, aa, ha)])
    assert reasons == [None]


def test_grid_log_of_a_head_on_swap_is_a_collision():
    grid = preset("passing-place").grid_config()
    c = lambda s: parse_cell(grid, s)  # noqa: E731
    ac, hc, aa, ha, outcome = grid_log(grid, [(c("a3"), c("a2")), (c("a2"), c("a3")), (c("a1"), c("a4"))])
    assert outcome == "collision" and len(aa) == 1
