"""Helpers of the study tests: a throwaway PostgreSQL server on loopback, and a scripted participant.

:func:`postgres_server` runs ``initdb`` in a temporary folder and starts ``postgres`` on 127.0.0.1 at a
free port, as the ``postgres`` system user when the tests run as root (CI does: PostgreSQL refuses to
run as root), with durability off (a test database).  It yields a URL prefix; :func:`new_database`
creates one database per test on it.
"""
from __future__ import annotations

import glob
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from contextlib import contextmanager
from pathlib import Path

QUIZ_OK = {"collide": "crash", "arrive": "30", "step": "1"}
SURVEY_OK = {"aggressively": 2, "generously": 6, "wisely": 5, "predictable": 4, "computer": 3,
             "drivinglicense": "valid"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def postgres_bin() -> Path | None:
    for cand in sorted(glob.glob("/usr/lib/postgresql/*/bin"), reverse=True):
        if os.path.exists(os.path.join(cand, "initdb")):
            return Path(cand)
    w = shutil.which("initdb")
    return Path(w).parent if w else None


@contextmanager
def postgres_server():
    """Yield ``postgresql://study@127.0.0.1:PORT``; raise RuntimeError with the reason if it cannot start."""
    bindir = postgres_bin()
    if bindir is None:
        raise RuntimeError("PostgreSQL is not installed (Debian package postgresql: `make test` installs it)")
    root = os.geteuid() == 0
    runas: list[str] = []
    tmp = Path(tempfile.mkdtemp(prefix="nr-pg-"))
    if root:
        try:
            user = pwd.getpwnam("postgres")
        except KeyError:
            raise RuntimeError("running as root and there is no 'postgres' user to run the server") from None
        os.chown(tmp, user.pw_uid, user.pw_gid)
        runas = ["runuser", "-u", "postgres", "--"]
    data, port = tmp / "data", free_port()

    def run(*args, check=True):
        return subprocess.run(runas + [str(a) for a in args], capture_output=True, text=True, check=check,
                              timeout=60)
    try:
        run(bindir / "initdb", "-D", data, "-U", "study", "-A", "trust", "-E", "UTF8", "--no-sync")
        opts = (f"-c listen_addresses=127.0.0.1 -p {port} -k {tmp} -c fsync=off -c synchronous_commit=off "
                "-c full_page_writes=off -c max_connections=200 -c shared_buffers=32MB")
        run(bindir / "pg_ctl", "-D", data, "-o", opts, "-l", tmp / "log", "-w", "-t", "30", "start")
    except subprocess.CalledProcessError as e:
        log = (tmp / "log").read_text() if (tmp / "log").exists() else ""
        shutil.rmtree(tmp, ignore_errors=True)
        raise RuntimeError(f"PostgreSQL did not start: {e.stderr.strip() or e.stdout.strip()} {log[-500:]}") from None
    try:
        yield f"postgresql://study@127.0.0.1:{port}"
    finally:
        run(bindir / "pg_ctl", "-D", data, "-m", "immediate", "-w", "stop", check=False)
        shutil.rmtree(tmp, ignore_errors=True)


_COUNTER = [0]


def new_database(server_url: str) -> str:
    import psycopg

    _COUNTER[0] += 1
    name = f"study_{os.getpid()}_{_COUNTER[0]}"
    with psycopg.connect(server_url + "/postgres", autocommit=True) as c:
        c.execute(f"CREATE DATABASE {name}")
    return f"{server_url}/{name}"


class Participant:
    """One scripted participant talking to the API through a test client (or several: ``clients``
    alternates requests between apps, as two server workers would serve them)."""

    def __init__(self, clients, pid: str | None = None):
        self.clients = clients if isinstance(clients, (list, tuple)) else [clients]
        self.k = 0
        self.pid = pid
        self.token = None
        self.game = None

    @property
    def client(self):
        c = self.clients[self.k % len(self.clients)]
        self.k += 1
        return c

    @property
    def headers(self):
        return {"X-Study-Token": self.token}

    def join(self):
        r = self.client.post("/api/participants", json={"pid": self.pid, "consent": True})
        assert r.status_code == 200, r.text
        self.token = r.json()["token"]
        return r.json()

    def ready(self):
        """Join, read the instructions, pass the quiz, start the game."""
        self.join()
        assert self.client.post("/api/me/instructions", headers=self.headers).status_code == 200
        r = self.client.post("/api/me/quiz", headers=self.headers, json={"answers": QUIZ_OK})
        if r.status_code != 409:            # 409: a study without quiz
            assert r.json()["passed"], r.text
        return self.start()

    def start(self):
        r = self.client.post("/api/me/game", headers=self.headers)
        assert r.status_code == 200, r.text
        self.game = r.json()
        return self.game

    def move(self, action: str, t: int | None = None, **kw):
        t = self.game["t"] if t is None else t
        return self.client.post(f"/api/games/{self.game['game']}/moves", headers=self.headers,
                                json={"t": t, "action": action, **kw})

    def step(self, action: str):
        r = self.move(action)
        assert r.status_code == 200, r.text
        self.game = r.json()
        return self.game

    def play(self, chooser=None, max_moves: int = 60):
        """Play to the end; ``chooser(state) -> label`` (default: drive on when legal, else stay)."""
        chooser = chooser or (lambda s: "right" if "right" in s["legal"] else "stay")
        for _ in range(max_moves):
            if self.game["over"]:
                break
            self.step(chooser(self.game))
        return self.game

    def survey(self, answers=None):
        return self.client.post("/api/me/survey", headers=self.headers, json=answers or SURVEY_OK)
