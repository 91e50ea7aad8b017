"""Rule versions of the study's four scripted agents, as batched side-relative policies.

Each rule looks only at three features of the position, computed from the player's own side
(:class:`narrow_road.policy.Observation`), so the same rule plays the agent (blue, driving left)
or the human (red, driving right):

* ``d`` = :meth:`Observation.gap`: columns from me to the other along my direction of travel
  (the paper's ``d(A, B)`` with me as ``B``); negative once the other has passed me;
* whether I am on the road (row ``a``) or in the pull-over row (``b``);
* whether the other is on the road or in the pull-over row.

Previous positions (velocity) are not needed: on all 601 states of each study table the action
is a function of these features (checked by ``tests/test_agents_rules.py``).  The rules below were
read off the study export's tables (``carefulBehavior``, ``semiCarefulBehavior``,
``aggressiveBehavior``, ``semiAggressiveBehavior``) and reproduce them on every state.

``aggressive`` - the Theorem's strategy A: advance on the road, up from the pull-over row.

``careful`` - the study's version of the Theorem's yielding strategy B.  On the road: down when the
other is one column ahead (on the road or in the pull-over row) or two columns ahead on the road;
else advance.  In the pull-over row: stay while the other is one column ahead (either row) or
directly above me on the road; else up.  Where the table and the paper's words differ:

* road, other on the road, d = 2: the Theorem allows stay or down; the table always pulls over (down);
* road, other in the pull-over row: the Theorem does not say; the table goes down at d = 1 (the
  other will come up into the cell ahead) and advances at d = 0 and d = 2;
* pull-over row, other on the road directly above (d = 0): the Theorem says up (the other, playing
  A, advances out of the way); the table *stays* - one step more than the Theorem's B needs;
* pull-over row, d = 2 or 3 with the other on the road, d = 2 with the other in the pull-over
  row: "may either" (stay or up) in the Theorem; the table goes up (and pulls over again next step
  if still needed);
* pull-over row, the other in the pull-over row one column ahead (d = 1): also "may either"; the
  table stays.

``semi-careful`` - not described in the paper; the table is careful with less waiting in the bay
and waiting on the road instead.  On the road: down when the other is one column ahead on the
road; *stay* when it is two columns ahead on the road or one column ahead in the pull-over row;
else advance.  In the pull-over row: stay while the other is on the road directly above me or one
column ahead; else up (it does not wait for a pulled-over other).

``semi-aggressive`` - "moves left unless the other agent is already there, in which case it stays".
In the table "there" means: on the road, the other on the road one column ahead (the cell I would
enter); from the pull-over row, the other on the road directly above me or one column ahead (it
would enter the cell I come up to).  Otherwise advance / up.

The tables' only other irregularity is in a region the web game never reaches: the pull-over cell
of my destination column (``b1`` for the agent; an agent that reaches ``a1`` is parked and never
pulls over).  There the study's tables do: ``careful`` stays when the other is in the other's
destination column (``a6``/``b6``: the table seems to take the column "left of column 1" to be
column n); ``semi-aggressive`` stays when the other is in the pull-over cell of that column
(``b6``); the others follow their general rule.  The rules reproduce this so that they equal the
tables on every state.

Rules never return an illegal action: ``down`` where the column has no pull-over cell, or
``advance`` off the board, becomes ``stay`` (this only happens on grids other than the paper's).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from narrow_road.grid.rules import ADVANCE, AGENT, DOWN, HUMAN, STAY, UP, GridConfig
from narrow_road.policy import Observation, Policy
from narrow_road.registry import register_agent


@dataclass
class Features:
    """Side-relative features of B positions (all (B,) arrays)."""

    d: np.ndarray            # gap along my direction
    me_road: np.ndarray      # I am on the road
    other_road: np.ndarray   # the other is on the road
    me_goal_bay: np.ndarray  # I am in the pull-over cell of my destination column (unreachable in play)
    other_goal_col: np.ndarray  # the other is in its own destination column


def features(obs: Observation) -> Features:
    cfg = obs.cfg
    me, other = np.asarray(obs.me), np.asarray(obs.other)
    my_goal_col = cfg.col[cfg.goal[obs.side]]
    other_goal_col = cfg.col[cfg.goal[1 - obs.side]]
    me_road = cfg.row[me] == 0
    return Features(
        d=obs.gap(),
        me_road=me_road,
        other_road=cfg.row[other] == 0,
        me_goal_bay=(~me_road) & (cfg.col[me] == my_goal_col),
        other_goal_col=cfg.col[other] == other_goal_col,
    )


def make_legal(obs: Observation, actions: np.ndarray) -> np.ndarray:
    """Replace an action the player's cell does not allow by ``stay`` (always legal)."""
    ok = obs.legal[np.arange(len(actions)), actions]
    return np.where(ok, actions, STAY)


