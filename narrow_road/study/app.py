"""The study web app (Starlette): the participant's pages, the game API, the admin view.

A participant walks through ``/`` (consent and instructions, the comprehension quiz, the game, the
survey, the completion code); the page talks to the JSON API below, authenticated by the session token
it got at consent (header ``X-Study-Token``).  The server is the referee: it holds every game's state
in the database and advances it with the rules module (:mod:`narrow_road.study.referee`); the page only
asks.  Every request that would not be a legal next step - a move for a finished game, for another
participant's game, out of order, an illegal action, a forged token, a step before the quiz - gets a
4xx with ``{"error": "..."}`` and changes nothing.  Repeating the last move (a retry after a lost
response) returns the stored result again, so a step is idempotent.

API (all JSON):

* ``POST /api/participants {"pid": "...", "consent": true}`` -> ``{"token", "stage"}``
* ``GET /api/me`` -> stage (``instructions`` | ``quiz`` | ``game`` | ``survey`` | ``done``) and game state
* ``POST /api/me/instructions``; ``POST /api/me/quiz {"answers": {...}}`` -> ``{"passed", "wrong"}``
* ``POST /api/me/game`` -> the game (created on first call); ``GET /api/games/{id}``
* ``POST /api/games/{id}/moves {"t": 0, "action": "right", "timed_out": false}`` -> the new state
* ``POST /api/me/survey {"aggressively": 1..7, ..., "drivinglicense": "valid"}`` -> ``{"code"}``
* ``GET /admin?token=...`` (HTML) and ``GET /api/admin/summary`` (header ``X-Admin-Token``)
"""
from __future__ import annotations

import hmac
import json
import secrets
import time
from dataclasses import dataclass, field

import numpy as np
from pydantic import BaseModel, ValidationError
from sqlalchemy import bindparam, func, insert, select, update
from sqlalchemy.engine import Engine
from starlette.applications import Starlette
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import HTMLResponse, Response
from starlette.routing import Route

from narrow_road.grid.rules import (
    AGENT, HUMAN, STAY, GridConfig, IllegalActionError, action_label, cell_name, parse_action,
)
from narrow_road.registry import make_agent
from narrow_road.study import db, pages
from narrow_road.study.questions import QUIZ, QUIZ_ANSWERS, SURVEY
from narrow_road.study.referee import (
    AgentError, AgentPool, legal_labels, outcome_name, play_move, start_row,
)

ASSIGN = ("balanced", "random")
LICENSES = ("valid", "invalid", "none")       # the study's values: valid, expired, no licence


@dataclass
class StudyConfig:
    """How a study runs: the agents and their assignment, the board, the storage, the pages."""

    agents: list[str]
    db_url: str = "sqlite:///study.db"
    assign: str = "balanced"
    n: int = 6
    bays: tuple[int, ...] | None = None
    max_steps: int = 50
    quiz: bool = True
    move_seconds: float | None = None          # per-move time limit (None: none)
    grace_seconds: float = 2.0                 # network slack on the time limit
    keep_pid: bool = False                     # store the panel id as given (default: salted hash only)
    admin_token: str | None = None
    seed: int | None = None                    # agent seeds and random assignment; None: fresh
    sqlite_sync: str = "normal"
    title: str = "The single track road game"
    policies: dict = field(default_factory=dict, repr=False)   # prebuilt policies (tests)

    @property
    def grid(self) -> GridConfig:
        return GridConfig(n=self.n, bays=self.bays, max_steps=self.max_steps)


# the participant API's statements, built once (compiled per engine by :class:`db.Raw`): a move is one
# SELECT (my game by my token), one UPDATE (guarded by the step), one INSERT
_P, _G, _M = db.participants, db.games, db.moves


def _set(table, *cols):
    return {c: bindparam(c, type_=table.c[c].type) for c in cols}


_GAME_STATE = ("agent_cell", "human_cell", "agent_prev", "human_prev", "steps", "agent_score", "human_score",
               "agent_home", "agent_home_t", "outcome")
