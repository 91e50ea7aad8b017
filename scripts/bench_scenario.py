"""Benchmark: env steps per second of NarrowRoad-v0 beside highway-env's two-way-v0 (rendering off,
one run), and the wall time of a 30-second simulated NarrowRoad episode.

    .venv/bin/python scripts/bench_scenario.py [--steps 2000] [--batched-seconds 3] [--ppo-steps 50000]
        [--drive-episodes 10000] [--no-ppo]

Rows of the batched road (``narrow_road.scenario.batched``), in the same run: env steps per second of the
native vector env (``make_vec(..., vectorization_mode="vector_entry_point")``) at 1, 64 and 4,096 envs beside
the single highway-env env, and the same as vehicle-frames per second (cars on the road x simulation frames
per env step) beside two-way-v0's; ``drive`` episodes per second (batched vs one highway-env episode after
another, same rows).

Batched old vs new (``--batched-baseline REF``, default 81ff2ed, main before the stop-10 session's work on the
batched scene; ``--no-baseline`` skips it, ``--baseline-only`` runs only it): env steps per second of the
native vector env (engine "batched", ego advancing, next-step autoreset) at 64 and 4,096 envs for the oncoming
``pusher`` and the default ``grid:study``, this checkout beside the package at REF (exported with ``git
archive``), each in a fresh interpreter, the two sides alternating; per CPU-second of the child (the figure
that does not depend on how many others share the cores) and per wall-second, best of ``--baseline-runs``
runs, with the load average; the ratio is ours over the baseline's.  Measured 2026-12-17 03:05-03:09 UTC
at load 1.6-2.6 (two invocations of 2 runs each, 999caf9 vs 81ff2ed), env steps per CPU-s, range of the
runs: x4,096 pusher 115k-199k (old 86k-122k; best per wall-s 170k/195k), grid:study 143k-196k (old
83k-118k; wall 135k/194k); x64 pusher 7.7k-8.9k (old 5.2k-7.1k), grid:study 10.2k-14.5k (old 6.5k-9.6k).
main's default study humans changed between the two trees (5b1d8a1: the trait model), so the grid:study
sides play slightly different humans; the pusher sides are the same episodes.

Rows of the scalar fast path (``narrow_road.scenario.fast``, ``--no-fast`` skips them): env steps per second
of :class:`FastRoadEnv` beside the highway-env single env, the two stepped in alternating blocks of one run
(``--steps`` x 5 and ``--steps`` steps), per wall-second and per CPU-second of the process (the row's
``per_cpu_second`` / ``peer_per_cpu_second``); of ``make_vec(..., num_envs=1)`` (its default engine for few
envs) beside the single env; decisions per second of the pilot-epoch env (``NarrowRoadDecision-v0``) on the
fast path beside its highway-env engine and the batched vector env at 64 envs.  Measured 2026-12-17
05:44 UTC (main at 495ace9, two runs, load 5.6-5.8): the fast path 6.6-7.2k steps per wall-second (target
20k), 14.8-16.6k per CPU-second, 14-17x the single env (0.9-1.2k per CPU-second); the fast path at the
session's start was 1.21-1.27x slower per CPU-second in the same process (see ``scenario/fast.py``).

PPO (``--ppo-steps`` steps, ``train.HYPERPARAMS``, ``torch.set_num_threads(1)``, ``--ppo-envs`` envs, default 4
as ``train`` uses; ``--ppo-only`` runs only these rows, ``--ppo-runs N`` repeats them and prints the spread):
the pilot-epoch env as ``train --env NarrowRoad-v0`` builds it (:func:`rl.vec.sb3_vec_env`: the fast path
up to ``decision_fast_max_envs(driver)`` envs) with SB3 PPO and with MaskablePPO (what ``ppo-narrowroad`` was trained with),
beside CartPole-v1's PPO with the same settings, INTERLEAVED in one process (since stop 15: each model learns
one rollout, ``n_steps`` x envs steps, in turn - CartPole, PPO, MaskablePPO, then the replays - the order flipped
every turn, each with its own global random state, so a change of the machine's speed during the run lands on
every side alike and each model still learns exactly what one ``learn()`` of it alone would,
``tests/test_bench_ppo_turns.py``; before, they ran one after the other); wall and CPU seconds summed over a side's turns
(CPU: what does not depend on how many others share the cores), and the env's share of the CPU, timed around
``step_wait`` (vector env, SB3 adapter, VecMonitor).  Where the rest goes: the same two algorithms on a
replay of recorded decision-env steps (``no env (replay)``: the same spaces, masks and episode ends, no env
at all) give PPO's own part - ``--no-replay`` skips them.  Both sides train with :func:`rl.onehot.train_policy`
(``MlpPolicy``'s network and numbers; on the cells a one-hot by one scatter and MaskablePPO's masked
categorical built once; CartPole's Box gets plain ``MlpPolicy``).  Runs after that and the fast path's own
SB3 adapter (``rl.vec.SB3DecisionLoop``) on 2026-12-17, main at 1f4e0ea, on a crowded machine (CPU seconds
are the fairer figure): 10,000 steps x 2 at 05:15-05:24 UTC, load 10-21: PPO 2.04-2.20x CartPole's CPU
(wall 1.64-2.09x), MaskablePPO 2.10-2.18x (wall 1.71-2.69x), the env 48-49% / 46% of the CPU, PPO's own part
1.05-1.12x / 1.14-1.18x CartPole's whole CPU, on the replay 0.98-1.00x / 1.07-1.16x; 50,000 steps once at
05:27-05:38, load 6.4-8.9: PPO 2.16x CPU (wall 2.13x), MaskablePPO 2.37x (wall 1.92x), env 50% / 47%, PPO's
own part 1.09x / 1.26x; 10,000 steps x 2 at 05:47-05:50, main at 38d58cf, load 2.9-3.2 (quieter: CartPole's CPU
shrinks more than ours, so the ratios grow): PPO 2.28-2.37x CPU (wall 2.24-2.56x), MaskablePPO 2.40-2.47x
(wall 2.39-2.48x), env 48-49% / 45-46%, PPO's own part 1.16-1.23x / 1.30-1.35x (the lead's quiet 10k runs
before this work: wall 2.42-2.90x / 2.87-3.13x).  Before (two 50k runs at 02:36-03:01, main at 40c6ad6, load 4.3-6.9): PPO 2.24-2.71x,
MaskablePPO 2.49-3.52x, on the replay 0.97-1.29x / 1.16-1.47x.  Within 2x now needs the env's CPU (about
CartPole's whole run) cut by 25-33% for PPO and 36-42% for MaskablePPO in the load-3 runs (5-20% / 12-35% in the loaded ones), or
PPO's own part cut with it (on the real env it took 0.05-0.14x CartPole more than on the replay in the loaded runs).
Later that day (helper frames: the decision env's held steps without per-step info, fused frames for a car in
its bay or alone, steering and collision shortcuts; helper driver's faster drivers), 10,000 steps x 2 at
08:29-08:31 UTC, main at 56357b0, load 1.1-1.5: PPO 2.03-2.10x CartPole's CPU (wall 2.03-2.10x),
MaskablePPO 2.04-2.38x (wall 2.02-2.38x), the env 41-43% of the CPU (0.87-0.88x CartPole's whole CPU),
PPO's own part 1.16-1.21x / 1.21-1.41x, on the replay 0.81-1.03x / 1.01-1.07x; two runs at 08:25 (load
2.3-2.6, no replay): PPO 1.95x and 2.65x CPU, MaskablePPO 1.90x and 3.06x (the second run's PPO-own part
1.5-1.8x: the cores slowed during it).  On main d974daf, 10,000 steps x 2 at 08:34-08:36, load 1.3-1.9: PPO
1.77-1.89x CartPole's CPU (wall 1.77-1.89x: within 2x), MaskablePPO 1.95-2.11x (wall 1.95-2.10x), the env
39-43% of the CPU (0.76-0.82x CartPole's whole CPU), PPO's own part 1.00-1.08x / 1.16-1.29x, on the replay
0.78-0.85x / 0.82-0.97x.  The fast rows right after (two runs, load 1.9): the fast path 29.0-31.4k steps per
wall-second (target 20k), 17.1-17.7x the highway-env env (1.7-1.8k per CPU-second); the decision env 2.3-2.6k
decisions/s, 7.4-8.7x its highway-env engine.

After helper frames3's work (lateral moves, held returns and a car whose speed no envelope caps fused into the
two-car frame loop; the step's own overhead; main at 9b19635, 2026-12-17 10:50-11:00 UTC, load 2.2-3.4,
the other helpers running): PPO 10,000 steps x 2: 1.01x / 1.97x CartPole's wall (CPU 1.35x / 1.93x),
MaskablePPO 1.70x / 1.94x (CPU 1.73x / 1.88x), the env 37-38% / 35% of the CPU (0.52-0.71x CartPole's whole
CPU), PPO's own part 0.84-1.22x / 1.12-1.22x; 50,000 steps once (load 2.8-3.4): PPO 1.61x wall (1.77x CPU),
MaskablePPO 1.92x (1.96x), the env 40% / 36% of the CPU (24.0 s, 0.71x CartPole's 33.8 s CPU).  ``--against``
the session's start (634b9ac, which also lacks helper driver3's faster drivers), 10,000 steps x 2 at load 2.3-3.3:
PPO's whole CPU 0.79-0.94x, the env's CPU 0.73-0.82x; MaskablePPO 0.81-0.87x and 0.74-0.78x.  The fast rows
(two runs, load 2.2-2.8): the fast path 21.9-25.9k steps per wall-second, 17.7-18.2x the highway-env env; the
decision env 2.2-2.9k decisions/s; ``--against`` 634b9ac in fresh children (3 turns each, noisy): one env
0.87-1.31x and 0.98-1.10x per CPU-second, the decision env x4 1.27-1.33x and 0.90-1.31x.  In one process
(each tree's kinematics, controller, fast, narrow_env, narrow_vector and vec loaded side by side, the drivers
shared, 40 alternating blocks) against 043c669 (main just before frames3's commits): the decision env 1.16x
per CPU-second (median block 1.16x, load 2.6), one env 1.08-1.11x (load 2.4).

Stop 15 (helper ppo5), the PPO rows interleaved (see above), 50,000 steps, 4 envs, ``--no-replay``, 3 runs each:
at e1e64ee (15:11-15:23 UTC, load 2.3-3.1) PPO 1.58-1.79x CartPole's wall (CPU 1.70-1.79x), MaskablePPO 1.65-2.02x
(CPU 1.87-1.98x); at b4264aa (the numpy one-hot; 15:38-15:54, load 2.0-7.0, the other helpers busy) PPO
1.74-1.87x wall (CPU 1.76-1.77x), MaskablePPO 1.87-2.20x wall (CPU 1.90-1.98x).  CartPole 29.9-37.4 s CPU; our
env 39% / 37% of our CPU (about 0.69x CartPole's whole run), PPO's own part 1.03-1.08x / 1.18-1.24x CartPole's
whole run (CartPole's own part 0.88x).  In turns the CPU ratios spread 0.01-0.11 over 3 runs (wall 0.13-0.37,
the load moving); stop 14's five runs one after the other spread 0.46 (PPO) and 0.88 (MaskablePPO) in wall.  Where our side's time goes (cProfile per model, the models in turns in
one process, 10k steps): beyond CartPole's run it is the env (``_road_frames`` and the rest of
``manoeuvre_step``'s chain, pure Python: what frames4 / driver4 found near its limit); PPO's own extra is the
one-hot (halved by the numpy one-hot: 69 -> 29 us per rollout forward), the wider first layer and the
4-way categorical (the spaces themselves), and ~3% of steps that end in a truncation (SB3's extra value
forward, its semantics).  ``--against`` e1e64ee's parent (a2c58c0's one-hot), 10,000 steps x 2, fresh children,
load 3.2-7.3: PPO's CPU 0.93-0.98x, MaskablePPO's 0.89-0.93x - but the unchanged env's CPU read 0.89-0.99x in
the same children, so the one-hot's gain (~1-2% expected from its timing) is within the children's noise.

Both envs step with a fixed action (NarrowRoad: advance - the oncoming pusher still runs its driver
model; two-way-v0: IDLE) and reset on episode end; the ratio is NarrowRoad steps/s over two-way-v0's.
A cProfile run of NarrowRoad's step prints one line of what dominates the remaining cost (own time
grouped by component); ``--profile`` adds the top functions.

``--json [PATH]`` writes the rows (ids ``scenario.*``, see ``scripts/benchjson.py``); ``--quick`` runs PPO
for 10,000 steps, ``drive`` for 1,000 episodes, the batched rows for 1 s each and the old-vs-new rows once.
Per step and per vehicle-frame: the rows ``scenario.*.steps`` compare env steps/s with two-way-v0's, the rows
``scenario.*.vehicle-frames`` the same runs counted as vehicle-frames (cars x simulation frames per step:
NarrowRoad-v0 2 x 5, two-way-v0 its vehicles x 15).
"""
from __future__ import annotations

