"""The study's database: participants, games and moves, on any SQLAlchemy URL.

SQLite is the default (``sqlite:///study.db``: nothing to install); ``postgresql://...`` (psycopg 3)
serves several server workers from one database.  Every move is its own committed transaction, so a
participant who closes the tab leaves a partial game and a server crash loses at most the move in
flight.  SQLite runs in WAL mode with ``BEGIN IMMEDIATE`` write transactions (concurrent workers wait
for each other instead of failing), ``synchronous=NORMAL`` (a committed move survives a crash of the
server process; ``--sqlite-sync full`` also survives a power cut, at an fsync per move).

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
import secrets

from sqlalchemy import (
    JSON, BigInteger, Boolean, Column, Float, ForeignKey, Integer, MetaData, String, Table, Text,
    create_engine, event, select,
)
from sqlalchemy.engine import Engine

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


def _sqlite_pragmas(engine: Engine, sync: str) -> None:
    @event.listens_for(engine, "connect")
    def _connect(dbapi_conn, _rec):
        dbapi_conn.isolation_level = None          # SQLAlchemy's begin event issues BEGIN below
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA busy_timeout=10000")
        cur.execute(f"PRAGMA synchronous={sync.upper()}")
        cur.execute("PRAGMA foreign_keys=ON")
        cur.close()

    @event.listens_for(engine, "begin")
    def _begin(conn):
        conn.exec_driver_sql("BEGIN IMMEDIATE")


def connect(url: str, *, sqlite_sync: str = "normal", create: bool = True) -> Engine:
    """An engine on ``url`` with the tables created (``create``) and the salt in ``meta``."""
    if sqlite_sync not in ("normal", "full"):
        raise DatabaseError(f"sqlite sync must be 'normal' or 'full', got {sqlite_sync!r}")
    full = normalise_url(url)
    try:
        if full.startswith("sqlite"):
            engine = create_engine(full, connect_args={"check_same_thread": False, "timeout": 10})
            _sqlite_pragmas(engine, sqlite_sync)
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
    from sqlalchemy.exc import IntegrityError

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