STATEMENTS = {
    "participant": select(_P).where(_P.c.token_hash == bindparam("th")),
    "participant_by_pid": select(_P).where(_P.c.pid_hash == bindparam("ph")),
    "new_token": update(_P).where(_P.c.id == bindparam("b_id")).values(_set(_P, "token_hash")),
    "add_participant": insert(_P).values(_set(_P, "pid_hash", "pid_raw", "token_hash", "agent", "created_at",
                                              "instructions_read", "quiz_attempts")),
    "read_instructions": update(_P).where(_P.c.id == bindparam("b_id")).values(instructions_read=True),
    "quiz_answers": update(_P).where(_P.c.id == bindparam("b_id")).values(
        _set(_P, "quiz_attempts", "quiz_passed", "quiz")),
    "survey_answers": update(_P).where(_P.c.id == bindparam("b_id")).values(
        _set(_P, "survey", "drivinglicense", "completed_at", "completion_code")),
    "finished_per_agent": select(_G.c.agent, func.count()).where(_G.c.outcome != 0).group_by(_G.c.agent),
    "assigned_per_agent": select(_P.c.agent, func.count()).group_by(_P.c.agent),
    "game_of": select(_G).where(_G.c.participant_id == bindparam("pid")),
    "game": select(_G).where(_G.c.id == bindparam("gid")),
    "own_game": (select(_G).join(_P, _P.c.id == _G.c.participant_id)
                 .where(_G.c.id == bindparam("gid"), _P.c.token_hash == bindparam("th"))),
    "own_game_locked": (select(_G).join(_P, _P.c.id == _G.c.participant_id)
                        .where(_G.c.id == bindparam("gid"), _P.c.token_hash == bindparam("th"))
                        .with_for_update(of=_G)),
    "add_game": insert(_G).values(_set(_G, *(c.name for c in _G.c if c.name != "id"))),
    "move_at": select(_M).where(_M.c.game_id == bindparam("gid"), _M.c.t == bindparam("t")),
    "history": (select(_M.c.agent_cell, _M.c.human_cell, _M.c.agent_action)
                .where(_M.c.game_id == bindparam("gid")).order_by(_M.c.t)),
    "step_game": update(_G).where(_G.c.id == bindparam("b_id"), _G.c.steps == bindparam("b_steps")).values(
        _set(_G, *_GAME_STATE, "last_move_at", "finished_at")),
    "add_move": insert(_M).values(_set(_M, *(c.name for c in _M.c))),
}


class StudyError(Exception):
    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status, self.message = status, message


class ParticipantIn(BaseModel):
    pid: str | None = None
    consent: bool = False


class QuizIn(BaseModel):
    answers: dict[str, str]


class MoveIn(BaseModel):
    t: int
    action: str
    timed_out: bool = False


class SurveyIn(BaseModel):
    aggressively: int | None = None
    generously: int | None = None
    wisely: int | None = None
    predictable: int | None = None
    computer: int | None = None
    drivinglicense: str | None = None


# ---- the state a page sees --------------------------------------------------------------------

def _game_view(cfg: GridConfig, g, last=None, *, reveal_agent: bool = False, repeat: bool = False) -> dict:
    over = int(g["outcome"]) != 0
    v = {"game": int(g["id"]), "t": int(g["steps"]), "over": over, "outcome": outcome_name(g["outcome"]),
         "you": cell_name(cfg, int(g["human_cell"])), "agent": cell_name(cfg, int(g["agent_cell"])),
         "you_prev": cell_name(cfg, int(g["human_prev"])), "agent_prev": cell_name(cfg, int(g["agent_prev"])),
         "score": float(g["human_score"]), "legal": [] if over else legal_labels(cfg, int(g["human_cell"])),
         "agent_parked": bool(g["agent_home"]), "move_seconds": g["move_seconds"]}
    if over or reveal_agent:
        v["agent_score"] = float(g["agent_score"])
    if last is not None:
        v["last"] = {"t": int(last["t"]),
                     "you": {"from": cell_name(cfg, int(last["human_cell"])),
                             "action": action_label(HUMAN, int(last["human_action"]))},
                     "agent": {"from": cell_name(cfg, int(last["agent_cell"])),
                               "action": action_label(AGENT, int(last["agent_action"]))},
                     "timed_out": bool(last["timed_out"])}
    if repeat:
        v["repeat"] = True
    return v


def _stage(p, g, quiz: bool) -> str:
    if p["completed_at"] is not None:
        return "done"
    if not p["instructions_read"]:
        return "instructions"
    if quiz and not p["quiz_passed"]:
        return "quiz"
    if g is None or int(g["outcome"]) == 0:
        return "game"
    return "survey"