def aggressive_actions(obs: Observation) -> np.ndarray:
    """Strategy A: advance on the road, up from the pull-over row."""
    f = features(obs)
    return make_legal(obs, np.where(f.me_road, ADVANCE, UP))


def careful_actions(obs: Observation) -> np.ndarray:
    """The study's careful agent (the Theorem's yielding strategy B, with the table's choices)."""
    f = features(obs)
    d, o_road = f.d, f.other_road
    road = np.where((d == 1) | ((d == 2) & o_road), DOWN, ADVANCE)
    bay_stay = (d == 1) | ((d == 0) & o_road) | (f.me_goal_bay & f.other_goal_col)
    bay = np.where(bay_stay, STAY, UP)
    return make_legal(obs, np.where(f.me_road, road, bay))


def semi_careful_actions(obs: Observation) -> np.ndarray:
    """The study's semi-careful agent: pulls over only when the other is right ahead, else waits on the road."""
    f = features(obs)
    d, o_road = f.d, f.other_road
    road = np.where((d == 1) & o_road, DOWN,
                    np.where(((d == 2) & o_road) | ((d == 1) & ~o_road), STAY, ADVANCE))
    bay = np.where(o_road & ((d == 0) | (d == 1)), STAY, UP)
    return make_legal(obs, np.where(f.me_road, road, bay))


def semi_aggressive_actions(obs: Observation) -> np.ndarray:
    """The study's semi-aggressive agent: advance unless the other is (or is about to be) in the way, then wait."""
    f = features(obs)
    d, o_road = f.d, f.other_road
    road = np.where((d == 1) & o_road, STAY, ADVANCE)
    bay_stay = (o_road & ((d == 0) | (d == 1))) | (f.me_goal_bay & f.other_goal_col & ~o_road)
    bay = np.where(bay_stay, STAY, UP)
    return make_legal(obs, np.where(f.me_road, road, bay))


RULES = {
    "careful": careful_actions,
    "semi-careful": semi_careful_actions,
    "aggressive": aggressive_actions,
    "semi-aggressive": semi_aggressive_actions,
}

# the study export's table of each rule
STUDY_TABLES = {
    "careful": "carefulBehavior",
    "semi-careful": "semiCarefulBehavior",
    "aggressive": "aggressiveBehavior",
    "semi-aggressive": "semiAggressiveBehavior",
}


class RulePolicy(Policy):
    """A deterministic side-relative rule as a batched :class:`Policy` (plays either side)."""

    def __init__(self, name: str, cfg: GridConfig | None = None):
        if name not in RULES:
            raise ValueError(f"unknown rule {name!r}; valid: {', '.join(RULES)}")
        self.name = name
        self._rule = RULES[name]
        self.cfg = cfg
        self.side = AGENT

    def act(self, obs: Observation, rng: np.random.Generator | None = None) -> np.ndarray:
        return self._rule(obs).astype(np.int64)

    def action_probs(self, obs: Observation) -> np.ndarray:
        """One-hot probabilities of the rule's action (deterministic)."""
        a = self._rule(obs)
        p = np.zeros((len(a), 4))
        p[np.arange(len(a)), a] = 1.0
        return p


def rule_policy(name: str, cfg: GridConfig | None = None, **kw) -> RulePolicy:
    if kw:
        raise TypeError(f"rule agent {name!r} takes no options, got {sorted(kw)}")
    return RulePolicy(name, cfg)


__all__ = ["RULES", "STUDY_TABLES", "RulePolicy", "rule_policy", "features", "Features", "make_legal",
           "careful_actions", "semi_careful_actions", "aggressive_actions", "semi_aggressive_actions",
           "AGENT", "HUMAN"]


def _register():
    helps = {
        "careful": "yields: the Theorem's strategy B as the study's careful table plays it (pulls over at d<=2)",
        "semi-careful": "the study's semi-careful table: pulls over at d=1, waits on the road at d=2",
        "aggressive": "the Theorem's strategy A: always advance, up from the pull-over row",
        "semi-aggressive": "advances unless the other is right in the way, then waits",
    }
    for name, h in helps.items():
        register_agent(name, h)(lambda cfg=None, _n=name, **kw: rule_policy(_n, cfg, **kw))


_register()
