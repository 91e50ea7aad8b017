"""Benchmark: env steps per second of NarrowRoad-v0 beside highway-env's two-way-v0 (rendering off,
one run), and the wall time of a 30-second simulated NarrowRoad episode.

    .venv/bin/python scripts/bench_scenario.py [--steps 2000]

Both envs step with a fixed action (NarrowRoad: advance - the oncoming pusher still runs its driver
model; two-way-v0: IDLE) and reset on episode end; the ratio is NarrowRoad steps/s over two-way-v0's.
A profile of NarrowRoad's step says what dominates the remaining cost.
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
    if args.profile:
        pr = cProfile.Profile()
        pr.enable()
        steps_per_second(nr, 0, 1000)
        pr.disable()
        s = io.StringIO()
        pstats.Stats(pr, stream=s).sort_stats("tottime").print_stats(12)
        print(s.getvalue())


if __name__ == "__main__":
    main()