class Study:
    """The study's logic over one database engine; :func:`create_app` wraps it in routes."""

    def __init__(self, config: StudyConfig, engine: Engine | None = None):

        if not config.agents:
            raise ValueError("a study needs at least one --agent")
        if config.assign not in ASSIGN:
            raise ValueError(f"--assign must be one of {', '.join(ASSIGN)}, got {config.assign!r}")
        if config.move_seconds is not None and not config.move_seconds > 0:
            raise ValueError(f"--move-seconds must be > 0, got {config.move_seconds!r}")
        self.config = config
        self.cfg = config.grid
        policies = {a: config.policies.get(a) or make_agent(a, self.cfg) for a in dict.fromkeys(config.agents)}
        self.agents = AgentPool(self.cfg, policies)
        self.engine = engine or db.connect(config.db_url, sqlite_sync=config.sqlite_sync,
                                           background_checkpoints=True)
        path = db.sqlite_path(self.engine) if engine is None else None
        self.checkpointer = db.WalCheckpointer(path, self) if path else None
        self.raw = db.Raw(self.engine)
        self.q = {name: self.raw.compile(stmt) for name, stmt in STATEMENTS.items()}
        self.salt = db.get_meta(self.engine, "salt")
        self.admin_token = config.admin_token or secrets.token_urlsafe(18)
        self.rng = np.random.default_rng(config.seed)
        self.seed_base = int(np.random.default_rng(config.seed).integers(2**62))

    # -- participants --------------------------------------------------------------------------
    def _participant(self, c: db.Tx, token: str | None):
        if not token:
            raise StudyError(401, "no session token (header X-Study-Token): start at the consent page")
        p = c.one(self.q["participant"], th=db.token_hash(token))
        if p is None:
            raise StudyError(403, "unknown session token")
        return p

    def _game_of(self, c: db.Tx, pid: int):
        return c.one(self.q["game_of"], pid=pid)

    def _assign(self, c: db.Tx) -> str:
        agents = list(dict.fromkeys(self.config.agents))
        if self.config.assign == "random" or len(agents) == 1:
            return agents[int(self.rng.integers(len(agents)))]
        done = dict(c.all(self.q["finished_per_agent"]))
        assigned = dict(c.all(self.q["assigned_per_agent"]))
        key = [(done.get(a, 0), assigned.get(a, 0), i) for i, a in enumerate(agents)]
        return agents[min(key)[2]]

    def join(self, body: ParticipantIn) -> dict:
        if not body.consent:
            raise StudyError(400, "consent is required to take part (consent: true)")
        pid = (body.pid or "").strip() or None
        if pid is not None and len(pid) > 200:
            raise StudyError(400, "participant id is longer than 200 characters")
        token = secrets.token_urlsafe(24)
        pid_hash = db.hash_text(self.salt, pid) if pid else None
        with self.raw.begin() as c:
            if pid_hash is not None:
                old = c.one(self.q["participant_by_pid"], ph=pid_hash)
                if old is not None:
                    if old["completed_at"] is not None:
                        raise StudyError(409, "this participant id has already completed the study")
                    # coming back (a new tab): resume where they were; the old session token ends
                    c.run(self.q["new_token"], b_id=old["id"], token_hash=db.token_hash(token))
                    return {"token": token, "stage": _stage(old, self._game_of(c, old["id"]), self.config.quiz),
                            "resumed": True}
            try:
                with c.savepoint():
                    c.run(self.q["add_participant"], pid_hash=pid_hash,
                          pid_raw=pid if self.config.keep_pid else None, token_hash=db.token_hash(token),
                          agent=self._assign(c), created_at=time.time(), instructions_read=False, quiz_attempts=0)
            except self.raw.IntegrityError:
                raise StudyError(409, "this participant id has just joined in another window") from None
        return {"token": token, "stage": "instructions", "resumed": False}

    def me(self, token) -> dict:
        with self.raw.read() as c:
            p = self._participant(c, token)
            g = self._game_of(c, p["id"])
            out = {"stage": _stage(p, g, self.config.quiz), "quiz_attempts": p["quiz_attempts"]}
            if g is not None:
                out["game"] = _game_view(self.cfg, g, self._last_move(c, g))
            if p["completion_code"]:
                out["code"] = p["completion_code"]
        return out

    def instructions(self, token) -> dict:
        with self.raw.begin() as c:
            p = self._participant(c, token)
            c.run(self.q["read_instructions"], b_id=p["id"])
        return {"stage": "quiz" if self.config.quiz and not p["quiz_passed"] else "game"}

    def quiz(self, token, body: QuizIn) -> dict:
        if not self.config.quiz:
            raise StudyError(409, "this study has no quiz")
        unknown = sorted(set(body.answers) - set(QUIZ_ANSWERS))
        if unknown:
            raise StudyError(400, f"unknown quiz question(s): {', '.join(unknown)}")
        with self.raw.begin() as c:
            p = self._participant(c, token)
            if not p["instructions_read"]:
                raise StudyError(409, "read the instructions before the quiz")
            if p["quiz_passed"]:
                raise StudyError(409, "the quiz is already passed")
            wrong = [q for q, a in QUIZ_ANSWERS.items() if body.answers.get(q) != a]
            attempts = list(p["quiz"] or []) + [dict(body.answers)]
            c.run(self.q["quiz_answers"], b_id=p["id"], quiz_attempts=p["quiz_attempts"] + 1,
                  quiz_passed=not wrong, quiz=attempts)
        return {"passed": not wrong, "wrong": wrong, "attempts": len(attempts)}

    # -- the game ------------------------------------------------------------------------------
    def start_game(self, token) -> dict:
        with self.raw.begin() as c:
            p = self._participant(c, token)
            stage = _stage(p, None, self.config.quiz)
            if stage in ("instructions", "quiz"):
                raise StudyError(409, f"the game starts after the {stage}")
            g = self._game_of(c, p["id"])
            if g is None:
                now = time.time()
                seed = (self.seed_base + p["id"] * 1_000_003) % (2**62) if self.config.seed is not None \
                    else secrets.randbits(62)
                try:
                    with c.savepoint():
                        c.run(self.q["add_game"], participant_id=p["id"], agent=p["agent"], n=self.cfg.n,
                              bays=list(self.cfg.bays) if self.cfg.bays is not None else None, seed=seed,
                              move_seconds=self.config.move_seconds, created_at=now, last_move_at=now,
                              finished_at=None, **start_row(self.cfg))
                except self.raw.IntegrityError:       # the same participant's other request created it
                    pass
                g = self._game_of(c, p["id"])
            return _game_view(self.cfg, g, self._last_move(c, g))

    def _last_move(self, c: db.Tx, g):
        if int(g["steps"]) == 0:
            return None
        return c.one(self.q["move_at"], gid=g["id"], t=g["steps"] - 1)

    def _own_game(self, c: db.Tx, token, game_id: int, lock: bool = False):
        if token:                    # the common case in one query: my game, by my token
            g = c.one(self.q["own_game_locked" if lock else "own_game"], gid=game_id, th=db.token_hash(token))
            if g is not None:
                return g
        p = self._participant(c, token)     # else say why: no token, unknown token, no game, not yours
        g = c.one(self.q["game"], gid=game_id)
        if g is None:
            raise StudyError(404, f"no game {game_id}")
        if g["participant_id"] != p["id"]:
            raise StudyError(403, f"game {game_id} is another participant's game")
        return g

    def game(self, token, game_id: int) -> dict:
        with self.raw.read() as c:
            g = self._own_game(c, token, game_id)
            return _game_view(self.cfg, g, self._last_move(c, g))

    def move(self, token, game_id: int, body: MoveIn) -> dict:
        try:
            requested = parse_action(HUMAN, body.action)
        except ValueError as e:
            raise StudyError(400, str(e)) from None
        for attempt in range(3):
            try:
                return self._move(token, game_id, body, requested)
            except _Raced:
                continue
        raise StudyError(409, "the game changed while this move was made; reload it")

    def _move(self, token, game_id: int, body: MoveIn, requested: int) -> dict:
        cfg = self.cfg
        with self.raw.begin() as c:
            g = self._own_game(c, token, game_id, lock=True)
            steps = int(g["steps"])
            if steps > 0 and body.t == steps - 1:        # a retry of the last move: same answer
                last = self._last_move(c, g)
                if last is not None and int(last["requested"]) == requested:
                    return _game_view(cfg, g, last, repeat=True)
                raise StudyError(409, f"move {body.t} was already made (as "
                                      f"{action_label(HUMAN, int(last['requested']))}); the game is at move {steps}")
            if int(g["outcome"]) != 0:
                raise StudyError(409, f"game {game_id} is over ({outcome_name(g['outcome'])}); no more moves")
            if body.t != steps:
                raise StudyError(409, f"out of order: move {body.t} sent, the game is at move {steps}")
            if not cfg.legal[HUMAN, int(g["human_cell"]), requested]:
                raise StudyError(400, f"illegal move: cannot {body.action} from "
                                      f"{cell_name(cfg, int(g['human_cell']))} (legal: "
                                      f"{', '.join(legal_labels(cfg, int(g['human_cell'])))})")
            now = time.time()
            limit = g["move_seconds"]
            timed_out = bool(limit) and (body.timed_out or now - g["last_move_at"] > limit + self.config.grace_seconds)
            human = STAY if timed_out else requested

            def history():
                return [tuple(map(int, r)) for r in c.all(self.q["history"], gid=game_id)]
            try:
                agent = self.agents.action(int(g["id"]), g["agent"], int(g["seed"]), history, g)
                new = play_move(cfg, g, agent, human)
            except (AgentError, IllegalActionError) as e:
                raise StudyError(500, f"agent error: {e}") from None
            new["finished_at"] = now if int(new["outcome"]) != 0 else None
            if c.run(self.q["step_game"], b_id=game_id, b_steps=steps, last_move_at=now, **new) != 1:
                raise _Raced()
            move = dict(game_id=game_id, t=steps, agent_cell=int(g["agent_cell"]), human_cell=int(g["human_cell"]),
                        agent_action=agent, human_action=human, requested=requested, timed_out=timed_out,
                        at=now, think_ms=1000.0 * (now - g["last_move_at"]))
            c.run(self.q["add_move"], **move)
        if int(new["outcome"]) != 0:
            self.agents.finish(game_id)
        return _game_view(cfg, g | new, move)

    # -- the survey ----------------------------------------------------------------------------
    def survey(self, token, body: SurveyIn) -> dict:
        answers = {}
        for key, _ in SURVEY:
            v = getattr(body, key)
            if v is None:
                continue
            if not 1 <= v <= 7:
                raise StudyError(400, f"survey answer {key} must be 1..7, got {v}")
            answers[f"{key}_value"] = v
        if body.drivinglicense is not None and body.drivinglicense not in LICENSES:
            raise StudyError(400, f"drivinglicense must be one of {', '.join(LICENSES)}, got {body.drivinglicense!r}")
        with self.raw.begin() as c:
            p = self._participant(c, token)
            if p["completed_at"] is not None:
                raise StudyError(409, "the survey is already submitted")
            g = self._game_of(c, p["id"])
            if g is None or int(g["outcome"]) == 0:
                raise StudyError(409, "the survey comes after the game is over")
            code = secrets.token_hex(4).upper()
            c.run(self.q["survey_answers"], b_id=p["id"], survey=answers, drivinglicense=body.drivinglicense,
                  completed_at=time.time(), completion_code=code)
        return {"code": code, "stage": "done"}

    # -- admin ---------------------------------------------------------------------------------
    def check_admin(self, token: str | None) -> None:
        if not token:
            raise StudyError(401, "admin token required (header X-Admin-Token or ?token=)")
        if not hmac.compare_digest(token.encode(), self.admin_token.encode()):
            raise StudyError(403, "wrong admin token")

    def summary(self) -> dict:
        with self.engine.connect() as c:
            parts = c.execute(select(db.participants.c.agent, db.participants.c.completed_at)).all()
            gs = c.execute(select(db.games.c.agent, db.games.c.outcome, db.games.c.steps,
                                  db.games.c.agent_score, db.games.c.human_score)).all()
            n_moves = c.execute(select(func.count()).select_from(db.moves)).scalar_one()
        rows = []
        for a in dict.fromkeys(self.config.agents + sorted({p[0] for p in parts} - set(self.config.agents))):
            mine = [g for g in gs if g[0] == a]
            fin = [g for g in mine if g[1] != 0]
            pa = [p for p in parts if p[0] == a]
            rows.append({
                "agent": a, "participants": len(pa), "games_started": len(mine), "games_finished": len(fin),
                "partial": sum(1 for g in mine if g[1] == 0 and g[2] > 0),
                "completed": sum(1 for p in pa if p[1] is not None),
                "completion_rate": (sum(1 for p in pa if p[1] is not None) / len(pa)) if pa else None,
                "mean_agent_score": float(np.mean([g[3] for g in fin])) if fin else None,
                "mean_human_score": float(np.mean([g[4] for g in fin])) if fin else None,
                "collisions": sum(1 for g in fin if outcome_name(g[1]) == "collision"),
            })
        return {"agents": rows, "participants": len(parts), "moves": int(n_moves),
                "completed": sum(1 for p in parts if p[1] is not None)}


