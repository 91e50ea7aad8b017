"""Benchmark: env steps per second of NarrowRoad-v0 beside highway-env's two-way-v0 (rendering off,
one run), and the wall time of a 30-second simulated NarrowRoad episode.

    .venv/bin/python scripts/bench_scenario.py [--steps 2000]

Both envs step with a fixed action (NarrowRoad: advance - the oncoming pusher still runs its driver
model; two-way-v0: IDLE) and reset on episode end; the ratio is NarrowRoad steps/s over two-way-v0's.
A cProfile run of NarrowRoad's step prints one line of what dominates the remaining cost (own time
grouped by component); ``--profile`` adds the top functions.
"""
from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time

import gymnasium as gym
import highway_env  # noqa: F401  (registers two-way-v0)

import narrow_road  # noqa: F401  (registers NarrowRoad-v0)


def steps_per_second(env, action, steps: int) -> float:
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def episode_wall(seconds: float = 30.0, repeats: int = 5) -> float:
    """Wall time of a NarrowRoad episode of ``seconds`` simulated seconds (the ego stays put, so the
    episode runs its full length; the pusher drives up and waits)."""
    env = gym.make("narrow_road/NarrowRoad-v0", config={"scenario": {"duration": seconds}}).unwrapped
    best = float("inf")
    for r in range(repeats):
        env.reset(seed=r)
        t0 = time.perf_counter()
        done = False
        while not done:
            _, _, term, trunc, _ = env.step(1)
            done = term or trunc
        best = min(best, time.perf_counter() - t0)
        assert abs(env.time - seconds) < env.step_seconds + 1e-6, env.time
    return best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--profile", action="store_true", help="print the top of NarrowRoad's step profile")
    args = ap.parse_args()
    two = gym.make("two-way-v0").unwrapped
    two_sps = steps_per_second(two, 1, max(200, args.steps // 5))
    nr = gym.make("narrow_road/NarrowRoad-v0").unwrapped
    nr_sps = steps_per_second(nr, 0, args.steps)
    print(f"two-way-v0      : {two_sps:9.1f} env steps/s  ({two.config['simulation_frequency']} Hz sim, "
          f"{two.config['policy_frequency']} Hz policy, {len(two.road.vehicles)} vehicles, TimeToCollision obs)")
    print(f"NarrowRoad-v0   : {nr_sps:9.1f} env steps/s  ({nr.config['simulation_frequency']} Hz sim, "
          f"{nr.config['policy_frequency']} Hz policy, 2 vehicles, own kinematics + grid obs)")
    print(f"ratio (NarrowRoad / two-way): {nr_sps / two_sps:.1f}x   (target >= 3x)")
    sim_ratio = (nr_sps / nr.config["policy_frequency"]) / (two_sps / two.config["policy_frequency"])
    print(f"ratio in simulated seconds per wall second: {sim_ratio:.1f}x")
    wall = episode_wall(30.0)
    print(f"30-second NarrowRoad episode: {wall * 1000:.1f} ms wall   (target < 300 ms)")
    pr = cProfile.Profile()
    pr.enable()
    steps_per_second(nr, 0, 1000)
    pr.disable()
    stats = pstats.Stats(pr)
    print(cost_summary(stats))
    if args.profile:
        s = io.StringIO()
        pstats.Stats(pr, stream=s).sort_stats("tottime").print_stats(12)
        print(s.getvalue())


# where a function's own time goes: (label, path fragment), first match wins
COST_GROUPS = (
    ("highway-env vehicle dynamics + steering (vehicle/)", "highway_env/vehicle/"),
    ("highway-env road, lanes and collision checks (road/)", "highway_env/road/"),
    ("other highway-env", "highway_env/"),
    ("numpy scalar calls (np.clip, arcsin, ... on floats)", "numpy/"),
    ("our controller", "narrow_road/scenario/controller.py"),
    ("our oncoming drivers", "narrow_road/scenario/drivers.py"),
    ("our abstraction (cells, history)", "narrow_road/scenario/abstraction.py"),
    ("our env (frame loop, observation, info)", "narrow_road/scenario/env.py"),
    ("the toolkit (rules, policies)", "narrow_road/"),
)


def cost_summary(stats: pstats.Stats) -> str:
    """One line: the share of NarrowRoad's step time per component (cProfile's own time per function,
    grouped by file), the largest first, with the single most expensive function."""
    groups: dict[str, float] = {}
    top_fn, top_t = "", 0.0
    total = 0.0
    for (path, line, fn), (_cc, _nc, tottime, _ct, _callers) in stats.stats.items():
        total += tottime
        label = next((lab for lab, frag in COST_GROUPS if frag in path.replace("\\", "/")),
                     "builtins / C calls" if path == "~" else "other python")
        groups[label] = groups.get(label, 0.0) + tottime
        if tottime > top_t:
            top_fn, top_t = f"{path.rsplit('/', 1)[-1]}:{fn}" if path != "~" else fn, tottime
    parts = sorted(groups.items(), key=lambda kv: -kv[1])[:4]
    body = "; ".join(f"{lab} {t / total:.0%}" for lab, t in parts)
    # cumulative shares of the main stages (numpy's scalar calls land in their callers here)
    step_total = max((ct for (p, _, fn), (_, _, _, ct, _) in stats.stats.items()
                      if fn == "step" and p.endswith("scenario/env.py")), default=total)
    cum = []
    for label, path_end, name in CUM_STAGES:
        ct = sum(v[3] for (p, _, fn), v in stats.stats.items() if fn == name and p.endswith(path_end))
        cum.append(f"{label} {ct / step_total:.0%}")
    return (f"what dominates NarrowRoad's step (cProfile, 1000 steps) - own time: {body}; "
            f"top function {top_fn} {top_t / total:.0%}.  Cumulative share of env.step: {', '.join(cum)}")


CUM_STAGES = (
    ("highway-env steering_control (lateral controller, per frame)", "vehicle/controller.py", "steering_control"),
    ("highway-env Vehicle.step (kinematics)", "vehicle/kinematics.py", "step"),
    ("highway-env Road.step (kinematics + collision checks)", "road/road.py", "step"),
    ("oncoming driver decide", "scenario/drivers.py", "decide"),
    ("observation + info", "scenario/env.py", "_observe"),
)


if __name__ == "__main__":
    main()
