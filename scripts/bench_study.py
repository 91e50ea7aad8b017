"""Load test of the study server over loopback: many simulated participants playing at once.

Starts ``narrow-road study serve`` (one server process on SQLite; with ``--postgres`` also two workers
on a PostgreSQL server started on loopback for the run) and lets ``--participants`` simulated people play
at once.  Pacing (closed loop, like people): each participant sends its next request only when the answer
to the previous one has arrived, after a think time drawn uniformly from ``--think`` seconds (default
0.5-2 s) before every move and from ``--page-think`` before every page step
(consent, instructions, quiz, game start, survey; default 0.5-2 s, far quicker than people read, so a
heavier load than a real panel).  A participant consents, passes the quiz, plays a whole game (a legal
move at random, mostly driving on), answers the survey and starts over as a new participant until
``--seconds`` have passed; arrivals are spread over ``--ramp`` seconds.  ``--think 0,0 --page-think 0,0``
is the server's throughput with 200 connections that never pause.

Prints moves and requests per second while every participant plays (from the end of the arrivals to
the deadline), the p50 / p99 latency of a move request (client-measured: send to full answer),
the server's and the client's CPU per request, the machine load average, then exports the database and
checks that nothing was lost: every move a client got an answer for is in the export, every game replays
at 100%.  ``--baseline REV`` (default: ``a14344b``, the server before its hot path became raw DBAPI
statements) runs that commit's server under the same load in the same run and prints new / old ratios.

The client is a minimal HTTP/1.1 keep-alive client on asyncio (one connection per participant, uvloop
when installed): a general-purpose client (httpx) spent more CPU per request than the server and was
itself the bottleneck; ``client_cpu_ms_per_request`` shows what the client costs.
Bounded: loopback only, ``--seconds`` of load per server (default 15), then the servers are stopped.

    python scripts/bench_study.py                      # 200 participants, SQLite, one process, vs a14344b
    python scripts/bench_study.py --baseline none --postgres   # also two workers on PostgreSQL

``--json [PATH]`` writes the rows (``study.*``, see scripts/benchjson.py; each server's numbers in the rows'
``extra``); ``--quick`` is 8 seconds of load per server.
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
BASELINE = "a14344b"

import benchjson  # noqa: E402


# an old tree patches typer 0.29's flag help on import (cli.vocab.plain_flags); the venv's typer 0.28 lacks the
# patched method: mark the patch as done (it only changes --help's look)
OLD_PRELUDE = ("try:\n    from typer import core as _core\n    _core.TyperOption._narrow_road_plain_flags = True\n"
               "except ImportError:\n    pass\n")


def start_server(code_root: Path, db_url: str, port: int, workers: int, agents: list[str]) -> subprocess.Popen:
    prelude = "" if Path(code_root).resolve() == ROOT.resolve() else OLD_PRELUDE
    cmd = [sys.executable, "-c", prelude + "import sys; from narrow_road.cli import main; sys.argv[0] = 'narrow-road'; main()",
           "study", "serve", "--db", db_url, "--host", "127.0.0.1", "--port", str(port),
           "--workers", str(workers), "--admin-token", "bench"]
    for a in agents:
        cmd += ["--agent", a]
    env = dict(os.environ, PYTHONPATH=str(code_root))
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True, cwd=str(code_root))


class Closed(Exception):
    """The server closed the connection (a keep-alive timeout): reconnect and send again."""


class Conn:
    """One keep-alive HTTP/1.1 connection to 127.0.0.1:port (JSON in, JSON out; Content-Length bodies)."""

    def __init__(self, port: int):
        self.port = port
        self.reader = self.writer = None

    async def _open(self):
        self.reader, self.writer = await asyncio.open_connection("127.0.0.1", self.port)

    async def _once(self, method: str, path: str, body: bytes, token: str | None):
        if self.writer is None:
            await self._open()
        head = f"{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: {len(body)}\r\n"
        if body:
            head += "Content-Type: application/json\r\n"
        if token:
            head += f"X-Study-Token: {token}\r\n"
        self.writer.write(head.encode() + b"\r\n" + body)
        try:
            status_line = await self.reader.readline()
            if not status_line:
                raise Closed()
            status = int(status_line.split()[1])
            length = 0
            while True:
                line = await self.reader.readline()
                if line in (b"\r\n", b""):
                    break
                if line[:15].lower() == b"content-length:":
                    length = int(line[15:])
            data = await self.reader.readexactly(length) if length else b""
        except (ConnectionError, asyncio.IncompleteReadError):
            raise Closed() from None
        return status, data

    async def request(self, method: str, path: str, obj=None, token: str | None = None):
        body = b"" if obj is None else json.dumps(obj).encode()
        for attempt in range(3):           # a move is idempotent: the retry of a step gets the stored answer
            try:
                status, data = await self._once(method, path, body, token)
                return status, (json.loads(data) if data else None)
            except (Closed, ConnectionError):
                self.close()
                if attempt == 2:
                    raise
                await asyncio.sleep(0.05)

    def close(self):
        if self.writer is not None:
            self.writer.close()
        self.reader = self.writer = None


async def participant(port, rng, think, page_think, deadline, lat, games, errors, requests, delay=0.0):
    conn = Conn(port)
    await asyncio.sleep(delay)             # arrivals spread over --ramp seconds

    async def page(method, path, obj=None, token=None):
        await asyncio.sleep(rng.uniform(*page_think))
        status, out = await conn.request(method, path, obj, token)
        requests.append(time.perf_counter())
        if status != 200:
            errors.append(f"{path}: {status} {out}")
        return out
    try:
        while time.time() < deadline:
            r = await page("POST", "/api/participants", {"consent": True})
            if not r or "token" not in r:
                return
            tok = r["token"]
            await page("POST", "/api/me/instructions", token=tok)
            await page("POST", "/api/me/quiz", {"answers": QUIZ}, tok)
            g = await page("POST", "/api/me/game", token=tok)
            made = 0
            while not g["over"]:
                await asyncio.sleep(rng.uniform(*think))
                legal = g["legal"]
                p = np.array([4.0 if a == "right" else 1.0 for a in legal])
                action = legal[int(rng.choice(len(legal), p=p / p.sum()))]
                t0 = time.perf_counter()
                status, out = await conn.request("POST", f"/api/games/{g['game']}/moves",
                                                 {"t": g["t"], "action": action}, tok)
                t1 = time.perf_counter()
                lat.append((t1, t1 - t0))
                requests.append(t1)
                if status != 200:
                    errors.append(f"move: {status} {out}")
                    break
                g = out
                made += 1
            games[g["game"]] = (made, g["over"])
            if g["over"]:
                await page("POST", "/api/me/survey", SURVEY, tok)
    finally:
        conn.close()


async def wait_up(port: int, proc: subprocess.Popen, timeout: float = 90.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if proc.poll() is not None:
            raise RuntimeError(f"server exited: {proc.stderr.read().decode()[-800:]}")
        conn = Conn(port)
        try:
            if (await conn.request("GET", "/api/config"))[0] == 200:
                return
        except (OSError, Closed):        # not listening yet
            pass
        finally:
            conn.close()
        await asyncio.sleep(0.2)
    raise RuntimeError("server did not start in time")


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
    return {"games_in_export": len(entries), "lost": len(lost), "replayed": c["games"],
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


def run_one(label, code_root, db_url, workers, args, port):
    proc = start_server(code_root, db_url, port, workers, args.agent)
    try:
        async def go():
            await wait_up(port, proc)
            cpu0, ccpu0 = server_cpu(proc.pid), time.process_time()
            lat, games, errors, requests = [], {}, [], []
            deadline = time.time() + args.seconds
            rngs = np.random.default_rng(args.seed).spawn(args.participants)
            t0 = time.perf_counter()
            await asyncio.gather(*(participant(port, rngs[i], args.think, args.page_think, deadline, lat, games,
                                               errors, requests, args.ramp * i / args.participants)
                                   for i in range(args.participants)))
            return lat, games, errors, t0, requests, server_cpu(proc.pid) - cpu0, time.process_time() - ccpu0
        load0 = os.getloadavg()[0]
        lat, games, errors, t0, requests, cpu, ccpu = run_loop(go())
        load = max(load0, os.getloadavg()[0])
    finally:
        try:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=15)
        except ProcessLookupError:
            pass
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
    done = np.array([t for t, _ in lat]) - t0
    lat_ms = np.array([d for _, d in lat]) * 1000
    pct = (lambda q: float(np.percentile(lat_ms, q))) if len(lat) else (lambda q: float("nan"))
    # rates while every participant plays: from the end of the arrivals to the deadline
    lo, hi = min(args.ramp, args.seconds / 2), args.seconds
    steady = lambda ts: float(((ts >= lo) & (ts < hi)).sum() / (hi - lo))  # noqa: E731
    n_requests = len(requests)
    res = {"server": label, "participants": args.participants, "moves": len(lat), "moves_per_s": steady(done),
           "requests_per_s": steady(np.array(requests) - t0), "p50_ms": pct(50), "p99_ms": pct(99),
           "max_ms": float(lat_ms.max()) if len(lat) else float("nan"),
           "games": len(games), "finished": sum(1 for _, over in games.values() if over), "errors": len(errors),
           "requests": n_requests, "server_cpu_ms_per_request": 1000 * cpu / max(n_requests, 1),
           "client_cpu_ms_per_request": 1000 * ccpu / max(n_requests, 1), "load_avg_1min": load}
    res.update(check_export(db_url, games))
    if errors:
        res["first_error"] = errors[0][:200]
    return res


def run_loop(coro):
    try:
        import uvloop
        return uvloop.run(coro)
    except ImportError:
        return asyncio.run(coro)


def checkout(rev: str, tmp: Path) -> Path:
    """The package as it was at ``rev`` (git archive into a temporary folder)."""
    out = tmp / f"rev-{rev}"
    out.mkdir()
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "narrow_road", "policies"],
                             capture_output=True, check=False)
    if archive.returncode != 0:
        sys.exit(f"error: --baseline {rev}: {archive.stderr.decode().strip()}")
    subprocess.run(["tar", "-x", "-C", str(out)], input=archive.stdout, check=True)
    return out


def pair(s: str, name: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in s.split(","))
    except ValueError:
        sys.exit(f"error: {name} wants LO,HI seconds, got {s!r}")
    if not 0 <= lo <= hi:
        sys.exit(f"error: {name} wants 0 <= LO <= HI, got {s!r}")
    return lo, hi


def main():
    from _study_helpers import free_port, new_database, postgres_server

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--participants", type=int, default=200)
    ap.add_argument("--seconds", type=float, default=15.0, help="load duration per server (bounded)")
    ap.add_argument("--think", default="0.5,2.0", help="think time before each move, seconds (LO,HI)")
    ap.add_argument("--page-think", default="0.5,2.0", help="think time before each page step, seconds (LO,HI)")
    ap.add_argument("--agent", action="append", default=None, help="agent SPEC (repeatable; default careful, aggressive)")
    ap.add_argument("--ramp", type=float, default=5.0, help="participants arrive over this many seconds")
    ap.add_argument("--baseline", default=BASELINE, help="git revision whose server runs the same load first "
                                                          "('none': skip)")
    ap.add_argument("--postgres", action="store_true", help="also two workers on a loopback PostgreSQL")
    ap.add_argument("--seed", type=int, default=0)
    benchjson.add_arguments(ap)
    args = ap.parse_args()
    if args.quick:
        args.seconds = min(args.seconds, 8.0)
    args.agent = args.agent or ["careful", "aggressive"]
    args.think, args.page_think = pair(args.think, "--think"), pair(args.page_think, "--page-think")
    if not (1 <= args.participants <= 1000 and 0 < args.seconds <= 120):
        sys.exit("error: --participants 1..1000 and --seconds up to 120 (a bounded load test)")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        print(f"{args.participants} participants arriving over {args.ramp:g} s; each sends its next request when "
              f"the answer to the last one is in, after {args.think[0]:g}-{args.think[1]:g} s before a move and "
              f"{args.page_think[0]:g}-{args.page_think[1]:g} s before a page step; {args.seconds:g} s per server "
              f"...", file=sys.stderr)
        if args.baseline != "none":
            old = checkout(args.baseline, tmp)
            rows.append(run_one(f"sqlite 1 proc @{args.baseline}", old, f"sqlite:///{tmp}/old.db", 1, args, free_port()))
        rows.append(run_one("sqlite 1 proc (now)", ROOT, f"sqlite:///{tmp}/bench.db", 1, args, free_port()))
        if args.postgres:
            with postgres_server() as pg:
                rows.append(run_one("postgresql 2 workers", ROOT, new_database(pg), 2, args, free_port()))
    old = rows[0] if args.baseline != "none" else None
    for r in rows:
        if r is old:
            continue
        slug = "sqlite" if r["server"].startswith("sqlite") else "postgresql-2-workers"
        what = f"study server, {args.participants} participants, {r['server'].split(' (')[0]}"
        benchjson.row(f"study.{slug}.p99", what + ", move p99", r["p99_ms"], "ms", peer=old and old["p99_ms"],
                      peer_name=old and old["server"], better="lower", target="< 50", **r)
        benchjson.row(f"study.{slug}.cpu", what + ", server CPU per request", r["server_cpu_ms_per_request"],
                      "ms CPU/request", peer=old and old["server_cpu_ms_per_request"], peer_name=old and old["server"],
                      better="lower")
    cols = ["server", "moves", "moves_per_s", "requests_per_s", "p50_ms", "p99_ms", "max_ms", "games", "errors",
            "lost", "conformance", "server_cpu_ms_per_request", "client_cpu_ms_per_request", "load_avg_1min"]
    heads = ["server", "moves", "moves/s", "req/s", "p50 ms", "p99 ms", "max ms", "games", "errors", "lost",
             "replay", "srv cpu ms/req", "cli cpu ms/req", "load 1m"]
    w = [max(22, len(heads[0]))] + [max(7, len(h)) for h in heads[1:]]
    print(" | ".join(f"{h:>{k}}" for h, k in zip(heads, w)))
    for r in rows:
        print(" | ".join(f"{r[c]:>{k}.1f}" if isinstance(r[c], float) else f"{str(r[c]):>{k}}" for c, k in zip(cols, w)))
    if args.baseline != "none":
        o, n = rows[0], rows[1]
        print(f"now / @{args.baseline}: p50 {o['p50_ms'] / n['p50_ms']:.1f}x lower, p99 {o['p99_ms'] / n['p99_ms']:.1f}x "
              f"lower, moves/s {n['moves_per_s'] / o['moves_per_s']:.2f}x, server CPU per request "
              f"{o['server_cpu_ms_per_request'] / n['server_cpu_ms_per_request']:.1f}x less")
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} now (latency includes queueing "
          f"for CPU behind other work on the machine and behind the client itself)")
    for r in rows:
        ok = r["p99_ms"] < 50 and r["lost"] == 0 and r["errors"] == 0
        print(f"{r['server']}: p99 {r['p99_ms']:.1f} ms (target < 50), lost {r['lost']}, errors {r['errors']}: "
              f"{'OK' if ok else 'MISSED'}")


if __name__ == "__main__":
    benchjson.run(main)
