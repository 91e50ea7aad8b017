"""Speed of the RL environments: ``narrow_road/GridRoad-v0`` beside gymnasium's ``FrozenLake-v1``.

Run: ``.venv/bin/python scripts/bench_rl.py [--steps 100000] [--ppo-steps 50000] [--no-ppo]``

(a) environment steps per second, one run, same harness for both envs: random actions from a seeded
    numpy Generator (for GridRoad-v0 a uniformly random *legal* action from ``info["action_mask"]``,
    for FrozenLake-v1 a uniform action of its Discrete(4)), ``reset`` whenever an episode ends, both
    built with ``gymnasium.make`` (so both carry gymnasium's default wrappers).  Rows: the single env
    ``gymnasium.make_vec(..., vectorization_mode="sync")`` with 8 copies (a ``SyncVectorEnv`` for both)
    and GridRoad-v0's previous vector form :class:`narrow_road.rl.grid_env.GridRoadLoopVectorEnv` (same results
    as the sync vector env, infos built per key instead of per key per game).  GridRoad-v0 is
    measured against three humans: ``study`` (the default: the validated model of the study's people, the ensemble's batch-1 path), the population ``mixed`` (a participant drawn per episode,
    played by the populations' batch-1 fast path), the population ``uniform-random`` (the cheapest
    population) and ``agent:careful`` (a position rule: a Markov human, played from its table by the env).
    Two more rows for ``mixed``: ``batched path`` (``Population.fastpath = False``: the populations' general
    batched code on a batch of one, as before the fast path; same games, fewer steps timed) and
    ``single, unmasked`` (FrozenLake's own harness: a uniform action of Discrete(4), an illegal one is
    executed as stay - the same per-step harness cost for both envs).
(b) wall time of a PPO run of ``--ppo-steps`` steps (SB3, the hyperparameters of
    :data:`narrow_road.rl.train.HYPERPARAMS`, 4 DummyVecEnv copies, ``torch.set_num_threads(1)``) on
    GridRoad-v0 and, with the same settings, on FrozenLake-v1.

(c) native vector envs (issue 10, section 2), steps per CPU-second of this process: gymnasium's CartPole-v1 native
    vector env (``make_vec(..., vectorization_mode="vector_entry_point")``) beside GridRoad-v0's
    (:class:`narrow_road.rl.grid_vector.GridRoadVectorEnv`, the same episodes as single envs) at 64 and 1,024
    envs, with a stochastic tabular human (the Laplace model), a deterministic one (``agent:careful``), the
    ``mixed`` population and the default humans ``study``, and the previous loop vector form (:class:`~narrow_road.rl.grid_env.
    GridRoadLoopVectorEnv`); HumanSide-v0's native vector env (:class:`narrow_road.rl.human_vector.
    HumanSideVectorEnv`) against its default agents (the study's four, one drawn per episode) and one rule
    agent, beside ``SyncVectorEnv`` over its single envs.  Random actions (uniform over each env's 4
    actions; CartPole's 2) drawn ahead.
    ``--native-only`` runs only (c).  ``--against CHECKOUT`` runs only (c'): GridRoad-v0's native vector env of
    this checkout beside another checkout's and CartPole's (laplace, agent:careful, study; 64 and 1,024
    envs), interleaved in chunks of 10 steps with the order rotated, per-step CPU time's 10th percentile.
    Measured (gridvec, 2026-12-17, ``--native-only --quick --repeat 2``, two runs at load 9-12 on the shared
    2-core machine; steps per CPU-s, the ratio to CartPole in the same run): at 1,024 envs laplace 2.16-3.06 M
    (0.84-1.30x), agent:careful 5.1-9.7 M (2.66-3.07x), study 1.30-1.37 M (0.36-0.82x), HumanSide-v0 default
    agents 3.96-4.17 M (1.09-2.50x); at 64 envs laplace 1.64-1.81x, agent:careful 2.99-3.32x, study
    0.97-1.18x, HumanSide-v0 default 1.71-3.48x.  Side by side with the step before this session's lean step
    (same harness, interleaved, load 9-14): laplace 1.8-2.7x faster, agent:careful 1.6-1.9x, study 2x,
    HumanSide-v0 1.3-1.5x.  The first block of each env's uniforms is drawn at ``reset`` (outside the timer).
    Each native env is timed after ``WARMUP`` (30) untimed vector steps, CartPole's too: all envs start their
    first episode at the reset, so the first episodes end together (a burst of resets a long run never sees;
    study's quick row at 1,024 envs, 20 timed steps before gridvec2, read ~30% low from it); study is timed
    over the full ``--native-steps`` now (it was a tenth, as mixed still is).
    Measured (gridvec2, 2026-12-17, ``--native-only --quick --repeat 2``, four runs at load 3.6-9.8; 97 timed
    steps at 1,024 envs, so a run's ratio moves by 30%): at 1,024 envs laplace 3.41-4.64 M (0.94-1.27x
    CartPole's 3.63-3.82 M), agent:careful 8.1-9.6 M (2.13-2.55x), study 2.50-3.45 M (0.69-0.91x),
    HumanSide-v0 default agents 5.8-8.8 M (1.60-2.43x); at 64 envs laplace 1.78-2.78x, agent:careful
    2.78-4.92x, study 1.18-2.06x, HumanSide-v0 default 1.50-3.39x.  Side by side with the step before
    gridvec2 (``--against``: interleaved chunks of 10 steps, order rotated, the 10th percentile of the
    per-step CPU time, two runs at load 4.0-4.1): laplace at 1,024 envs 205-232 vs 220-248 us (1.07x; 4.42-4.99
    M per CPU-s, 1.27x CartPole in the same runs), study 297 vs 321-328 us (1.08-1.10x; 0.89x CartPole),
    agent:careful (its step unchanged) 1.03-1.04x: the harness's own bias.
    Measured (gridvec3, 2026-12-17, main ea67fc4, load 2.3-3.0 on the shared 2-core machine, where CartPole's
    native vector env ran 2.1-2.5 M at 1,024 envs against 3.4-3.6 M in the last session's quiet runs):
    ``--native-only --quick --repeat 2``, two runs: at 1,024 envs laplace 3.48-4.50 M per CPU-s (1.65-1.82x
    CartPole), agent:careful 4.99-6.31 M (2.37-2.55x), study 3.31-3.69 M (1.49-1.57x), HumanSide-v0 default
    agents 7.2-8.8 M (3.43-3.56x); at 64 envs laplace 2.12-3.19x, agent:careful 2.95-3.56x, study 1.03-1.96x.
    ``--against`` the session's start (634b9ac), four runs: laplace at 1,024 envs 1.05-1.08x (p10), at 64
    1.11-1.16x; agent:careful 1.04-1.08x; study 1.02-1.09x.  Instructions per step (callgrind, 100 steps
    after the warm-up, load-independent): laplace at 1,024 envs 590.6k -> 509.4k (1.16x), agent:careful
    405.9k -> 359.1k (1.13x); of what is left, ``take`` is ~37%, ufuncs ~21%, the parked agents' waits
    (about 3 games of 5 moves a step, in Python) ~15% of the time.
    Measured (gridvec4, 2026-12-17, main e5abdf2, load 1.2-2.4; the step itself unchanged): what a laplace step
    at 1,024 envs spends, by leaving one part out in one process (interleaved, p10 of 200 chunks, 232 us per
    step): the parked waits ~38 us, the step's 1,024 uniform reads ~26 us, info["outcome"] ~21 us, the action
    check ~18 us, the rest of the info (mask, the three copies) ~18 us, terminated/truncated ~14 us: in place
    each numpy call costs 5-10 us, several times its cost in a loop of its own.  Tried, the same episodes, and
    no faster in one process (within +-2%, some 2-4% slower): the key as the sum of one (4, n) int64 buffer's
    rows (the compare writing its 0/1s into it), the score changes as an int8 table, an OR-reduce action check
    inlined, ``at += 1; at[pend] -= 1``, the parked P found by one compare, memoryviews kept across steps.
    Smaller uniform blocks: 64-128 per env read ~20 us a step faster (median) but their per-row refills cost
    more (mean 314 us at 2,048, 329 at 512, 352 at 128), hence the mean in ``--against`` now.  A numba kernel
    of the same step (a prototype, not shipped: a new 200 MB dependency, 1.1 s import, 3 s JIT per process)
    gave the same outputs and generator states on every step and ran 1.42x (1,024 envs) / 1.8x (64) the
    numpy step's mean in one process.  As the env's step (:mod:`narrow_road.rl.grid_kernel`, used when numba
    is installed; the actions checked inside it): ``--against`` e5abdf2, quick, three runs at load 2.6-2.8,
    laplace at 1,024 envs 1.24-1.34x by the mean (1.23-1.33x p10; 4.6-6.0 M per CPU-s, 1.76-1.85x CartPole),
    at 64 envs 1.66-1.77x (p10 1.70-1.73x); agent:careful and study (their steps unchanged) 0.98-1.10x: the
    harness's bias.  With the default ensemble (study) in the kernel too, two runs at load 2.8-2.9: study
    1.15-1.21x at 1,024 envs (3.2-3.9 M per CPU-s, 1.23-1.30x CartPole), 1.45-1.50x at 64; laplace 1.22-1.25x /
    1.64-1.66x; agent:careful 0.99-1.04x.

Each env-steps rate is the best of ``--repeat`` timed runs (the machine is shared).
``--json [PATH]`` writes the rows (ids ``rl.*``, see ``scripts/benchjson.py``); ``--quick``: 20,000 steps per
timed run in (a), 100,000 in (c), PPO 10,000 steps.
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import narrow_road  # noqa: F401  (registers the ids)
import benchjson

GRID = "narrow_road/GridRoad-v0"
LAKE = "FrozenLake-v1"


def _legal_choice(mask: np.ndarray, u: float) -> int:
    """The uniformly random legal action for the draw ``u`` (plain Python on the 4 entries: the harness
    should cost as little as FrozenLake's ``int(u * 4)``, numpy's flatnonzero took ~1.5 us a step)."""
    legal = [a for a, ok in enumerate(mask.tolist()) if ok]
    return legal[int(u * len(legal))]


def single_rate(env_id: str, steps: int, seed: int = 0, masked: bool | None = None, **kw) -> float:
    """Steps per second of one env; ``masked`` (default: GridRoad-v0 only) picks a uniformly random legal
    action from ``info["action_mask"]``, else a uniform action of Discrete(4)."""
    env = gym.make(env_id, **kw)
    rng = np.random.default_rng(seed)
    masked = env_id == GRID if masked is None else masked
    u = rng.random(steps)
    _, info = env.reset(seed=seed)
    t0 = time.perf_counter()
    for i in range(steps):
        a = _legal_choice(info["action_mask"], u[i]) if masked else int(u[i] * 4)
        _, _, term, trunc, info = env.step(a)
        if term or trunc:
            _, info = env.reset()
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt


def vector_rate(env_id: str, steps: int, num_envs: int = 8, seed: int = 0, own: bool = False, **kw) -> float:
    """Env steps (num_envs per call) per second of make_vec(sync) (or, ``own=True``, GridRoadVectorEnv);
    autoreset is the vector env's."""
    if own:
        from narrow_road.rl.grid_env import GridRoadLoopVectorEnv
        venv = GridRoadLoopVectorEnv(num_envs, **kw)
    else:
        venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="sync", **kw)
    rng = np.random.default_rng(seed)
    masked = env_id == GRID
    calls = max(steps // num_envs, 1)
    u = rng.random((calls, num_envs))
    _, info = venv.reset(seed=seed)
    t0 = time.perf_counter()
    for i in range(calls):
        if masked:
            m = info["action_mask"]                       # (num_envs, 4)
            cnt = m.sum(axis=1)
            k = (u[i] * cnt).astype(np.int64)             # k-th legal action of each row
            a = (np.cumsum(m, axis=1) <= k[:, None]).sum(axis=1)
        else:
            a = (u[i] * 4).astype(np.int64)
        _, _, _, _, info = venv.step(a)
    dt = time.perf_counter() - t0
    venv.close()
    return calls * num_envs / dt


def ppo_wall(env_id: str, steps: int, seed: int = 0) -> float:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from narrow_road.rl.train import HYPERPARAMS
    torch.set_num_threads(1)
    venv = make_vec_env(env_id, n_envs=4, seed=seed)
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **HYPERPARAMS["ppo"])
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    dt = time.perf_counter() - t0
    venv.close()
    return dt


