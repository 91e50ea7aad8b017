"""Benchmark of the data layer: batched log validation and table lookup vs the one-at-a-time way.

1. Validating N simulated games: one game at a time through ``check_log`` (how a plain reader does
   it) vs all at once with ``check_logs`` (what ``read_dataset`` / ``read_export`` do).
2. Acting in B games with a study table: the study's way (build the key string, look it up in the
   dict) vs :class:`TablePolicy` (one fancy-index into a dense array).

Run: .venv/bin/python scripts/bench_data.py [N] [--json [PATH]]   (rows ``data.*``, see scripts/benchjson.py)
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from narrow_road.agents.table import TablePolicy, study_velocity_states, table_from_policy
from narrow_road.data.validate import check_log, check_logs
from narrow_road.grid.rules import AGENT, HUMAN, RUNNING, GridConfig, advance, initial_state
from narrow_road.grid.states import table_key
from narrow_road.policy import Observation, Policy

import benchjson


def simulate(cfg, B, rng):
    """B random legal games, recorded as logs."""
    s = initial_state(cfg, B)
    cells, acts = [], []
    legal_a, legal_h = cfg.legal[AGENT], cfg.legal[HUMAN]
    while (s.outcome == RUNNING).any():
        la, lh = legal_a[s.agent], legal_h[s.human]
        a = np.array([rng.choice(np.flatnonzero(r)) for r in la])
        a = np.where(s.agent_home, 1, a)
        h = np.array([rng.choice(np.flatnonzero(r)) for r in lh])
        cells.append((s.agent.copy(), s.human.copy(), s.outcome == RUNNING))
        acts.append((a, h))
        s = advance(cfg, s, a, h)
    logs = []
    for b in range(B):
        T = sum(bool(c[2][b]) for c in cells)
        logs.append(tuple(np.array(x) for x in (
            [c[0][b] for c in cells[:T]], [c[1][b] for c in cells[:T]],
            [x[0][b] for x in acts[:T]], [x[1][b] for x in acts[:T]])))
    return logs


def timed(fn, repeat=3):
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main(N=2000):
    cfg = GridConfig(max_steps=40)
    rng = np.random.default_rng(0)
    logs = simulate(cfg, N, rng)
    t_old, r_old = timed(lambda: [check_log(cfg, *log)[1] for log in logs], repeat=1)
    t_new, (_, r_new) = timed(lambda: check_logs(cfg, logs))
    assert r_old == r_new
    print(f"validate {N} games: one at a time {t_old * 1e3:8.1f} ms | batched {t_new * 1e3:7.1f} ms | "
          f"ratio {t_old / t_new:6.1f}x")
    benchjson.row("data.validate", f"validate {N:,} games' logs, batched (check_logs)", t_new * 1e3, "ms",
                  peer=t_old * 1e3, peer_name="check_log one game at a time", better="lower")

    class Forward(Policy):
        def act(self, obs, rng):
            return np.where(obs.legal[:, 0], 0, 3)

    table = table_from_policy(Forward(), cfg)
    pol = TablePolicy(cfg, table)
    a, h, ap, hp = study_velocity_states(cfg)
    B = 100_000
    pick = rng.integers(len(a), size=B)
    obs = Observation(cfg, AGENT, a[pick], h[pick], ap[pick], hp[pick], np.zeros(B, int), np.ones(B, bool))
    labels = {"left": 0, "stay": 1, "down": 2, "up": 3}
    t_old, o_old = timed(lambda: np.array([labels[table[table_key(cfg, obs.me[i], obs.other[i], obs.me_prev[i],
                                                                  obs.other_prev[i])]] for i in range(B)]), 1)
    t_new, o_new = timed(lambda: pol.act(obs, None))
    assert (o_old == o_new).all()
    print(f"table act, {B} games:  key strings + dict {t_old * 1e3:8.1f} ms | TablePolicy {t_new * 1e3:7.2f} ms | "
          f"ratio {t_old / t_new:6.0f}x")
    benchjson.row("data.table-act", f"a study table's action in {B:,} games (TablePolicy)", t_new * 1e3, "ms",
                  peer=t_old * 1e3, peer_name="key strings + dict", better="lower")


def cli():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("N", nargs="?", type=int, default=2000, help="games to validate")
    benchjson.add_arguments(ap)      # --quick: the same sizes (every row takes a second or two)
    main(ap.parse_args().N)


if __name__ == "__main__":
    benchjson.run(cli)
