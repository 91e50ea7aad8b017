"""Cost of recording: the same episodes played without and with rerun logging, in one run.

Grid: the evaluation engine's ``run_episodes`` (no recording) beside ``record_grid_episodes`` into a
file.  Scenario: ``run_episode`` bare beside ``run_episode`` with the :class:`ScenarioLogger` hook.
Prints seconds and the ratio (recorded / bare).  Usage: ``python scripts/bench_recording.py``.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

from narrow_road.grid.rules import GridConfig
from narrow_road.recording.grid import record_grid_episodes
from narrow_road.recording.scenario import ScenarioLogger, log_road, make_scenario_env
from narrow_road.recording.stream import open_recording


def timed(fn, repeat=3):
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main():
    from narrow_road.experiments.engine import run_episodes
    from narrow_road.registry import make_agent, make_humans
    from narrow_road.scenario.evaluate import run_episode

    tmp = Path(tempfile.mkdtemp())
    cfg = GridConfig()
    agent, humans = make_agent("careful", cfg), make_humans("mixed", cfg)
    K = 200
    bare = timed(lambda: run_episodes(cfg, agent, humans, K, 0, compact=False))

    def rec_grid():
        with open_recording(tmp / "g.rrd") as rec:
            record_grid_episodes(rec, cfg, agent, humans, K, 0)
    rec = timed(rec_grid)
    print(f"grid, {K} episodes careful vs mixed: engine {bare:.3f} s, recorded {rec:.3f} s, "
          f"ratio {rec / bare:.1f}x ({rec / K * 1e3:.2f} ms per recorded episode)")

    env = make_scenario_env("passing-place", "tom")
    E = 5
    bare = timed(lambda: [run_episode(env, "bay-careful", s) for s in range(E)], repeat=2)

    def rec_scen():
        with open_recording(tmp / "s.rrd") as r:
            log_road(r, env.unwrapped.scenario)
            for s in range(E):
                run_episode(env, "bay-careful", s, on_step=ScenarioLogger(r, s).on_step)
    rec = timed(rec_scen, repeat=2)
    print(f"scenario, {E} episodes bay-careful vs tom: bare {bare:.3f} s, recorded {rec:.3f} s, "
          f"ratio {rec / bare:.2f}x")


if __name__ == "__main__":
    main()
