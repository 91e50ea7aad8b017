"""Load test of the study server over loopback: many simulated participants playing at once.

Starts ``narrow-road study serve`` (one server process on SQLite; with ``--postgres`` also two workers
on a PostgreSQL server started on loopback for the run, side by side) and lets ``--participants``
simulated people play at once: each consents, passes the quiz, plays a whole game (a legal move chosen
at random, mostly driving on, after a think time drawn from ``--think`` seconds), answers the survey,
and starts over as a new participant until ``--seconds`` have passed.  Prints moves per second and the
p50 / p99 latency of a move request, then exports the database and checks that nothing was lost:
every move a client got an answer for is in the export, every finished game replays at 100%.
Bounded: loopback only, ``--seconds`` of load per server (default 15), then the servers are stopped.

    python scripts/bench_study.py                      # 200 participants, SQLite, one process
    python scripts/bench_study.py --postgres --think 0.1,0.5   # 5x busier participants
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))

QUIZ = {"collide": "crash", "arrive": "30", "step": "1"}
SURVEY = {"aggressively": 3, "generously": 4, "wisely": 5, "predictable": 4, "computer": 5, "drivinglicense": "valid"}


def start_server(db_url: str, port: int, workers: int, agents: list[str]) -> subprocess.Popen:
    cmd = [sys.executable, "-c", "import sys; from narrow_road.cli import main; sys.argv[0] = 'narrow-road'; main()",
           "study", "serve", "--db", db_url, "--port", str(port),
           "--workers", str(workers), "--admin-token", "bench"]
    for a in agents:
        cmd += ["--agent", a]
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)


async def wait_up(client, base: str, proc: subprocess.Popen, timeout: float = 60.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if proc.poll() is not None:
            raise RuntimeError(f"server exited: {proc.stderr.read().decode()[-800:]}")
        try:
            if (await client.get(base + "/api/config")).status_code == 200:
                return
        except Exception:  # noqa: BLE001  (not listening yet)
            pass
        await asyncio.sleep(0.2)
    raise RuntimeError("server did not start in time")


class Retrying:
    """The client with one retry of a request whose connection the server closed (a move is
    idempotent: the retry of the same step gets the stored answer)."""

    def __init__(self, client):
        self.client = client

    async def post(self, url, **kw):
        import httpx

        for attempt in range(3):
            try:
                return await self.client.post(url, **kw)
            except (httpx.RemoteProtocolError, httpx.ConnectError, httpx.ReadError):
                if attempt == 2:
                    raise
                await asyncio.sleep(0.05)


async def participant(client, base, rng, think, deadline, lat, games, errors, requests, delay=0.0):
    client = Retrying(client)
    await asyncio.sleep(delay)             # arrivals spread over --ramp seconds
    while time.time() < deadline:
        requests[0] += 5          # consent, instructions, quiz, game, survey (+ the moves below)
        r = await client.post(base + "/api/participants", json={"consent": True})
        if r.status_code != 200:
            errors.append(r.text)
            return
        h = {"X-Study-Token": r.json()["token"]}
        await client.post(base + "/api/me/instructions", headers=h)
        await client.post(base + "/api/me/quiz", headers=h, json={"answers": QUIZ})
        g = (await client.post(base + "/api/me/game", headers=h)).json()
        made = 0
        while not g["over"]:
            await asyncio.sleep(rng.uniform(*think))
            legal = g["legal"]
            p = np.array([4.0 if a == "right" else 1.0 for a in legal])
            action = legal[int(rng.choice(len(legal), p=p / p.sum()))]
            t0 = time.perf_counter()
            r = await client.post(f"{base}/api/games/{g['game']}/moves", headers=h, json={"t": g["t"], "action": action})
            lat.append(time.perf_counter() - t0)
            requests[0] += 1
            if r.status_code != 200:
                errors.append(f"{r.status_code} {r.text}")
                break
            g = r.json()
            made += 1
        games[g["game"]] = (made, g["over"])
        if g["over"]:
            await client.post(base + "/api/me/survey", headers=h, json=SURVEY)


async def load(base: str, proc, participants: int, think, seconds: float, seed: int, ramp: float = 0.0):
    import httpx

    limits = httpx.Limits(max_connections=participants + 10, max_keepalive_connections=participants + 10)
    async with httpx.AsyncClient(limits=limits, timeout=30.0) as client:
        lat, games, errors, requests = [], {}, [], [0]
        deadline = time.time() + seconds
        rngs = np.random.default_rng(seed).spawn(participants)
        t0 = time.perf_counter()
        await asyncio.gather(*(participant(client, base, rngs[i], think, deadline, lat, games, errors, requests,
                                           ramp * i / participants) for i in range(participants)))
        wall = time.perf_counter() - t0
    return lat, games, errors, wall, requests


def check_export(db_url: str, games: dict) -> dict:
    from narrow_road.data.replay import replay
    from narrow_road.study.db import connect
    from narrow_road.study.export import build_export, export_dataset, game_key

    doc = build_export(connect(db_url, create=False), tables=False)
    entries = doc["all-games"]
    lost = [gid for gid, (made, _) in games.items()
            if len(entries.get(game_key(gid), {}).get("log", [None])) - 1 != made]
    rep = replay(export_dataset(doc))
    c = rep.conformance()
    return {"games_in_export": len(entries), "games_lost_or_short": len(lost), "replayed": c["games"],
            "conformance": min(c["human_score_rate"], c["agent_score_rate"]) if c["games"] else float("nan")}


def server_cpu(pgid: int) -> float:
    """CPU seconds (user + system) used so far by the server's processes (its process group)."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid:          # fields after the name: state, ppid, pgrp, ...
            total += (int(fields[11]) + int(fields[12])) / tick
    return total


