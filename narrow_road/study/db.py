"""The study's database: participants, games and moves, on any SQLAlchemy URL.

SQLite is the default (``sqlite:///study.db``: nothing to install); ``postgresql://...`` (psycopg 3)
serves several server workers from one database.  Every move is its own committed transaction, so a
participant who closes the tab leaves a partial game and a server crash loses at most the move in
flight.  SQLite runs in WAL mode with ``BEGIN IMMEDIATE`` write transactions (concurrent workers wait
for each other instead of failing), ``synchronous=NORMAL`` (a committed move survives a crash of the
server process; ``--sqlite-sync full`` also survives a power cut, at an fsync per move).

The participant API runs on :class:`Raw`: its statements are SQLAlchemy Core statements compiled once
to the dialect's SQL text and executed on raw DBAPI connections, because SQLAlchemy's per-execute
machinery cost several times the statement itself (on SQLite: about 2 ms of a 3 ms move, now 0.3 ms).
The admin view and the export use ordinary SQLAlchemy Core.

Tables (SQLAlchemy Core, portable types only; JSON as text):

* ``meta``: key/value (the participant-id salt, the schema version);
* ``participants``: one row per person: salted hash of the panel id, a hash of their session token,
  the agent assigned, instructions / quiz / survey answers, completion code;
* ``games``: the game's current state (cells, previous cells, scores, outcome) and its agent seed;
* ``moves``: one row per move, primary key ``(game_id, t)``: positions before the move, both actions,
  what the participant asked for, whether the move timed out, the participant's think time.
"""
from __future__ import annotations

import hashlib
import json
import secrets
from contextlib import contextmanager

from sqlalchemy import (
    JSON, BigInteger, Boolean, Column, Float, ForeignKey, Integer, MetaData, String, Table, Text,
    create_engine, event, select,
)
from sqlalchemy.engine import Engine
from sqlalchemy.sql import ClauseElement

SCHEMA_VERSION = "1"

metadata = MetaData()

meta = Table(
    "meta", metadata,
    Column("key", String(64), primary_key=True),
    Column("value", Text, nullable=False),
)

participants = Table(
    "participants", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("pid_hash", String(64), unique=True, nullable=True),
    Column("pid_raw", Text, nullable=True),           # only when the researcher asks (--keep-pid)
    Column("token_hash", String(64), unique=True, nullable=False),
    Column("agent", Text, nullable=False),
    Column("created_at", Float, nullable=False),
    Column("instructions_read", Boolean, nullable=False, default=False),
    Column("quiz_attempts", Integer, nullable=False, default=0),
    Column("quiz_passed", Boolean, nullable=True),
    Column("quiz", JSON, nullable=True),               # the answers of each attempt
    Column("survey", JSON, nullable=True),
    Column("drivinglicense", String(16), nullable=True),
    Column("completed_at", Float, nullable=True),
    Column("completion_code", String(32), nullable=True),
)

games = Table(
    "games", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("participant_id", Integer, ForeignKey("participants.id"), nullable=False, unique=True),
    Column("agent", Text, nullable=False),
    Column("n", Integer, nullable=False),
    Column("bays", JSON, nullable=True),
    Column("seed", BigInteger, nullable=False),
    Column("move_seconds", Float, nullable=True),
    Column("created_at", Float, nullable=False),
    Column("last_move_at", Float, nullable=False),     # when the current position was shown
    Column("finished_at", Float, nullable=True),
    Column("steps", Integer, nullable=False, default=0),
    Column("agent_cell", Integer, nullable=False),
    Column("human_cell", Integer, nullable=False),
    Column("agent_prev", Integer, nullable=False),
    Column("human_prev", Integer, nullable=False),
    Column("agent_score", Float, nullable=False, default=0.0),
    Column("human_score", Float, nullable=False, default=0.0),
    Column("agent_home", Boolean, nullable=False, default=False),
    Column("agent_home_t", Integer, nullable=False, default=-1),
    Column("outcome", Integer, nullable=False, default=0),
)

moves = Table(
    "moves", metadata,
    Column("game_id", Integer, ForeignKey("games.id"), primary_key=True),
    Column("t", Integer, primary_key=True),
    Column("agent_cell", Integer, nullable=False),
    Column("human_cell", Integer, nullable=False),
    Column("agent_action", Integer, nullable=False),
    Column("human_action", Integer, nullable=False),
    Column("requested", Integer, nullable=False),      # what the participant sent (== human_action
    Column("timed_out", Boolean, nullable=False),      # unless the move timed out: then STAY)
    Column("at", Float, nullable=False),
    Column("think_ms", Float, nullable=False),
)