import argparse
import cProfile
import contextlib
import io
import json
import os
import pstats
import resource
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import highway_env  # noqa: F401  (registers two-way-v0)

import narrow_road  # noqa: F401  (registers NarrowRoad-v0)
import benchjson


def steps_per_second(env, action, steps: int) -> float:
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def interleaved_rates(envs: dict, action, steps: dict, blocks: int = 6) -> dict:
    """Env steps per wall-second and per CPU-second of this process for each env of ``envs`` (name -> env),
    stepped in alternating blocks in one run (``steps[name]`` steps each over ``blocks`` blocks, the order
    reversed every other block, reset on episode end), so a change of load falls on all of them alike;
    {name: (wall rate, CPU rate)}."""
    for e in envs.values():
        e.reset(seed=0)
    wall = dict.fromkeys(envs, 0.0)
    cpu = dict.fromkeys(envs, 0.0)
    names = list(envs)
    for b in range(blocks):
        for name in (names if b % 2 == 0 else names[::-1]):
            env, n = envs[name], steps[name] // blocks
            w0, c0 = time.perf_counter(), time.process_time()
            for _ in range(n):
                _, _, term, trunc, _ = env.step(action)
                if term or trunc:
                    env.reset()
            wall[name] += time.perf_counter() - w0
            cpu[name] += time.process_time() - c0
    return {k: (steps[k] // blocks * blocks / wall[k], steps[k] // blocks * blocks / max(cpu[k], 1e-9)) for k in envs}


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
    ap.add_argument("--batched-seconds", type=float, default=3.0, help="seconds per batched env-steps row")
    ap.add_argument("--ppo-steps", type=int, default=50000)
    ap.add_argument("--no-ppo", action="store_true")
    ap.add_argument("--drive-episodes", type=int, default=10000)
    ap.add_argument("--no-batched", action="store_true", help="only the single-env rows")
    ap.add_argument("--no-fast", action="store_true", help="skip the fast-path rows")
    ap.add_argument("--fast-only", action="store_true", help="only the fast-path and PPO rows")
    ap.add_argument("--ppo-envs", type=int, default=4)
    ap.add_argument("--ppo-runs", type=int, default=1, help="repeat the PPO rows (the spread is printed)")
    ap.add_argument("--ppo-only", action="store_true", help="only the PPO rows")
    ap.add_argument("--no-replay", action="store_true", help="skip the PPO rows on the replayed env (no env)")
    ap.add_argument("--against", metavar="CHECKOUT", default=None,
                    help="with --ppo-only / --fast-only: also run the pilot-epoch PPO rows and the fast-path rates on "
                         "the package at CHECKOUT (a checkout or worktree folder), both sides in fresh child processes "
                         "taking turns, and print ours / theirs")
    ap.add_argument("--against-runs", type=int, default=3, help="turns per side of the --against fast-path rates")
    ap.add_argument("--ppo-child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--drive-only", action="store_true", help="only the drive / fidelity old-vs-new rows")
    ap.add_argument("--drive-baseline", default=DRIVE_BASELINE, help="the tree drive / fidelity are compared with")
    ap.add_argument("--drive-runs", type=int, default=2, help="runs per side of the drive old-vs-new rows")
    ap.add_argument("--drive-vs-old-episodes", type=int, default=10_000,
                    help="episodes per pair of the drive old-vs-new rows (not shortened by --quick)")
    ap.add_argument("--no-drive-baseline", action="store_true", help="skip the drive old-vs-new rows")
    ap.add_argument("--batched-baseline", default=BATCHED_BASELINE,
                    help="git REF of the batched scene to compare with (default: before the car-major frame loop)")
    ap.add_argument("--baseline-runs", type=int, default=2, help="runs per side of the old-vs-new rows (best kept)")
    ap.add_argument("--no-baseline", action="store_true", help="skip the batched old-vs-new rows")
    ap.add_argument("--baseline-only", action="store_true", help="only the batched old-vs-new rows")
    benchjson.add_arguments(ap)
    args = ap.parse_args()
    if args.quick:
        args.ppo_steps, args.drive_episodes = min(args.ppo_steps, 10_000), min(args.drive_episodes, 1000)
        args.batched_seconds, args.baseline_runs = min(args.batched_seconds, 1.0), 1
        args.drive_runs = 1
    if args.baseline_only:
        batched_vs_baseline(args)
        return
    if args.drive_only:
        drive_vs_baseline(args)
        return
    if args.ppo_child:                  # (--against's child: the pilot-epoch rows on the package on PYTHONPATH)
        print(json.dumps({"file": narrow_road.__file__,
                          "walls": ppo_walls(args.ppo_steps, args.ppo_envs, replay=False, cartpole=False)}))
        return
    if args.ppo_only:
        ppo_rows(args)
        return
    if args.fast_only:
        nr = gym.make("narrow_road/NarrowRoad-v0").unwrapped
        fast_rows(steps_per_second(nr, 0, args.steps), args)
        return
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
    benchjson.row("scenario.single.steps", "NarrowRoad-v0, one highway-env env, default driver", nr_sps, "env steps/s",
                  peer=two_sps, peer_name="two-way-v0")
    if not args.no_batched:
        batched_rows(nr_sps, two_sps, two, args)
        if not args.no_baseline:
            batched_vs_baseline(args)
        if not args.no_drive_baseline:
            drive_vs_baseline(args)
    if not args.no_fast:
        fast_rows(nr_sps, args)
    wall = episode_wall(30.0)
    print(f"30-second NarrowRoad episode: {wall * 1000:.1f} ms wall   (target < 300 ms)")
    benchjson.row("scenario.episode-30s", "a 30-simulated-second NarrowRoad-v0 episode, wall", wall * 1000, "ms",
                  better="lower", target="< 300")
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


def batched_rate(num_envs: int, seconds: float, engine: str = "batched") -> float:
    """Env steps per second of the native vector env (advance for every env, autoreset on the next step)."""
    venv = gym.make_vec("narrow_road/NarrowRoad-v0", num_envs=num_envs, vectorization_mode="vector_entry_point",
                        engine=engine)
    venv.reset(seed=0)
    a = np.zeros(num_envs, np.int64)
    venv.step(a)
    calls, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        venv.step(a)
        calls += 1
    return calls * num_envs / (time.perf_counter() - t0)


ROOT = Path(__file__).resolve().parents[1]
# main at the start of the stop-10 session, before the batched scene's heading cos/sin cache, the command's
# road-mode path, the memoised available manoeuvres, the flat-index rings and the humans' uniforms drawn
# ahead (the earlier baseline, before its car-major frame loop, was 1f50ebe)
BATCHED_BASELINE = "81ff2ed"
BATCHED_ROWS = ((64, "pusher"), (64, "grid:study"), (4096, "pusher"), (4096, "grid:study"))
_RATE_CHILD = """
import json, os, sys, time
import numpy as np, gymnasium as gym
import narrow_road
n, driver, seconds = int(sys.argv[1]), sys.argv[2], float(sys.argv[3])
venv = gym.make_vec("narrow_road/NarrowRoad-v0", num_envs=n, vectorization_mode="vector_entry_point",
                    engine="batched", config={"driver": driver})
venv.reset(seed=0)
a = np.zeros(n, np.int64)
venv.step(a)
calls, c0, w0 = 0, time.process_time(), time.perf_counter()
while time.perf_counter() - w0 < seconds:
    venv.step(a)
    calls += 1
cpu, wall = time.process_time() - c0, time.perf_counter() - w0
print(json.dumps({"cpu": calls * n / cpu, "wall": calls * n / wall, "load": os.getloadavg()[0],
                  "file": narrow_road.__file__}))
"""


def _export_tree(ref: str, into: Path) -> str:
    """The package (and policies/) at git ``ref`` exported into ``into``; returns the short commit id."""
    def git(*a):
        return subprocess.run(["git", "-C", str(ROOT), *a], check=True, capture_output=True)
    sha = git("rev-parse", "--short", ref).stdout.decode().strip()
    paths = [p for p in ("narrow_road", "policies")
             if git("ls-tree", "--name-only", ref, p).stdout.strip()]
    tar = into / "tree.tar"
    tar.write_bytes(git("archive", "--format=tar", ref, *paths).stdout)
    with tarfile.open(tar) as t:
        t.extractall(into, filter="data")
    return sha


@contextlib.contextmanager
def _baseline_tree(ref: str, what: str):
    """``(folder, short commit id)`` of the package at git ``ref`` exported into a temporary folder (removed
    after), or None when it cannot be exported (said in one line naming ``what``)."""
    with tempfile.TemporaryDirectory() as tmp:
        try:
            sha = _export_tree(ref, Path(tmp))
        except (OSError, subprocess.CalledProcessError) as e:
            print(f"{what}: no baseline tree ({e})")
            yield None
            return
        yield Path(tmp), sha


def _child_rate(tree: Path, n: int, driver: str, seconds: float) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    # cwd = the tree measured (``python -c`` puts the working folder first on sys.path)
    r = subprocess.run([sys.executable, "-c", _RATE_CHILD, str(n), driver, str(seconds)], env=env, cwd=tree,
                       capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(f"batched rate in {tree} failed: {r.stderr[-600:]}")
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert Path(out["file"]).resolve().is_relative_to(tree.resolve()), (out["file"], tree)
    return out


def batched_vs_baseline(args) -> None:
    """The batched vector env of this checkout beside the one at ``--batched-baseline`` (module doc)."""
    seconds = max(1.0, args.batched_seconds)
    with _baseline_tree(args.batched_baseline, "batched old vs new") as got:
        if got is None:
            return
        base, sha = got
        best: dict = {}
        runs: dict = {}
        loads = []
        for _ in range(max(1, args.baseline_runs)):
            for n, driver in BATCHED_ROWS:
                for side, tree in (("new", ROOT), ("old", base)):
                    r = _child_rate(tree, n, driver, seconds)
                    loads.append(r["load"])
                    runs.setdefault((n, driver, side), []).append(r["cpu"])
                    b = best.setdefault((n, driver, side), {"cpu": 0.0, "wall": 0.0})
                    b["cpu"], b["wall"] = max(b["cpu"], r["cpu"]), max(b["wall"], r["wall"])
    print(f"batched NarrowRoad-v0, this checkout vs {args.batched_baseline} ({sha}), env steps/s, best of "
          f"{args.baseline_runs} alternating runs, load {min(loads):.1f}-{max(loads):.1f} on {os.cpu_count()} cores:")
    for n, driver in BATCHED_ROWS:
        new, old = best[(n, driver, "new")], best[(n, driver, "old")]
        print(f"  x{n:<5d} {driver:11s}: new {new['cpu']:8.0f}/CPU-s {new['wall']:8.0f}/wall-s   "
              f"old {old['cpu']:8.0f}/CPU-s {old['wall']:8.0f}/wall-s   ratio {new['cpu'] / old['cpu']:4.2f}x per CPU-s, "
              f"{new['wall'] / old['wall']:4.2f}x per wall-s" + ("   (target >= 100k at 4096)" if n == 4096 else ""))
        if args.baseline_runs > 1:
            spread = [f"{min(runs[(n, driver, side)]):.0f}-{max(runs[(n, driver, side)]):.0f}" for side in ("new", "old")]
            print(f"  {'':18s}  runs per CPU-s: new {spread[0]}, old {spread[1]}")
        benchjson.row(f"scenario.batched-vs-old.{n}.{driver.replace(':', '-')}",
                      f"batched road x{n:,}, driver {driver}, vs the scene at {args.batched_baseline}",
                      new["cpu"], "env steps/CPU-s", peer=old["cpu"], peer_name=f"batched @{args.batched_baseline}",
                      target=">= 100000" if n == 4096 else None, wall=new["wall"], peer_wall=old["wall"])


def drive_rates(episodes: int) -> tuple[float, float]:
    """(batched, single) drive episodes per second: careful vs mixed on passing-place; the single engine
    runs a 50th of the episodes (the rows are the same, tests/test_scenario_batched_drive.py)."""
    from narrow_road.scenario.evaluate import drive
    t0 = time.perf_counter()
    drive("careful", "mixed", "passing-place", episodes, 0)
    b = episodes / (time.perf_counter() - t0)
    k = max(20, episodes // 50)
    t0 = time.perf_counter()
    drive("careful", "mixed", "passing-place", k, 0, engine="single")
    return b, k / (time.perf_counter() - t0)


# main at the start of the stop-12 session, before drive / fidelity streamed their episodes through one batch
DRIVE_BASELINE = "d41a375"
DRIVE_DRIVERS = ("grid:study", "mixed", "pusher", "yielder")


def _cli_run(tree: Path, argv: list[str]) -> tuple[float, float, str]:
    """(child CPU seconds, wall seconds, stdout) of ``python -m narrow_road.cli ARGV`` on the package at
    ``tree`` (a fresh interpreter: start-up included, as a user runs it)."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    w0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "narrow_road.cli", *argv], env=env, cwd=tree, capture_output=True,
                       text=True)
    wall = time.perf_counter() - w0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode:
        raise SystemExit(f"narrow-road {' '.join(argv)} in {tree} failed: {r.stderr[-600:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall, r.stdout


def drive_vs_baseline(args) -> None:
    """``narrow-road drive --episodes N --json`` (careful vs each of DRIVE_DRIVERS on passing-place) and
    ``narrow-road fidelity --episodes N --json`` (careful x pusher, yielder: two pairs) of this checkout beside
    the package at ``--drive-baseline`` (exported with ``git archive``), each a fresh process, the two sides
    alternating, ``--drive-runs`` runs (one with ``--quick``); CPU and wall seconds per pair (start-up
    included), the spread of the runs, the load; the two sides' JSON must be byte-identical (the same rows).

    Measured 2026-12-17 08:21-08:26 UTC, c06dc14 vs d41a375, 10,000 episodes per pair, 2 alternating runs,
    load 2.5-3.3 (CPU s per pair, start-up included, min-max of the runs; old / new per CPU-s of the best
    runs): careful vs grid:study 4.9-9.3 s (old 17.9-33.1 s, 3.63x; wall 5.5-14.9 vs 30.2-50.9 s), vs mixed
    4.5-7.3 (10.6-17.6, 2.33x), vs pusher 3.6-4.9 (7.2-9.9, 1.99x), vs yielder 4.6-5.5 (9.3-9.4, 2.04x);
    fidelity per pair 3.8-4.0 (4.9-6.5, 1.29x: it already ran 4,096 episodes at a time without the trace).
    Start-up is about 1.3-1.9 s of each (numpy, the study model; with PYTHONDONTWRITEBYTECODE set, as on
    this machine, ~0.6 s of it is compiling the sources; vs grid:study ~0.5 s is building the study humans'
    tables for the passing-place board, which are shipped for the study's own board only).

    Since 2026-12-17 15:50 both packages are byte-compiled before the runs (before, the exported baseline
    compiled its sources in every process: ~0.6 s charged to the old side, so older ratios are ~0.6 s kinder
    to this tree).  Measured 15:50-16:00 UTC, f149d9b vs d41a375, 2 alternating runs, load 5.0-11.3 (three
    sessions' benches at once on 2 cores: absolute seconds are high), CPU s per pair, min-max, ratio of the
    best runs: careful vs grid:study 6.6-7.1 (old 27.6-27.9, 4.17x), mixed 5.5-6.0 (17.0-17.7, 3.08x),
    pusher 4.5-4.7 (11.1-12.1, 2.49x), yielder 5.0-5.2 (14.9, 2.98x), fidelity 4.2-4.4 per pair (6.7-7.8,
    1.60x).  Against a2c58c0 (the session's start, both compiled), 15:57-16:00 at load 2.9-4.3: grid:study
    6.3-7.1 vs 7.0-7.7 (1.11x), mixed 5.5 vs 6.4-7.3 (1.16x), pusher 4.6-5.0 vs 5.7-5.9 (1.26x), yielder
    5.1-5.7 vs 6.9-7.0 (1.36x), fidelity 4.2-4.9 vs 4.2-5.7 (0.98x: its grid games had already raised
    glibc's mmap threshold, so keep_heap gives it nothing)."""
    N = args.drive_vs_old_episodes
    with _baseline_tree(args.drive_baseline, "drive old vs new") as got:
        if got is None:
            return
        base, sha = got
        # both packages byte-compiled first: with PYTHONDONTWRITEBYTECODE set (as on this machine) a tree
        # without .pyc files compiles its sources in every fresh process (~0.6 s), which is not the code's speed
        for tree in (ROOT, base):
            subprocess.run([sys.executable, "-m", "compileall", "-q", str(tree / "narrow_road")], check=True,
                           capture_output=True)
        cases = [(f"drive.{d.replace(':', '-')}", f"drive careful vs {d}", 1,
                  ["drive", "--episodes", str(N), "--json", "--humans", d]) for d in DRIVE_DRIVERS]
        cases.append(("fidelity", "fidelity careful x pusher, yielder (2 pairs)", 2,
                      ["fidelity", "--episodes", str(N), "--json"]))
        runs: dict = {}
        loads = []
        for k in range(max(1, args.drive_runs)):
            for key, _, pairs, argv in cases:
                outs = {}
                sides = (("new", ROOT), ("old", base)) if k % 2 == 0 else (("old", base), ("new", ROOT))
                for side, tree in sides:
                    loads.append(os.getloadavg()[0])
                    cpu, wall, out = _cli_run(tree, argv)
                    runs.setdefault((key, side), []).append((cpu / pairs, wall / pairs))
                    outs[side] = out
                if outs["new"] != outs["old"]:
                    raise SystemExit(f"{' '.join(argv)}: this tree's output differs from {sha}'s")
    print(f"drive / fidelity, this checkout vs {args.drive_baseline} ({sha}), {N:,} episodes per pair, seconds "
          f"per pair (start-up included; the same JSON), {args.drive_runs} alternating runs, "
          f"load {min(loads):.1f}-{max(loads):.1f} on {os.cpu_count()} cores:")
    for key, what, _, _ in cases:
        new, old = runs[(key, "new")], runs[(key, "old")]
        nc, oc = min(c for c, _ in new), min(c for c, _ in old)
        nw, ow = min(w for _, w in new), min(w for _, w in old)
        spread = lambda xs: f"{min(xs):.1f}-{max(xs):.1f}"  # noqa: E731
        print(f"  {what:46s}: new CPU {spread([c for c, _ in new]):>10s} s wall {spread([w for _, w in new]):>10s} s   "
              f"old CPU {spread([c for c, _ in old]):>10s} s wall {spread([w for _, w in old]):>10s} s   "
              f"ratio {oc / nc:4.2f}x CPU, {ow / nw:4.2f}x wall   (target <= 5 s CPU)")
        benchjson.row(f"scenario.drive-vs-old.{key}", f"{what}, {N:,} episodes per pair, CPU s per pair",
                      nc, "CPU s", peer=oc, peer_name=f"drive @{args.drive_baseline}", better="lower",
                      target="<= 5", wall=nw, peer_wall=ow, episodes=N)


def decision_rate(engine: str, seconds: float, num_envs: int = 1) -> float:
    """Decisions per second of the pilot-epoch env (random legal manoeuvres, driver mixed): the single
    env on ``engine`` ("fast" / "highway"), or with ``num_envs > 1`` the vector env on that engine."""
    from narrow_road.rl.narrow_env import PilotDecisionEnv
    from narrow_road.rl.narrow_vector import PilotDecisionVectorEnv
    rng = np.random.default_rng(0)
    if num_envs == 1:
        env = PilotDecisionEnv(driver="mixed", engine=engine)
        _, info = env.reset(seed=0)
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            legal = np.flatnonzero(info["action_mask"])
            _, _, term, trunc, info = env.step(int(legal[int(rng.random() * len(legal))]))
            if term or trunc:
                _, info = env.reset()
            n += 1
        return n / (time.perf_counter() - t0)
    venv = PilotDecisionVectorEnv(num_envs, driver="mixed", autoreset_mode="same-step", engine=engine)
    _, info = venv.reset(seed=0)
    calls, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        m = info["action_mask"].astype(bool)
        k = (rng.random(num_envs) * m.sum(1)).astype(np.int64)
        _, _, _, _, info = venv.step((np.cumsum(m, 1) <= k[:, None]).sum(1))
        calls += 1
    return calls * num_envs / (time.perf_counter() - t0)


class _Replay:
    """A stable-baselines3 VecEnv that serves steps recorded from the pilot-epoch env (observations,
    rewards, episode ends, terminal observations, action masks) in a loop, whatever the actions: PPO on it
    costs what PPO's own part costs on these spaces and episode ends, with no env at all."""

    def __new__(cls, n_envs: int, steps: int = 2048):
        from stable_baselines3.common.vec_env.base_vec_env import VecEnv

        from narrow_road.rl.vec import sb3_vec_env

        class Replay(VecEnv):
            def __init__(self):
                src = sb3_vec_env(n_envs, preset="passing-place", driver="mixed", monitor=False)
                src.seed(0)
                rng = np.random.default_rng(0)
                self.first = src.reset()
                self.rec, self.masks = [], []
                for _ in range(max(1, steps // n_envs)):
                    m = src.action_masks().astype(bool)
                    self.masks.append(m)
                    k = (rng.random(n_envs) * m.sum(1)).astype(np.int64)
                    obs, rew, done, infos = src.step((np.cumsum(m, 1) <= k[:, None]).sum(1))
                    self.rec.append((obs, rew, done, [{k: v for k, v in i.items()
                                                      if k in ("terminal_observation", "TimeLimit.truncated")}
                                                     for i in infos]))
                super().__init__(n_envs, src.observation_space, src.action_space)
                src.close()
                self.i = 0

            def reset(self):
                self.i = 0
                return self.first

            def step_async(self, actions):
                pass

            def step_wait(self):
                obs, rew, done, infos = self.rec[self.i % len(self.rec)]
                self.i += 1
                return obs, rew, done, [dict(i) for i in infos]

            def action_masks(self):
                return self.masks[self.i % len(self.masks)]

            def env_method(self, name, *a, indices=None, **k):
                if name != "action_masks":
                    raise AttributeError(name)
                return list(self.action_masks())

            def close(self):
                pass

            def seed(self, seed=None):
                return None

            def get_attr(self, attr_name, indices=None):
                return [None] * self.num_envs

            def set_attr(self, attr_name, value, indices=None):
                pass

            def env_is_wrapped(self, wrapper_class, indices=None):
                return [False] * self.num_envs

        return Replay()


PPO_RUNS = ("CartPole-v1 PPO", "pilot-epoch PPO", "pilot-epoch MaskablePPO", "no env (replay) PPO",
            "no env (replay) MaskablePPO")


class _OwnRandomState:
    """The process-wide random state (python's ``random``, numpy's legacy global, torch's CPU generator) one
    model sees: captured when it is built, put back before each of its turns and taken again after it, so
    models trained in turns in one process each draw what they would draw trained alone."""

    def __init__(self):
        self.state = None
        self.take()

    def take(self):
        import random

        import torch
        self.state = (random.getstate(), np.random.get_state(), torch.get_rng_state())

    def put(self):
        import random

        import torch
        random.setstate(self.state[0])
        np.random.set_state(self.state[1])
        torch.set_rng_state(self.state[2])


def learn_in_turns(models: dict, steps: int) -> dict:
    """Train every SB3 on-policy model of ``models`` (name -> ``(model, _OwnRandomState taken right after
    building it)``) for ``steps`` steps in turns of one rollout each (``learn(n_steps x n_envs,
    reset_num_timesteps=False)``), the order of the models flipped every turn, each turn with its model's own
    random state.  Every model ends where one ``learn(steps)`` of it from the same seed ends: the same
    rollouts, updates and parameters (``tests/test_bench_ppo_turns.py``; with a constant learning rate and
    clip range, as ``train.HYPERPARAMS`` has, nothing ``learn`` sets up again on a later call changes a
    number).  Returns name -> ``[wall s, CPU s]`` summed over the model's turns."""
    names = list(models)
    spent = {name: [0.0, 0.0] for name in names}
    done = dict.fromkeys(names, 0)
    turn = 0
    while any(done[n] < steps for n in names):
        for name in (names if turn % 2 == 0 else names[::-1]):
            model, rng = models[name]
            if done[name] >= steps:
                continue
            chunk = model.n_steps * model.n_envs
            rng.put()
            t0, c0 = time.perf_counter(), time.process_time()
            model.learn(total_timesteps=chunk, reset_num_timesteps=done[name] == 0)
            spent[name][0] += time.perf_counter() - t0
            spent[name][1] += time.process_time() - c0
            rng.take()
            done[name] = model.num_timesteps
        turn += 1
    return spent


def ppo_walls(steps: int, n_envs: int = 4, replay: bool = True, cartpole: bool = True) -> dict:
    """(wall s, env wall s, CPU s, env CPU s) of PPO for ``steps`` steps with ``n_envs`` envs, all in this
    process and INTERLEAVED (:func:`learn_in_turns`: one rollout of each in turn, the order flipped every
    turn, so a change of the machine's speed lands on every side alike): CartPole-v1 (PPO), the pilot-epoch
    env as ``train`` builds it (PPO and MaskablePPO), and with ``replay`` the same two on :class:`_Replay` of
    the pilot-epoch env (PPO's own part, no env); same hyperparameters (``train.HYPERPARAMS``),
    ``torch.set_num_threads(1)``.  Each model learns exactly what one ``learn(steps)`` of it alone would.
    The env's time is timed around ``step_wait`` (the vector env, its SB3 adapter and VecMonitor)."""
    import torch
    from sb3_contrib import MaskablePPO
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecMonitor

    from narrow_road.rl.onehot import train_policy
    from narrow_road.rl.train import HYPERPARAMS
    from narrow_road.rl.vec import sb3_vec_env
    torch.set_num_threads(1)
    models, env_clocks = {}, {}
    for name in (PPO_RUNS if replay else PPO_RUNS[:3])[0 if cartpole else 1:]:
        if name.startswith("CartPole"):
            venv = make_vec_env("CartPole-v1", n_envs=n_envs, seed=0)
        elif name.startswith("pilot"):
            venv = sb3_vec_env(n_envs, preset="passing-place", driver="mixed")
            venv.seed(0)
        else:
            venv = VecMonitor(_Replay(n_envs))
        cls, hp = (MaskablePPO, HYPERPARAMS["maskable-ppo"]) if "Maskable" in name else (PPO, HYPERPARAMS["ppo"])
        env_s = env_clocks[name] = [0.0, 0.0]
        step_wait = venv.step_wait

        def timed(step_wait=step_wait, env_s=env_s):
            t, c = time.perf_counter(), time.process_time()
            res = step_wait()
            env_s[0] += time.perf_counter() - t
            env_s[1] += time.process_time() - c
            return res
        venv.step_wait = timed
        policy = train_policy("maskable-ppo" if "Maskable" in name else "ppo", venv.observation_space)
        model = cls(policy, venv, seed=0, device="cpu", verbose=0, **hp)
        models[name] = (model, _OwnRandomState())
    spent = learn_in_turns(models, steps)
    return {name: (spent[name][0], env_clocks[name][0], spent[name][1], env_clocks[name][1]) for name in models}


def _ppo_child(tree: Path, args) -> dict:
    """The pilot-epoch PPO rows of :func:`ppo_walls` on the package at ``tree``, in a fresh child process."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    r = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--ppo-child", "--ppo-steps", str(args.ppo_steps),
                        "--ppo-envs", str(args.ppo_envs)], env=env, cwd=tree, capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(f"PPO rows in {tree} failed: {r.stderr[-600:]}")
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert Path(out["file"]).resolve().is_relative_to(Path(tree).resolve()), (out["file"], tree)
    return {k: tuple(v) for k, v in out["walls"].items()}


_FAST_CHILD = """
import json, sys, time
import numpy as np
import narrow_road
from narrow_road.scenario.fast import FastRoadEnv
from narrow_road.rl.vec import sb3_vec_env
steps, vsteps = int(sys.argv[1]), int(sys.argv[2])
env = FastRoadEnv()
env.reset(seed=0)
def one(n):
    for _ in range(n):
        _, _, te, tr, _ = env.step(0)
        if te or tr:
            env.reset()
one(200)
c0, w0 = time.process_time(), time.perf_counter()
one(steps)
c1, w1 = time.process_time(), time.perf_counter()
venv = sb3_vec_env(4, preset="passing-place", driver="mixed")
venv.seed(0)
venv.reset()
rng = np.random.default_rng(0)
def dec(n):
    for _ in range(n):
        m = np.array(venv.env_method("action_masks")).astype(bool)
        k = (rng.random(4) * m.sum(1)).astype(np.int64)
        venv.step((np.cumsum(m, 1) <= k[:, None]).sum(1))
dec(20)
c2, w2 = time.process_time(), time.perf_counter()
dec(vsteps)
c3, w3 = time.process_time(), time.perf_counter()
print(json.dumps({"file": narrow_road.__file__, "one_cpu": steps / (c1 - c0), "one_wall": steps / (w1 - w0),
                  "dec_cpu": 4 * vsteps / (c3 - c2), "dec_wall": 4 * vsteps / (w3 - w2)}))
"""


def fast_against(args) -> None:
    """One NarrowRoad-v0 env on the fast path (steps/s, the ego advancing, default driver) and the pilot-epoch
    decision env as PPO trains on it (4 envs, SB3 adapter and VecMonitor, random legal manoeuvres, driver
    mixed: decisions/s), ours and the package at ``--against``, each in fresh child processes taking turns
    (``--against-runs`` turns per side), per CPU-second and per wall-second, the ratio ours / theirs."""
    sides = [("ours", benchjson.ROOT), ("theirs", Path(args.against))]
    res: dict[str, list[dict]] = {"ours": [], "theirs": []}
    load0 = os.getloadavg()[0]
    for k in range(max(1, args.against_runs)):
        for side, tree in (sides if k % 2 == 0 else sides[::-1]):
            env = {**os.environ, "PYTHONPATH": str(tree)}
            r = subprocess.run([sys.executable, "-c", _FAST_CHILD, str(args.steps * 10), str(args.steps // 2)],
                               env=env, cwd=tree, capture_output=True, text=True)
            if r.returncode:
                raise SystemExit(f"fast-path rates in {tree} failed: {r.stderr[-600:]}")
            out = json.loads(r.stdout.strip().splitlines()[-1])
            assert Path(out["file"]).resolve().is_relative_to(Path(tree).resolve()), (out["file"], tree)
            res[side].append(out)
    print(f"fast path ours vs {args.against} ({args.against_runs} turns each, fresh children, load {load0:.1f}-"
          f"{os.getloadavg()[0]:.1f}):")
    for key, what in (("one", "one env, steps/s"), ("dec", "decision env x4, decisions/s")):
        o_c, t_c = [r[f"{key}_cpu"] for r in res["ours"]], [r[f"{key}_cpu"] for r in res["theirs"]]
        o_w, t_w = [r[f"{key}_wall"] for r in res["ours"]], [r[f"{key}_wall"] for r in res["theirs"]]
        ratio = [a / b for a, b in zip(o_c, t_c)]
        print(f"  {what:30s}: ours {min(o_c):7.0f}-{max(o_c):7.0f} per CPU-s ({min(o_w):7.0f}-{max(o_w):7.0f} wall), "
              f"theirs {min(t_c):7.0f}-{max(t_c):7.0f} ({min(t_w):7.0f}-{max(t_w):7.0f} wall); ours / theirs per "
              f"CPU-s {min(ratio):.2f}-{max(ratio):.2f}x")


def ppo_rows(args) -> None:
    """The PPO rows: ``--ppo-runs`` runs of :func:`ppo_walls`, each printed with its load, then the spread."""
    ratios: dict[str, list[float]] = {}
    against = {"ours": [], "theirs": []}
    for run in range(max(1, args.ppo_runs)):
        load0 = os.getloadavg()[0]
        walls = ppo_walls(args.ppo_steps, args.ppo_envs, replay=not args.no_replay)
        if args.against:
            # both sides' pilot-epoch rows in fresh children, taking turns (the order flips every run)
            sides = [("ours", benchjson.ROOT), ("theirs", Path(args.against))]
            for side, tree in (sides if run % 2 == 0 else sides[::-1]):
                child = _ppo_child(tree, args)
                against[side].append(child)
                for name, v in child.items():
                    walls[f"{name} [{side}]"] = v
        cart, cart_cpu = walls["CartPole-v1 PPO"][0], walls["CartPole-v1 PPO"][2]
        print(f"PPO run {run + 1}: {args.ppo_steps} steps, {args.ppo_envs} envs, load {load0:.1f}-"
              f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        for name, (total, env, cpu, env_cpu) in walls.items():
            print(f"  {name:28s}: {total:6.1f} s wall {total / cart:5.2f}x CartPole, {cpu:6.1f} s CPU "
                  f"{cpu / cart_cpu:5.2f}x; env {env_cpu / cpu:3.0%} of the CPU, the rest (PPO's own) "
                  f"{(cpu - env_cpu) / cart_cpu:4.2f}x CartPole's whole CPU" +
                  ("   (target <= 2x)" if name.startswith("pilot") and not name.endswith("]") else ""))
            ratios.setdefault(name, []).append(total / cart)
            ratios.setdefault(name + " CPU", []).append(cpu / cart_cpu)
            if name.startswith("pilot") and not name.endswith("]"):
                algo = name.split()[-1]
                benchjson.row(f"scenario.ppo.{algo.lower()}", f"{algo} {args.ppo_steps:,} steps, {args.ppo_envs} envs, "
                              "pilot-epoch decision env, wall, interleaved with CartPole's in rollout turns", total, "s", peer=cart, peer_name="CartPole-v1 PPO",
                              better="lower", target="ratio >= 0.5", env_seconds=env, cpu_seconds=cpu,
                              env_cpu_seconds=env_cpu, peer_cpu_seconds=cart_cpu,
                              no_env_seconds=walls.get(f"no env (replay) {algo}", (None,))[0])
    if args.ppo_runs > 1:
        print("  spread over the runs (x CartPole): " + "; ".join(
            f"{k} {min(v):.2f}-{max(v):.2f}" for k, v in ratios.items() if not k.startswith("CartPole")))
    if args.against:
        for name in PPO_RUNS[1:3]:
            r = [o[name][2] / t[name][2] for o, t in zip(against["ours"], against["theirs"])]
            e = [o[name][3] / t[name][3] for o, t in zip(against["ours"], against["theirs"])]
            print(f"  {name} ours / {args.against}: CPU {min(r):.3f}-{max(r):.3f}x, the env's CPU "
                  f"{min(e):.3f}-{max(e):.3f}x (fresh children, {len(r)} turns each)")


def fast_rows(nr_sps: float, args) -> None:
    from narrow_road.scenario.fast import FastRoadEnv
    sec = args.batched_seconds
    fast = FastRoadEnv()
    # the fast path and the highway-env single env in alternating blocks of one run (per wall- and CPU-second);
    # ~2 s of each (the fast path's 10,000 steps were 0.3-0.6 s, short enough for one slow spell of this shared
    # machine to move its rate 2x)
    rates = interleaved_rates({"fast": fast, "highway": gym.make("narrow_road/NarrowRoad-v0").unwrapped}, 0,
                              {"fast": args.steps * 25, "highway": args.steps}, blocks=10)
    (f_sps, f_cpu), (h_sps, h_cpu) = rates["fast"], rates["highway"]
    v1 = batched_rate(1, sec, engine="auto")
    print(f"fast path NarrowRoad-v0 (FastRoadEnv)      : {f_sps:9.0f} env steps/s  {f_sps / h_sps:5.1f}x the single env "
          f"(target >= 20k steps/s); per CPU-second {f_cpu:.0f} vs {h_cpu:.0f} ({f_cpu / h_cpu:.1f}x), "
          f"load {os.getloadavg()[0]:.1f}")
    print(f"make_vec NarrowRoad-v0 x1 (fast engine)     : {v1:9.0f} env steps/s  {v1 / nr_sps:5.1f}x the single env")
    benchjson.row("scenario.fast.steps", "NarrowRoad-v0 scalar fast path (FastRoadEnv), one env", f_sps, "env steps/s",
                  peer=h_sps, peer_name="NarrowRoad-v0 highway-env", target=">= 20000", per_cpu_second=f_cpu,
                  peer_per_cpu_second=h_cpu)
    benchjson.row("scenario.fast.make-vec-1", "make_vec(NarrowRoad-v0, num_envs=1), fast engine", v1, "env steps/s",
                  peer=nr_sps, peer_name="NarrowRoad-v0 highway-env")
    d_fast, d_hw = decision_rate("fast", sec), decision_rate("highway", sec)
    d_b64 = decision_rate("batched", sec, 64)
    print(f"pilot-epoch env decisions/s: fast {d_fast:7.0f}, highway-env {d_hw:6.0f} ({d_fast / d_hw:.1f}x), "
          f"batched x64 {d_b64:7.0f} per env-decision ({d_fast / d_b64:.1f}x one fast env)")
    benchjson.row("scenario.decision.fast", "NarrowRoadDecision-v0, one env on the fast path", d_fast, "decisions/s",
                  peer=d_hw, peer_name="its highway-env engine", batched_64=d_b64)
    if args.against:
        fast_against(args)
    if not args.no_ppo:
        ppo_rows(args)


def batched_rows(nr_sps: float, two_sps: float, two, args) -> None:
    frames_nr = 10 // 2                                   # 10 Hz simulation, 2 Hz policy
    frames_two = two.config["simulation_frequency"] // two.config["policy_frequency"]
    vf_two = two_sps * len(two.road.vehicles) * frames_two
    print(f"per vehicle-frame: NarrowRoad-v0 single {nr_sps * 2 * frames_nr:10.0f}/s  "
          f"two-way-v0 {vf_two:10.0f}/s  ratio {nr_sps * 2 * frames_nr / vf_two:.1f}x  "
          f"(per step {nr_sps / two_sps:.1f}x)")
    vehicles_two = len(two.road.vehicles)
    benchjson.row("scenario.single.vehicle-frames", "NarrowRoad-v0 single env per vehicle-frame (2 cars x 5 frames)",
                  nr_sps * 2 * frames_nr, "vehicle-frames/s", peer=vf_two,
                  peer_name=f"two-way-v0 ({vehicles_two} cars x {frames_two} frames)")
    for n in (1, 64, 4096):
        r = batched_rate(n, args.batched_seconds)
        print(f"batched NarrowRoad-v0 x{n:<5d}: {r:10.0f} env steps/s = {r * 2 * frames_nr:11.0f} vehicle-frames/s "
              f"(at most; fewer once cars arrive)  {r / nr_sps:7.1f}x the single env, "
              f"{r * 2 * frames_nr / vf_two:7.1f}x two-way-v0 per vehicle-frame   (targets: >= 100k steps/s at 4096, "
              f">= 20k for one env)")
        benchjson.row(f"scenario.batched.{n}.steps", f"batched road, native vector env x{n:,}, default driver", r,
                      "env steps/s", peer=two_sps, peer_name="two-way-v0",
                      target=">= 100000" if n == 4096 else None, vs_single=r / nr_sps)
        benchjson.row(f"scenario.batched.{n}.vehicle-frames", f"batched road x{n:,} per vehicle-frame (at most)",
                      r * 2 * frames_nr, "vehicle-frames/s", peer=vf_two,
                      peer_name=f"two-way-v0 ({vehicles_two} cars x {frames_two} frames)")
    b, sgl = drive_rates(args.drive_episodes)
    print(f"drive careful vs mixed: batched {b:8.0f} episodes/s ({args.drive_episodes} episodes in "
          f"{args.drive_episodes / b:.1f} s), single env {sgl:6.1f} episodes/s, ratio {b / sgl:.0f}x")
    benchjson.row("scenario.drive", f"drive careful vs mixed, {args.drive_episodes:,} episodes, batched", b,
                  "episodes/s", peer=sgl, peer_name="one highway-env episode after another")


# where a function's own time goes: (label, path fragment), first match wins
COST_GROUPS = (
    ("highway-env vehicle dynamics + steering (vehicle/)", "highway_env/vehicle/"),
    ("highway-env road, lanes and collision checks (road/)", "highway_env/road/"),
    ("other highway-env", "highway_env/"),
    ("numpy scalar calls (np.clip, arcsin, ... on floats)", "numpy/"),
    ("our controller", "narrow_road/scenario/controller.py"),
    ("highway-env's physics in floats (kinematics.py)", "narrow_road/scenario/kinematics.py"),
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
    ("lateral controller (kinematics.steering, per frame)", "scenario/kinematics.py", "steering"),
    ("NarrowVehicle.step (bicycle model, per frame)", "scenario/vehicle.py", "step"),
    ("highway-env Road.step (kinematics + collision checks)", "road/road.py", "step"),
    ("oncoming driver decide", "scenario/drivers.py", "decide"),
    ("observation + info", "scenario/env.py", "_observe"),
)


if __name__ == "__main__":
    benchjson.run(main)