def run_one(label, db_url, workers, args, port):
    proc = start_server(db_url, port, workers, args.agent)
    cpu0 = None
    try:
        async def go():
            nonlocal cpu0
            import httpx
            async with httpx.AsyncClient() as c:
                await wait_up(c, f"http://127.0.0.1:{port}", proc)
            cpu0 = server_cpu(proc.pid)
            return await load(f"http://127.0.0.1:{port}", proc, args.participants, args.think, args.seconds, args.seed,
                              args.ramp)
        lat, games, errors, wall, requests = asyncio.run(go())
        cpu = server_cpu(proc.pid) - cpu0
    finally:
        try:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=15)
        except ProcessLookupError:
            pass
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
    lat_ms = np.array(lat) * 1000
    res = {"server": label, "participants": args.participants, "moves": len(lat), "moves_per_s": len(lat) / wall,
           "p50_ms": float(np.percentile(lat_ms, 50)) if len(lat) else float("nan"),
           "p99_ms": float(np.percentile(lat_ms, 99)) if len(lat) else float("nan"),
           "max_ms": float(lat_ms.max()) if len(lat) else float("nan"),
           "games": len(games), "finished": sum(1 for _, over in games.values() if over), "errors": len(errors),
           "requests": requests[0], "server_cpu_ms_per_request": 1000 * cpu / max(requests[0], 1)}
    res.update(check_export(db_url, games))
    if errors:
        res["first_error"] = errors[0][:200]
    return res


def main():
    from _study_helpers import free_port, new_database, postgres_server

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--participants", type=int, default=200)
    ap.add_argument("--seconds", type=float, default=15.0, help="load duration per server (bounded)")
    ap.add_argument("--think", default="0.5,2.0", help="think time range per move, seconds (LO,HI; people: about 1 s)")
    ap.add_argument("--agent", action="append", default=None, help="agent SPEC (repeatable; default careful, aggressive)")
    ap.add_argument("--ramp", type=float, default=5.0, help="participants arrive over this many seconds")
    ap.add_argument("--postgres", action="store_true", help="also two workers on a loopback PostgreSQL")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    args.agent = args.agent or ["careful", "aggressive"]
    lo, hi = (float(x) for x in args.think.split(","))
    args.think = (lo, hi)
    if not (1 <= args.participants <= 1000 and 0 < args.seconds <= 120):
        sys.exit("error: --participants 1..1000 and --seconds up to 120 (a bounded load test)")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        print(f"{args.participants} participants arriving over {args.ramp:g} s, think {lo}-{hi} s, "
              f"{args.seconds:g} s per server ...", file=sys.stderr)
        rows.append(run_one("sqlite, 1 process", f"sqlite:///{tmp}/bench.db", 1, args, free_port()))
        if args.postgres:
            with postgres_server() as pg:
                rows.append(run_one("postgresql, 2 workers", new_database(pg), 2, args, free_port()))
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    cols = ["server", "moves", "moves_per_s", "p50_ms", "p99_ms", "max_ms", "games", "finished", "errors",
            "games_lost_or_short", "conformance", "server_cpu_ms_per_request"]
    print(" | ".join(f"{c:>12}" for c in cols))
    for r in rows:
        print(" | ".join(f"{r[c]:>12.1f}" if isinstance(r[c], float) else f"{str(r[c]):>12}" for c in cols))
    if len(rows) > 1:
        print(f"moves/s ratio {rows[1]['server']} / {rows[0]['server']}: {rows[1]['moves_per_s'] / rows[0]['moves_per_s']:.2f}")
    print(f"machine load average now: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (latency counts queueing for CPU)")
    for r in rows:
        ok = r["p99_ms"] < 50 and r["games_lost_or_short"] == 0 and r["errors"] == 0
        print(f"{r['server']}: p99 {r['p99_ms']:.1f} ms (target < 50), lost {r['games_lost_or_short']}: "
              f"{'OK' if ok else 'MISSED'}")


if __name__ == "__main__":
    main()
