"""The paper's Theorem strategies A and B, written side-relative so either player can use them.

With me as the player and the other as the opponent, ``d`` = :meth:`Observation.gap` (the
paper's ``d(A, B) = x(A) - x(B)`` seen from B), ``y = 1`` the road and ``y = 2`` the pull-over row:

* **A**: on the road advance; in the pull-over row up.
* **B**, on the road: advance if d >= 3 or d < 0; down if the other is on the road at d = 1;
  stay or down ("may either") if the other is on the road at d = 2.
  In the pull-over row: up if d <= 0; stay if the other is on the road at d = 1; up if the other is
  on the road at d >= 4 or in the pull-over row at d >= 3; otherwise stay or up.

The Theorem leaves B unspecified on the road when the other is in the pull-over row at d = 0, 1, 2
(the opponent A never pulls over, so these are off its path).  (On the road with the other in the
same road cell - possible only under the paper's rules, where a finished player leaves the board
and is shown on its destination - B advances: nothing is in the way.)  There we allow what the study's
careful agent does (advance at d = 0 and d = 2, down at d = 1, where A would come up into the cell
ahead) - see :mod:`narrow_road.agents.rule_based`.

:func:`allowed` gives each strategy's allowed action set (B's "may either" choices included);
:class:`TheoremPolicy` plays one deterministic selection from it.  Actions a cell does not allow
(down where there is no pull-over cell) are dropped; if nothing is left, stay is allowed.
"""
from __future__ import annotations

import numpy as np

from narrow_road.agents.rule_based import careful_actions, features
from narrow_road.grid.rules import ADVANCE, DOWN, STAY, UP, GridConfig
from narrow_road.policy import Observation, Policy
from narrow_road.registry import register_agent

STRATEGIES = ("A", "B")


def allowed(strategy: str, obs: Observation) -> np.ndarray:
    """(B, 4) bool: the actions ``strategy`` ("A" or "B") allows in each observed position."""
    f = features(obs)
    B = len(f.d)
    m = np.zeros((B, 4), dtype=bool)
    road, bay = f.me_road, ~f.me_road
    d, o_road, o_bay = f.d, f.other_road, ~f.other_road
    if strategy == "A":
        m[road, ADVANCE] = True
        m[bay, UP] = True
    elif strategy == "B":
        # both on one road cell happens only when the other has left the board (paper rules, see
        # narrow_road.equilibria.game): nothing is in the way
        adv = road & ((d >= 3) | (d < 0) | (o_road & (d == 0)))
        m[adv, ADVANCE] = True
        m[road & o_road & (d == 1), DOWN] = True
        either = road & o_road & (d == 2)
        m[either, STAY] = True
        m[either, DOWN] = True
        unspecified = road & o_bay & (d >= 0) & (d <= 2)
        if unspecified.any():
            table = careful_actions(obs)
            m[unspecified, table[unspecified]] = True
        up = bay & ((d <= 0) | (o_road & (d >= 4)) | (o_bay & (d >= 3)))
        m[up, UP] = True
        m[bay & o_road & (d == 1), STAY] = True
        other = bay & ~up & ~(o_road & (d == 1))
        m[other, STAY] = True
        m[other, UP] = True
    else:
        raise ValueError(f"unknown Theorem strategy {strategy!r}; valid: {', '.join(STRATEGIES)}")
    m &= obs.legal
    empty = ~m.any(axis=1)
    m[empty, STAY] = True
    return m


class TheoremPolicy(Policy):
    """A deterministic selection of a Theorem strategy.  Where B "may either", ``prefer`` decides:
    ``"yield"`` picks stay on the road (d = 2) and stay in the pull-over row; ``"go"`` picks down on
    the road and up from the pull-over row."""

    def __init__(self, strategy: str = "B", prefer: str = "go", cfg: GridConfig | None = None):
        if strategy not in STRATEGIES:
            raise ValueError(f"unknown Theorem strategy {strategy!r}; valid: {', '.join(STRATEGIES)}")
        if prefer not in ("go", "yield"):
            raise ValueError(f"prefer must be 'go' or 'yield', got {prefer!r}")
        self.strategy, self.prefer, self.cfg = strategy, prefer, cfg
        self.name = f"theorem-{strategy}" + (f"-{prefer}" if strategy == "B" else "")

    def act(self, obs: Observation, rng: np.random.Generator | None = None) -> np.ndarray:
        m = allowed(self.strategy, obs)
        order = (ADVANCE, UP, DOWN, STAY) if self.prefer == "go" else (ADVANCE, STAY, DOWN, UP)
        out = np.full(len(m), STAY, dtype=np.int64)
        done = np.zeros(len(m), dtype=bool)
        for a in order:
            take = m[:, a] & ~done
            out[take] = a
            done |= take
        return out

    def action_probs(self, obs: Observation) -> np.ndarray:
        a = self.act(obs)
        p = np.zeros((len(a), 4))
        p[np.arange(len(a)), a] = 1.0
        return p


__all__ = ["allowed", "TheoremPolicy", "STRATEGIES"]


def _register():
    for name, s, prefer, h in (
            ("theorem-A", "A", "go", "the Theorem's strategy A exactly as the paper states it (= aggressive)"),
            ("theorem-B", "B", "go", "the Theorem's strategy B as stated; 'may either' -> down / up"),
            ("theorem-B-yield", "B", "yield", "the Theorem's strategy B; 'may either' -> stay")):
        def make(cfg=None, _s=s, _p=prefer, _n=name, **kw):
            if kw:
                raise TypeError(f"{_n} takes no options, got {sorted(kw)}")
            pol = TheoremPolicy(_s, _p, cfg)
            pol.name = _n
            return pol
        register_agent(name, h)(make)


_register()
