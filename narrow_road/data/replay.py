"""Replaying logged games through the rules: conformance of the rules with the study's web game.

:func:`replay` plays every scored game of a dataset through :func:`narrow_road.grid.rules.advance`
(all games at once, one batched step per move) and compares the replayed scores and outcome with the
logged ones.  Mismatches are explained, not assumed: a game whose agent score differs is checked for
a collision with a parked agent (``agent_home`` at the collision step) where the logged agent score
equals the logged human score - the web game logged the human's score for the agent there.

The per-behavior summary (n, mean agent / human score and welfare = agent + human) uses the logged
scores, i.e. what the study recorded; the replayed means are reported alongside.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from narrow_road.data.records import Dataset, Skipped
from narrow_road.data.validate import uncapped
from narrow_road.grid.rules import (
    COLLISION, OUTCOME_NAMES, RUNNING, STAY, GridConfig, advance, initial_state,
)

PARKED_REASON = ("collision with a parked agent: the web game logged the human's score as the "
                 "agent's score")


@dataclass
class GameReplay:
    game_id: str
    behavior: str | None
    steps: int
    outcome: str                 # replayed ('running' if the log ends before the game does)
    logged_outcome: str | None
    agent_score: float           # replayed
    human_score: float
    logged_agent: float
    logged_human: float
    agent_match: bool
    human_match: bool
    outcome_match: bool | None   # None: no logged outcome
    parked_collision: bool       # collided with an agent parked on its destination
    reason: str = ""             # why it does not match ("" when it does)

    @property
    def match(self) -> bool:
        return self.agent_match and self.human_match and self.outcome_match is not False


@dataclass
class BehaviorSummary:
    behavior: str
    n: int
    mean_agent: float
    mean_human: float
    mean_welfare: float
    mean_agent_replayed: float
    collisions: int


@dataclass
class ReplayReport:
    games: list[GameReplay]
    skipped: list[Skipped]
    unscored: list[str] = field(default_factory=list)   # kept records without a score, not replayed
    source: str = ""

    @property
    def n(self) -> int:
        return len(self.games)

    def count(self, attr: str) -> int:
        return sum(bool(getattr(g, attr)) for g in self.games)

    @property
    def with_logged_outcome(self) -> int:
        return sum(g.outcome_match is not None for g in self.games)

    def mismatches(self) -> list[GameReplay]:
        return [g for g in self.games if not g.match]

    def conformance(self) -> dict:
        n = self.n
        return {
            "games": n,
            "human_score": self.count("human_match"),
            "agent_score": self.count("agent_match"),
            "outcome": self.count("outcome_match"),
            "outcome_logged": self.with_logged_outcome,
            "human_score_rate": self.count("human_match") / n if n else float("nan"),
            "agent_score_rate": self.count("agent_match") / n if n else float("nan"),
            "outcome_rate": (self.count("outcome_match") / self.with_logged_outcome
                             if self.with_logged_outcome else float("nan")),
            "explained_mismatches": sum(1 for g in self.mismatches() if g.reason == PARKED_REASON),
        }

    def conformance_line(self) -> str:
        c = self.conformance()
        return (f"conformance: human score {c['human_score']}/{c['games']} "
                f"({100 * c['human_score_rate']:.1f}%), outcome {c['outcome']}/{c['outcome_logged']} "
                f"({100 * c['outcome_rate']:.1f}%), agent score {c['agent_score']}/{c['games']} "
                f"({100 * c['agent_score_rate']:.1f}%); {len(self.mismatches())} mismatches, "
                f"{c['explained_mismatches']} of them collisions with a parked agent")

    def by_behavior(self) -> list[BehaviorSummary]:
        out = []
        for b in sorted({g.behavior or "" for g in self.games}):
            gs = [g for g in self.games if (g.behavior or "") == b]
            la = np.array([g.logged_agent for g in gs])
            lh = np.array([g.logged_human for g in gs])
            ra = np.array([g.agent_score for g in gs])
            out.append(BehaviorSummary(b or "(none)", len(gs), float(la.mean()), float(lh.mean()),
                                       float((la + lh).mean()), float(ra.mean()),
                                       sum(g.outcome == "collision" for g in gs)))
        return out

    def to_dict(self) -> dict:
        return {
            "source": self.source,
            "conformance": self.conformance(),
            "games": [asdict(g) | {"match": g.match} for g in self.games],
            "skipped": [asdict(s) for s in self.skipped],
            "unscored": self.unscored,
            "by_behavior": [asdict(b) for b in self.by_behavior()],
        }


def _explain(g: GameReplay) -> str:
    if g.match:
        return ""
    if g.parked_collision and g.human_match and g.logged_agent == g.logged_human:
        return PARKED_REASON
    parts = []
    if not g.human_match:
        parts.append(f"human score {g.human_score:g} replayed vs {g.logged_human:g} logged")
    if not g.agent_match:
        parts.append(f"agent score {g.agent_score:g} replayed vs {g.logged_agent:g} logged")
    if g.outcome_match is False:
        parts.append(f"outcome {g.outcome} replayed vs {g.logged_outcome} logged")
    if g.outcome == "running":
        parts.append("the log ends before the game is over")
    return "unexplained: " + "; ".join(parts)


def replay(ds: Dataset, cfg: GridConfig | None = None) -> ReplayReport:
    """Replay every scored game of ``ds`` (all at once) and compare with the logged scores.

    Games are grouped by board (n, bays); ``cfg`` overrides the rewards (default: the record's
    board with the game's standard rewards).  Records without a score are listed as unscored.
    """
    scored = [g for g in ds.games if g.scored]
    rows: dict[int, GameReplay] = {}
    groups: dict[tuple, list[int]] = {}
    for i, g in enumerate(scored):
        groups.setdefault((g.n, g.bays), []).append(i)
    for (n, bays), idx in groups.items():
        c = uncapped(cfg.with_(n=n, bays=bays) if cfg else GridConfig(n=n, bays=bays))
        gs = [scored[i] for i in idx]
        B, T = len(gs), max(g.steps for g in gs)
        aa = np.full((B, T), STAY, np.int64)
        ha = np.full((B, T), STAY, np.int64)
        for b, g in enumerate(gs):
            aa[b, :g.steps], ha[b, :g.steps] = g.agent_actions, g.human_actions
        lens = np.array([g.steps for g in gs])
        s = initial_state(c, B)
        parked_crash = np.zeros(B, bool)
        for t in range(T):
            live = lens > t
            # a game whose log has ended is frozen by marking it with a sentinel outcome
            hold = s.outcome.copy()
            s.outcome = np.where(live, s.outcome, -1)
            nxt = advance(c, s, aa[:, t], ha[:, t], illegal="stay")
            crash = (nxt.outcome == COLLISION) & (s.outcome == RUNNING)
            parked_crash |= crash & s.agent_home
            nxt.outcome = np.where(live, nxt.outcome, hold)
            s = nxt
        for b, g in enumerate(gs):
            out = OUTCOME_NAMES[s.outcome[b]] if s.outcome[b] != RUNNING else "running"
            logged_out = g.outcome if g.extra.get("outcome_source") != "replay" else None
            r = GameReplay(
                game_id=g.game_id, behavior=g.behavior, steps=g.steps, outcome=out,
                logged_outcome=logged_out,
                agent_score=float(s.agent_score[b]), human_score=float(s.human_score[b]),
                logged_agent=float(g.agent_score), logged_human=float(g.human_score),
                agent_match=bool(np.isclose(s.agent_score[b], g.agent_score)),
                human_match=bool(np.isclose(s.human_score[b], g.human_score)),
                outcome_match=None if logged_out is None else (out == logged_out),
                parked_collision=bool(parked_crash[b]))
            r.reason = _explain(r)
            rows[idx[b]] = r
    return ReplayReport(games=[rows[i] for i in range(len(scored))], skipped=list(ds.skipped),
                        unscored=[g.game_id for g in ds.games if not g.scored], source=ds.source)