class DatabaseError(ValueError):
    """A database URL that cannot be used; the message names the URL and the reason."""


def normalise_url(url: str) -> str:
    """``sqlite:///x.db`` as is; ``postgresql://`` / ``postgres://`` -> the psycopg 3 driver."""
    url = url.strip()
    for prefix in ("postgresql://", "postgres://"):
        if url.startswith(prefix):
            return "postgresql+psycopg://" + url[len(prefix):]
    return url


def _sqlite_pragmas(engine: Engine, sync: str, autocheckpoint: bool = True) -> None:
    @event.listens_for(engine, "connect")
    def _connect(dbapi_conn, _rec):
        dbapi_conn.isolation_level = None          # SQLAlchemy's begin event issues BEGIN below
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA busy_timeout=10000")
        cur.execute(f"PRAGMA synchronous={sync.upper()}")
        cur.execute("PRAGMA foreign_keys=ON")
        if not autocheckpoint:
            cur.execute("PRAGMA wal_autocheckpoint=0")
        cur.close()

    @event.listens_for(engine, "begin")
    def _begin(conn):
        conn.exec_driver_sql("BEGIN IMMEDIATE")


def connect(url: str, *, sqlite_sync: str = "normal", create: bool = True, background_checkpoints: bool = False
            ) -> Engine:
    """An engine on ``url`` with the tables created (``create``) and the salt in ``meta``.
    ``background_checkpoints`` (a server on a SQLite file): the engine's connections never checkpoint
    the WAL themselves; :class:`WalCheckpointer` does it from a thread (see there)."""
    if sqlite_sync not in ("normal", "full"):
        raise DatabaseError(f"sqlite sync must be 'normal' or 'full', got {sqlite_sync!r}")
    full = normalise_url(url)
    try:
        if full.startswith("sqlite"):
            engine = create_engine(full, connect_args={"check_same_thread": False, "timeout": 10})
            _sqlite_pragmas(engine, sqlite_sync, autocheckpoint=not background_checkpoints)
        else:
            engine = create_engine(full, pool_pre_ping=True, pool_size=10, max_overflow=20)
    except Exception as e:  # noqa: BLE001  (a malformed URL or a missing driver)
        raise DatabaseError(f"database {url!r}: {e}") from None
    try:
        if create:
            metadata.create_all(engine)
            _ensure_meta(engine)
        else:
            with engine.connect() as c:
                c.execute(select(meta.c.key).limit(1))
    except Exception as e:  # noqa: BLE001
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise DatabaseError(f"database {url!r}: {msg}") from None
    return engine


def _ensure_meta(engine: Engine) -> None:
    """Write the schema version and a random salt once (a second worker finds them)."""
    from sqlalchemy.exc import IntegrityError  # sqlalchemy is heavy to import: loaded only when used

    for key, value in (("schema", SCHEMA_VERSION), ("salt", secrets.token_hex(16))):
        try:
            with engine.begin() as c:
                if c.execute(select(meta.c.value).where(meta.c.key == key)).first() is None:
                    c.execute(meta.insert().values(key=key, value=value))
        except IntegrityError:      # another worker wrote it first
            pass


def get_meta(engine: Engine, key: str) -> str | None:
    with engine.connect() as c:
        row = c.execute(select(meta.c.value).where(meta.c.key == key)).first()
    return None if row is None else row[0]


def hash_text(salt: str, text: str) -> str:
    return hashlib.sha256((salt + "\x00" + text).encode("utf-8")).hexdigest()


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


class WalCheckpointer:
    """Checkpoints a SQLite database's write-ahead log from a daemon thread, once a second.

    With ``synchronous=NORMAL`` a commit only appends to the WAL; the one fsync is the checkpoint
    (copying the WAL into the database file), which SQLite otherwise runs inside the commit that
    crosses 1000 pages - a 20-35 ms stall of that request and of every request queued behind it on the
    event loop, measured on a busy disk.  Here it runs off the loop (the sqlite3 module releases the GIL),
    ``PASSIVE`` so it never blocks a writer.  Stops when ``owner`` is garbage collected or on ``stop()``."""

    def __init__(self, path: str, owner, every: float = 1.0):
        import threading
        import weakref

        self.path, self.every = path, every
        self.checkpoints = 0
        self._stop = threading.Event()
        weakref.finalize(owner, self._stop.set)
        self._thread = threading.Thread(target=self._run, name="wal-checkpoint", daemon=True)
        self._thread.start()

    def _run(self):
        import sqlite3

        con = sqlite3.connect(self.path, timeout=10, isolation_level=None, check_same_thread=False)
        try:
            while not self._stop.wait(self.every):
                try:
                    con.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchone()
                    self.checkpoints += 1
                except sqlite3.Error:       # busy or gone: the next round tries again
                    pass
        finally:
            con.close()

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=5)


