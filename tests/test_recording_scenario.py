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
