"""Cost of recording: the same episodes played without and with rerun logging, in one run.

Grid: the evaluation engine's ``run_episodes`` (no recording) beside ``record_grid_episodes`` into a
file.  Scenario: ``run_episode`` bare beside ``run_episode`` with the :class:`ScenarioLogger` hook.
Prints seconds and the ratio (recorded / bare).  Memory: ``--episodes`` (default 5,000) grid episodes
recorded into one file in a fresh process, written as they go (chunks of 500 episodes, the recorder's
default) beside all at once (one chunk, as before), peak RSS of each.
Usage: ``python scripts/bench_recording.py [--episodes N] [--memory-only] [--json [PATH]] [--quick]``
(rows ``recording.*``, see scripts/benchjson.py; ``--quick``: 1,000 episodes in the memory rows).
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

from narrow_road.grid.rules import GridConfig
from narrow_road.recording.grid import record_grid_episodes
from narrow_road.recording.scenario import ScenarioLogger, log_road, make_scenario_env
from narrow_road.recording.stream import open_recording

import benchjson


def timed(fn, repeat=3):
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _child(episodes: int, chunk: int) -> None:
    import resource
    from narrow_road.registry import make_agent, make_humans
    cfg = GridConfig()
    tmp = Path(tempfile.mkdtemp())
    t0 = time.perf_counter()
    with open_recording(tmp / "m.rrd") as rec:
        record_grid_episodes(rec, cfg, make_agent("careful", cfg), make_humans("mixed", cfg), episodes, 0, chunk=chunk)
    dt = time.perf_counter() - t0
    print(f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.1f} {dt:.2f} "
          f"{(tmp / 'm.rrd').stat().st_size / 2**20:.1f}")


def memory_rows(episodes: int) -> None:
    import subprocess
    import sys
    res = {}
    for label, chunk in (("written as they go (chunks of 500)", 500), ("all at once (one chunk)", episodes)):
        out = subprocess.run([sys.executable, __file__, "--child", str(episodes), str(chunk)], check=True,
                             capture_output=True, text=True).stdout.split()
        res[label] = tuple(float(x) for x in out)
    (a, b) = res.values()
    for label, (rss, dt, mb) in res.items():
        print(f"grid recording, {episodes} episodes careful vs mixed, {label}: peak RSS {rss:,.0f} MB, "
              f"{dt:.1f} s, file {mb:.1f} MB")
    print(f"  memory: {b[0] / a[0]:.1f}x less written as they go")
    benchjson.row("recording.grid.rss", f"record {episodes:,} grid episodes into one file as they go, peak RSS",
                  a[0], "MB", peer=b[0], peer_name="all at once (one chunk)", better="lower", seconds=a[1])


def main():
    import argparse
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=5000)
    ap.add_argument("--memory-only", action="store_true")
    ap.add_argument("--child", nargs=2, type=int, help=argparse.SUPPRESS)
    benchjson.add_arguments(ap)
    args = ap.parse_args()
    if args.quick:
        args.episodes = min(args.episodes, 1000)
    if args.child:
        return _child(*args.child)
    if args.memory_only:
        return memory_rows(args.episodes)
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
    benchjson.row("recording.grid", f"{K} grid episodes careful vs mixed, recorded to a file", rec, "s",
                  peer=bare, peer_name="the engine, not recorded", better="lower")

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
    benchjson.row("recording.scenario", f"{E} scenario episodes bay-careful vs tom, recorded", rec, "s",
                  peer=bare, peer_name="the same episodes, not recorded", better="lower")
    memory_rows(args.episodes)


if __name__ == "__main__":
    benchjson.run(main)