def sqlite_path(engine: Engine) -> str | None:
    """The file of a SQLite engine (None: another database, or an in-memory one)."""
    if engine.dialect.name != "sqlite":
        return None
    path = engine.url.database
    return None if not path or path == ":memory:" or path.startswith("file::memory:") else path


# ---- the participant API's statements on raw DBAPI connections ----------------------------------

class Sql:
    """One statement compiled for a dialect: its SQL text, the order of its parameters (positional
    paramstyles), its JSON parameters and result columns (SQLite keeps JSON as text)."""

    __slots__ = ("text", "order", "json_params", "json_cols", "fixed")

    def __init__(self, stmt: ClauseElement, engine: Engine):
        c = stmt.compile(dialect=engine.dialect)
        self.text = c.string
        self.order = tuple(c.positiontup) if c.positional else None
        self.json_params = frozenset(k for k, b in c.binds.items() if isinstance(b.type, JSON))
        self.fixed = {k: b.value for k, b in c.binds.items() if not b.required}   # literals of the statement
        cols = getattr(stmt, "selected_columns", ())
        self.json_cols = frozenset(col.name for col in cols if isinstance(col.type, JSON))

    def params(self, kw: dict):
        if self.fixed:
            kw = {**self.fixed, **kw}
        for k in self.json_params:
            if kw.get(k) is not None:
                kw[k] = json.dumps(kw[k])
        return kw if self.order is None else tuple(kw[k] for k in self.order)


class Tx:
    """The statements of one transaction on one raw DBAPI cursor."""

    __slots__ = ("cur", "decode_json")

    def __init__(self, cur, decode_json: bool):
        self.cur, self.decode_json = cur, decode_json

    def run(self, sql: Sql, **kw) -> int:
        self.cur.execute(sql.text, sql.params(kw))
        return self.cur.rowcount

    def one(self, sql: Sql, **kw) -> dict | None:
        self.cur.execute(sql.text, sql.params(kw))
        row = self.cur.fetchone()
        if row is None:
            return None
        out = dict(zip([d[0] for d in self.cur.description], row))
        if self.decode_json:
            for k in sql.json_cols:
                if isinstance(out.get(k), str):
                    out[k] = json.loads(out[k])
        return out

    def all(self, sql: Sql, **kw) -> list[tuple]:
        self.cur.execute(sql.text, sql.params(kw))
        return self.cur.fetchall()

    def savepoint(self, name: str = "sp"):
        return _Savepoint(self.cur, name)


class _Savepoint:
    def __init__(self, cur, name):
        self.cur, self.name = cur, name

    def __enter__(self):
        self.cur.execute(f"SAVEPOINT {self.name}")

    def __exit__(self, exc_type, exc, tb):
        self.cur.execute(f"ROLLBACK TO SAVEPOINT {self.name}" if exc_type else f"RELEASE SAVEPOINT {self.name}")
        return False


class Raw:
    """Transactions on raw DBAPI connections of ``engine`` (its pool's connections, with its connect-time
    pragmas), kept in a free list between requests.  ``begin()`` is a write transaction (SQLite:
    ``BEGIN IMMEDIATE``, so concurrent writers queue instead of failing); ``read()`` a read."""

    def __init__(self, engine: Engine):
        self.engine = engine
        self.sqlite = engine.dialect.name == "sqlite"
        self.IntegrityError = engine.dialect.dbapi.IntegrityError
        self._errors = (engine.dialect.dbapi.Error,)
        self._free: list = []

    def compile(self, stmt: ClauseElement) -> Sql:
        return Sql(stmt, self.engine)

    @contextmanager
    def _tx(self, write: bool):
        conn = self._free.pop() if self._free else self.engine.raw_connection()
        cur = conn.cursor()
        healthy = True
        try:
            if self.sqlite:             # (psycopg opens its transaction at the first statement)
                cur.execute("BEGIN IMMEDIATE" if write else "BEGIN")
            yield Tx(cur, self.sqlite)
            conn.commit()
        except BaseException as e:
            try:
                conn.rollback()
            except self._errors:
                healthy = False
            if isinstance(e, self._errors) and not isinstance(e, self.IntegrityError):
                healthy = False          # a broken connection (e.g. the database restarted): not reused
            raise
        finally:
            cur.close()
            if healthy:
                self._free.append(conn)
            else:
                conn.invalidate()

    def begin(self):
        return self._tx(True)

    def read(self):
        return self._tx(False)