class _Raced(Exception):
    """Another worker made this game's move between our read and our write."""


def create_app(config: StudyConfig, engine: Engine | None = None) -> Starlette:
    """The ASGI app of one study (one per worker process): plain Starlette routes.

    The handlers are ``async`` and call the study's (synchronous, sub-millisecond) database work
    directly on the event loop: on SQLite one process writes one transaction at a time anyway, and
    handing each request to a thread pool cost more than the whole move (measured in-process: 2.3 ms
    per request in the pool against 0.7 ms on the loop).  FastAPI's dependency injection and response
    encoding were another 0.5-1 ms a request; the bodies are validated with the same pydantic models.
    """

    study = Study(config, engine)
    public = _json({"n": study.cfg.n, "bays": list(study.cfg.bays) if study.cfg.bays else None,
                    "quiz": config.quiz, "move_seconds": config.move_seconds, "max_steps": study.cfg.max_steps,
                    "survey": [{"key": k, "text": t} for k, t in SURVEY],
                    "quiz_questions": [{"key": k, "text": t, "options": [{"key": o, "text": ot} for o, ot in opts]}
                                       for k, t, opts in QUIZ] if config.quiz else []})
    page = pages.participant_page(config, study.cfg)

    def token(request: Request) -> str | None:
        return request.headers.get("x-study-token")

    async def body(request: Request, model: type[BaseModel]):
        raw = await request.body()
        try:
            return model.model_validate_json(raw or b"{}")
        except ValidationError as e:
            parts = []
            for err in e.errors():
                loc = ".".join(str(x) for x in err.get("loc", ())) or "request"
                parts.append(f"{loc}: {err.get('msg', 'invalid')}")
            raise StudyError(422, "bad request: " + "; ".join(parts)) from None

    def game_id(request: Request) -> int:
        return request.path_params["game_id"]

    async def index(request):
        return HTMLResponse(page)

    async def public_config(request):
        return Response(public, media_type=JSON)

    async def join(request):
        return _reply(study.join(await body(request, ParticipantIn)))

    async def me(request):
        return _reply(study.me(token(request)))

    async def instructions(request):
        return _reply(study.instructions(token(request)))

    async def quiz(request):
        return _reply(study.quiz(token(request), await body(request, QuizIn)))

    async def start_game(request):
        return _reply(study.start_game(token(request)))

    async def game(request):
        return _reply(study.game(token(request), game_id(request)))

    async def move(request):
        return _reply(study.move(token(request), game_id(request), await body(request, MoveIn)))

    async def survey(request):
        return _reply(study.survey(token(request), await body(request, SurveyIn)))

    async def admin_summary(request):
        study.check_admin(request.headers.get("x-admin-token"))
        return _reply(study.summary())

    async def admin(request):
        study.check_admin(request.query_params.get("token") or request.headers.get("x-admin-token"))
        return HTMLResponse(pages.admin_page(config, study.summary()))

    async def study_error(_request, e: StudyError):
        return Response(_json({"error": e.message}), status_code=e.status, media_type=JSON)

    async def http_error(_request, e: HTTPException):
        return Response(_json({"error": e.detail}), status_code=e.status_code, media_type=JSON)

    routes = [
        Route("/", index), Route("/api/config", public_config),
        Route("/api/participants", join, methods=["POST"]),
        Route("/api/me", me), Route("/api/me/instructions", instructions, methods=["POST"]),
        Route("/api/me/quiz", quiz, methods=["POST"]), Route("/api/me/game", start_game, methods=["POST"]),
        Route("/api/games/{game_id:int}", game), Route("/api/games/{game_id:int}/moves", move, methods=["POST"]),
        Route("/api/me/survey", survey, methods=["POST"]),
        Route("/api/admin/summary", admin_summary), Route("/admin", admin),
    ]
    app = Starlette(routes=routes, exception_handlers={StudyError: study_error, HTTPException: http_error})
    app.state.study = study
    return app


JSON = "application/json"


def _json(o) -> bytes:
    return json.dumps(o, separators=(",", ":")).encode()


def _reply(o) -> Response:
    return Response(_json(o), media_type=JSON)
