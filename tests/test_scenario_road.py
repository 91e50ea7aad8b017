"""Scenario road: config validation, presets, grid columns of the bays, highway-env lanes."""
import numpy as np
import pytest

from narrow_road.scenario.road import (PRESETS, ScenarioConfig, ScenarioConfigError, bay_lane, build_road,
                                       preset, road_lane)


@pytest.mark.parametrize("kw, field", [
    ({"bays": ((170.0, 30.0),)}, "bays[0]"),           # runs past the road's end
    ({"bays": ((-5.0, 30.0),)}, "bays[0]"),            # starts before the road
    ({"bays": ((60.0, -30.0),)}, "bays[0] length"),
    ({"road_length": -10.0}, "road_length"),
    ({"lane_width": 0.0}, "lane_width"),
    ({"speed_limit": float("nan")}, "speed_limit"),
    ({"n_cols": 2}, "n_cols"),
    ({"duration": -1.0}, "duration"),
])
def test_bad_config_names_the_field(kw, field):
    with pytest.raises(ScenarioConfigError, match=field.replace("[", r"\[").replace("]", r"\]")):
        ScenarioConfig(**kw)


def test_overlapping_bays_are_rejected():
    with pytest.raises(ScenarioConfigError, match="overlap"):
        ScenarioConfig(bays=((60.0, 30.0), (80.0, 30.0)))


def test_bay_too_short_for_a_column():
    with pytest.raises(ScenarioConfigError, match="shorter than half a grid column"):
        ScenarioConfig(bays=((60.0, 10.0),))


def test_unknown_preset_and_field_list_valid_ones():
    with pytest.raises(ScenarioConfigError, match="passing-place"):
        preset("motorway")
    with pytest.raises(ScenarioConfigError, match="road_length"):
        preset("shoulder", road_lenght=100.0)


def test_presets_map_to_the_grid_games():
    assert preset("passing-place").grid_config().bays == (4,)
    assert preset("shoulder").grid_config().bays is None          # the paper's grid
    assert preset("passing-places").grid_config().bays == (3, 6, 9)
    assert preset("passing-places").grid_config().n == 10
    assert set(PRESETS) == {"passing-place", "shoulder", "passing-places"}


def test_bays_sorted_and_columns_by_half_cover():
    cfg = ScenarioConfig(bays=((120.0, 40.0), (30.0, 20.0)))  # 30 m columns
    assert cfg.bays == ((30.0, 20.0), (120.0, 40.0))
    assert cfg.bay_columns(0) == [1]          # 30..50 covers 20 of column 1 (30..60)
    assert cfg.bay_columns(1) == [4]          # 120..160: all of column 4, 10 m of column 5
    assert ScenarioConfig(bays=((120.0, 45.0),)).bay_columns(0) == [4, 5]   # exactly half counts
    assert cfg.grid_config().bays == (2, 5)


def test_road_has_distinct_nodes_per_direction_on_one_strip():
    cfg = preset("passing-places")
    road, geom = build_road(cfg, np.random.default_rng(0))
    east, west = road.network.get_lane(road_lane(1)), road.network.get_lane(road_lane(0))
    assert set(road_lane(1)[:2]).isdisjoint(road_lane(0)[:2])
    # same physical strip, opposite directions
    assert np.allclose(east.start, west.end) and np.allclose(east.end, west.start)
    for k, (s, ln) in enumerate(cfg.bays):
        be, bw = road.network.get_lane(bay_lane(1, k)), road.network.get_lane(bay_lane(0, k))
        assert be.start[1] == pytest.approx(cfg.bay_offset) and bw.start[1] == pytest.approx(cfg.bay_offset)
        assert be.start[0] == pytest.approx(s) and bw.start[0] == pytest.approx(s + ln)
    assert len(geom.bay_polygons) == 3
    assert geom.on_drivable(65.0, cfg.bay_offset) and not geom.on_drivable(40.0, cfg.bay_offset)