WARMUP = 30       # untimed vector steps after reset in (c): past the first, synchronised episode ends


def native_rate(make, num_envs: int, steps: int, n_actions: int, seed: int = 0, warmup: int = WARMUP) -> float:
    """Env steps per CPU-second of a native vector env (``make()``), random actions drawn ahead, timed after
    ``warmup`` untimed steps (every env starts its first episode at the reset, so the first episodes end
    together: a burst of resets that a long run does not see)."""
    venv = make()
    calls = max(steps // num_envs, 20)
    acts = np.random.default_rng(seed).integers(0, n_actions, size=(calls + warmup, num_envs))
    venv.reset(seed=seed)
    for a in acts[:warmup]:
        venv.step(a)
    t0 = time.process_time()
    for a in acts[warmup:]:
        venv.step(a)
    dt = time.process_time() - t0
    venv.close()
    return calls * num_envs / dt


def native_rows(steps: int, repeat: int) -> None:
    from narrow_road.planning.agents import default_model
    from narrow_road.grid.rules import GridConfig
    from narrow_road.rl.grid_env import GridRoadLoopVectorEnv
    from narrow_road.rl.grid_vector import GridRoadVectorEnv
    from narrow_road.rl.human_env import HumanSideEnv
    from narrow_road.rl.human_vector import HumanSideVectorEnv

    laplace = default_model(GridConfig(), velocity=True)
    print(f"\n(c) native vector envs, steps per CPU-second, ~{steps} steps per run, best of {repeat}")
    print(f"{'env':<34}{'humans':<16}{'envs':>6}{'steps/s':>14}{'vs CartPole':>13}")
    for N in (64, 1024):
        cart = best(native_rate, repeat, lambda: gym.make_vec("CartPole-v1", num_envs=N,
                                                               vectorization_mode="vector_entry_point"), N, steps, 2)
        print(f"{'CartPole-v1 native vector':<34}{'-':<16}{N:>6}{cart:>14,.0f}{1.0:>12.2f}x")
        for label, humans in (("laplace (stochastic table)", laplace), ("agent:careful", "agent:careful"),
                              ("mixed", "mixed"), ("study (default)", None)):
            st = steps if label != "mixed" else max(steps // 10, 2000)        # mixed: ~50k steps/s
            r = best(native_rate, repeat, lambda: GridRoadVectorEnv(N, humans=humans), N, st, 4)
            print(f"{'GridRoad-v0 native vector':<34}{label[:15]:<16}{N:>6}{r:>14,.0f}{r / cart:>12.2f}x")
            benchjson.row(f"rl.native.{N}.{label.split()[0].replace(':', '-')}", f"GridRoad-v0 native vector env x{N:,}, humans "
                          f"{label}", r, "env steps/CPU-s", peer=cart, peer_name="CartPole-v1 native vector",
                          target=(">= 5000000" if N == 1024 else "ratio > 1") if label[0] in "la" else None,
                          compiled_step=GridRoadVectorEnv(8, humans=humans)._kernel is not None)
        r = best(native_rate, 1, lambda: GridRoadLoopVectorEnv(N, humans="agent:careful"), N, max(steps // 20, 2000), 4,
                 warmup=0)        # the loop forms: slow, no warm-up
        print(f"{'GridRoad-v0 old loop vector env':<34}{'agent:careful':<16}{N:>6}{r:>14,.0f}{r / cart:>12.2f}x")
        dflt = "study's 4 (dflt)"
        for label, agents in ((dflt, None), ("semi-careful", "semi-careful")):
            r = best(native_rate, repeat, lambda: HumanSideVectorEnv(N, agents=agents), N, steps, 4)
            print(f"{'HumanSide-v0 native vector':<34}{label[:15]:<16}{N:>6}{r:>14,.0f}{r / cart:>12.2f}x")
            benchjson.row(f"rl.human-side.{N}.{'default' if agents is None else agents}",
                          f"HumanSide-v0 native vector env x{N:,}, agents {'the study four' if agents is None else agents}",
                          r, "env steps/CPU-s", peer=cart, peer_name="CartPole-v1 native vector")
        r = best(native_rate, 1, lambda: gym.vector.SyncVectorEnv([HumanSideEnv for _ in range(N)]), N,
                 max(steps // 20, 2000), 4, warmup=0)
        print(f"{'HumanSide-v0 SyncVectorEnv':<34}{dflt:<16}{N:>6}{r:>14,.0f}{r / cart:>12.2f}x")


def against_rows(checkout: str, rounds: int = 150, chunk: int = 10) -> None:
    """GridRoad-v0's native vector env of this checkout beside another checkout's (its
    ``narrow_road/rl/grid_vector.py``, loaded under another name; the rest of the package is this one's) and
    CartPole's: chunks of ``chunk`` steps, the envs' order rotated every round so load and cache effects
    fall on all alike; per env the 10th percentile, the median and the mean of the per-step CPU time (the mean
    counts the rare costly steps - a block refill every few hundred steps - that the percentiles skip)."""
    import importlib.util
    import sys
    from pathlib import Path

    from narrow_road.grid.rules import GridConfig
    from narrow_road.planning.agents import default_model
    from narrow_road.rl.grid_vector import GridRoadVectorEnv
    path = Path(checkout) / "narrow_road" / "rl" / "grid_vector.py"
    if not path.is_file():
        raise SystemExit(f"error: --against {checkout}: no {path}")
    spec = importlib.util.spec_from_file_location("_grid_vector_against", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    humans = {"laplace": default_model(GridConfig(), velocity=True), "agent:careful": "agent:careful",
              "study": None}
    print(f"(c') this checkout ('ours') beside {checkout} ('theirs'), per-step CPU time, {rounds} rounds of {chunk}")
    for N in (64, 1024):
        for label, h in humans.items():
            envs = {"theirs": mod.GridRoadVectorEnv(N, humans=h), "ours": GridRoadVectorEnv(N, humans=h),
                    "CartPole": gym.make_vec("CartPole-v1", num_envs=N, vectorization_mode="vector_entry_point")}
            acts = np.random.default_rng(1).integers(0, 4, size=(WARMUP + rounds * chunk, N))
            for k, e in envs.items():
                e.reset(seed=0)
                for a in acts[:WARMUP]:
                    e.step(a % 2 if k == "CartPole" else a)
            names, per = list(envs), {k: [] for k in envs}
            for r in range(rounds):
                for k in names[r % 3:] + names[:r % 3]:
                    e, A = envs[k], acts[WARMUP + r * chunk:WARMUP + (r + 1) * chunk]
                    t0 = time.process_time()
                    for a in A:
                        e.step(a % 2 if k == "CartPole" else a)
                    per[k].append((time.process_time() - t0) / chunk * 1e6)
            p10 = {k: float(np.percentile(v, 10)) for k, v in per.items()}
            med = {k: float(np.median(v)) for k, v in per.items()}
            mean = {k: float(np.mean(v)) for k, v in per.items()}
            print(f"{label:<14}{N:>6} envs  p10 us/step " + "  ".join(f"{k} {p10[k]:.1f}" for k in names)
                  + "  (median " + " ".join(f"{med[k]:.1f}" for k in names) + "; mean "
                  + " ".join(f"{mean[k]:.1f}" for k in names) + f")  ours/theirs p10 "
                  f"{p10['theirs'] / p10['ours']:.2f}x mean {mean['theirs'] / mean['ours']:.2f}x  ours "
                  f"{N / mean['ours']:.2f} M/CPU-s (mean) = {mean['CartPole'] / mean['ours']:.2f}x CartPole")


def best(fn, repeat: int, *a, **kw) -> float:
    return max(fn(*a, **kw) for _ in range(repeat))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000, help="env steps per timed run")
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per row (best is kept)")
    ap.add_argument("--num-envs", type=int, default=8)
    ap.add_argument("--ppo-steps", type=int, default=50_000)
    ap.add_argument("--no-ppo", action="store_true", help="skip the PPO wall-time part")
    ap.add_argument("--no-ppo-peer", action="store_true", help="skip the FrozenLake PPO run")
    ap.add_argument("--native-only", action="store_true", help="only (c), the native vector envs")
    ap.add_argument("--native-steps", type=int, default=300_000, help="env steps per timed run in (c)")
    ap.add_argument("--against", metavar="CHECKOUT", help="only (c'): GridRoad-v0's native vector env beside "
                    "another checkout's (a git worktree of the old commit), interleaved")
    benchjson.add_arguments(ap)
    args = ap.parse_args(argv)
    if args.quick:
        args.steps, args.native_steps = min(args.steps, 20_000), min(args.native_steps, 100_000)
        args.ppo_steps = min(args.ppo_steps, 10_000)
    if args.against:
        return against_rows(args.against, rounds=60 if args.quick else 150)
    if args.native_only:
        return native_rows(args.native_steps, args.repeat)

    # warm up: step tables, population tables, imports
    single_rate(GRID, 2000)
    single_rate(GRID, 2000, humans="uniform-random")
    single_rate(GRID, 2000, humans="agent:careful")
    single_rate(LAKE, 2000)

    print(f"(a) env steps per second, random actions (legal-masked for GridRoad-v0), "
          f"{args.steps} steps, best of {args.repeat}")
    lake1 = best(single_rate, args.repeat, LAKE, args.steps)
    lakev = best(vector_rate, args.repeat, LAKE, args.steps, args.num_envs)
    rows = [("single", lake1, {}), (f"make_vec sync x{args.num_envs}", lakev, {})]
    print(f"{'env':<16}{'humans':<16}{'mode':<20}{'steps/s':>12}{'vs FrozenLake':>15}")
    print(f"{LAKE:<16}{'-':<16}{'single':<20}{lake1:>12,.0f}{1.0:>14.2f}x")
    print(f"{LAKE:<16}{'-':<16}{rows[1][0]:<20}{lakev:>12,.0f}{1.0:>14.2f}x")
    for humans in ("study", "mixed", "uniform-random", "agent:careful"):
        g1 = best(single_rate, args.repeat, GRID, args.steps, humans=humans)
        gv = best(vector_rate, args.repeat, GRID, args.steps, args.num_envs, humans=humans)
        print(f"{'GridRoad-v0':<16}{humans:<16}{'single':<20}{g1:>12,.0f}{g1 / lake1:>14.2f}x")
        print(f"{'GridRoad-v0':<16}{humans:<16}{rows[1][0]:<20}{gv:>12,.0f}{gv / lakev:>14.2f}x")
        benchjson.row(f"rl.grid.single.{humans.replace(':', '-')}", f"GridRoad-v0 single env, humans {humans}, random legal actions",
                      g1, "env steps/s", peer=lake1, peer_name="FrozenLake-v1")
        benchjson.row(f"rl.grid.sync{args.num_envs}.{humans.replace(':', '-')}", f"GridRoad-v0 make_vec sync x{args.num_envs}, "
                      f"humans {humans}", gv, "env steps/s", peer=lakev, peer_name=f"FrozenLake-v1 sync x{args.num_envs}")
        go = best(vector_rate, args.repeat, GRID, args.steps, args.num_envs, own=True, humans=humans)
        print(f"{'GridRoad-v0':<16}{humans:<16}{'own vector x' + str(args.num_envs):<20}{go:>12,.0f}"
              f"{go / lakev:>14.2f}x")
        if humans == "mixed":
            g_mixed = (g1, go)

    from narrow_road.humans.populations import Population
    slow = max(args.steps // 10, 1000)
    Population.fastpath = False                       # the batched path on a batch of one (before)
    try:
        b1 = best(single_rate, args.repeat, GRID, slow, humans="mixed")
        bo = best(vector_rate, args.repeat, GRID, slow, args.num_envs, own=True, humans="mixed")
    finally:
        Population.fastpath = True
    print(f"{'GridRoad-v0':<16}{'mixed':<16}{'single, batched path':<20}{b1:>12,.0f}{b1 / lake1:>14.2f}x"
          f"   (fast path: {g_mixed[0] / b1:.1f}x)")
    print(f"{'GridRoad-v0':<16}{'mixed':<16}{'own vec, batched':<20}{bo:>12,.0f}{bo / lakev:>14.2f}x"
          f"   (fast path: {g_mixed[1] / bo:.1f}x)")
    u1 = best(single_rate, args.repeat, GRID, args.steps, masked=False, humans="mixed")
    print(f"{'GridRoad-v0':<16}{'mixed':<16}{'single, unmasked':<20}{u1:>12,.0f}{u1 / lake1:>14.2f}x"
          "   (FrozenLake's harness: uniform Discrete(4) actions)")
    native_rows(args.native_steps, args.repeat)

    if args.no_ppo:
        return
    print(f"\n(b) PPO wall time, {args.ppo_steps} steps, 4 envs, torch 1 thread")
    g = ppo_wall(GRID, args.ppo_steps)
    print(f"GridRoad-v0   {g:8.1f} s  ({args.ppo_steps / g:,.0f} steps/s)")
    if not args.no_ppo_peer:
        f = ppo_wall(LAKE, args.ppo_steps)
        print(f"FrozenLake-v1 {f:8.1f} s  ({args.ppo_steps / f:,.0f} steps/s)   GridRoad/FrozenLake time ratio "
              f"{g / f:.2f}")
    benchjson.row("rl.ppo.grid", f"SB3 PPO {args.ppo_steps:,} steps on GridRoad-v0, 4 envs, wall", g, "s",
                  peer=None if args.no_ppo_peer else f, peer_name="FrozenLake-v1 PPO", better="lower")


if __name__ == "__main__":
    benchjson.run(main)
