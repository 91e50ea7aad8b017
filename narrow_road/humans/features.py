"""Relative position features of the human's decision: what a feature-based human model conditions on.

The Laplace tables (:mod:`narrow_road.humans.laplace`) treat every velocity state as its own case and fall
back to a uniform move in a state the training games never reached - which makes simulated people drive
into an occupied bay against an agent they have not met.  The conditional models of
:mod:`narrow_road.humans.conditional` instead score each action by a linear function of a few *relative*
facts that carry over between states and agents: how far ahead the agent is and whether it is in the way
(on the road ahead) or already pulled over, whether a bay is here or ahead, what each player just did,
the step.  :func:`human_features` computes them for a batch of states, from the human's side.

Features (``FEATURES`` names them; all 0/1 unless said; "in the way" = the agent on the road ahead of
the human, gap = columns between them along the human's direction of travel):

* ``bias``; ``me_bay`` (the human is in a pull-over cell);
* on the road: ``way1``..``way3``, ``way4+`` (the agent in the way at gap g), ``obay1`` / ``obay2+``
  (the agent pulled over ahead at gap 1 / 2 or more), ``bay_here`` / ``bay_ahead`` (a pull-over cell in
  the human's column / the next one);
* ``beside`` (same column, one of them in a bay), ``clear`` (the agent has passed or is parked home);
* in a bay: ``bway1``, ``bway2``, ``bway3+`` (the agent still to come on the road at gap g),
  ``both_bay`` (both pulled over, the agent ahead);
* the human's last move ``me_adv/me_stay/me_down/me_up`` and the agent's ``o_adv/o_stay/o_down/o_up``
  (all zero at the first move);
* interactions: ``way_o_adv``, ``way_o_stay``, ``way_me_stay``, ``way_o_up`` (in the way within 3
  columns, and what was just done), ``bway_o_stay`` (in a bay, the agent on the road ahead just stayed);
* ``t`` (the step / 10, capped at 3), ``progress`` (the human's column / (n - 1)), ``way_t``
  (in the way within 3 columns, times ``t``);
* history (not a function of the velocity state; kept per game, :func:`update_history`):
  ``me_wait2+`` / ``me_wait4+`` (the human has stayed 2 / 4 moves in a row), ``me_upped`` (it came up
  from a bay before), ``way_upped`` (that, with the agent in the way within 3 columns), ``o_wait2+``
  (the agent has stayed 2 moves in a row).
"""
from __future__ import annotations

import numpy as np

from narrow_road.grid.rules import AGENT, HUMAN, NONE, GridConfig
from narrow_road.policy import Observation

FEATURES = ("bias", "me_bay",
            "way1", "way2", "way3", "way4+", "obay1", "obay2+", "bay_here", "bay_ahead",
            "beside", "clear",
            "bway1", "bway2", "bway3+", "both_bay",
            "me_adv", "me_stay", "me_down", "me_up", "o_adv", "o_stay", "o_down", "o_up",
            "way_o_adv", "way_o_stay", "way_me_stay", "way_o_up", "bway_o_stay",
            "t", "progress", "way_t",
            "me_wait2+", "me_wait4+", "me_upped", "way_upped", "o_wait2+")
N_FEATURES = len(FEATURES)
_IX = {name: i for i, name in enumerate(FEATURES)}
T_SCALE, T_CAP = 10.0, 3.0
# history kept per game: the human's consecutive stays, times it came up from a bay, the agent's
# consecutive stays (each capped: more makes no difference to the features)
HIST_CAPS = np.array([4, 1, 2], np.int64)
N_HIST = len(HIST_CAPS)


def update_history(cfg: GridConfig, hist: np.ndarray, agent, human, agent_prev, human_prev) -> np.ndarray:
    """History after the move from (agent_prev, human_prev) to (agent, human): (B, 3) int, see
    :data:`HIST_CAPS`.  At the first move (prev NONE) the history is all zero."""
    hist = np.asarray(hist, np.int64)
    out = hist.copy()
    first = np.asarray(human_prev) == NONE
    h_stay = np.asarray(human) == np.asarray(human_prev)
    a_stay = np.asarray(agent) == np.asarray(agent_prev)
    up = (~first) & (cfg.row[np.asarray(human)] < cfg.row[np.where(first, human, human_prev)])
    out[:, 0] = np.where(h_stay, hist[:, 0] + 1, 0)
    out[:, 1] = hist[:, 1] + up
    out[:, 2] = np.where(a_stay, hist[:, 2] + 1, 0)
    out = np.minimum(out, HIST_CAPS)
    out[first] = 0
    return out


def trajectory_history(cfg: GridConfig, agent, human) -> np.ndarray:
    """(T, 3) history before each move of a logged game (cells before each move); the same numbers as
    folding :func:`update_history` along the game."""
    a = [int(x) for x in np.asarray(agent, np.int64)]
    h = [int(x) for x in np.asarray(human, np.int64)]
    row = cfg.row
    cap0, cap1, cap2 = (int(c) for c in HIST_CAPS)
    out = np.zeros((len(a), N_HIST), np.int64)
    w = u = o = 0
    for k in range(1, len(a)):
        w = min(w + 1, cap0) if h[k] == h[k - 1] else 0
        u = min(u + (1 if row[h[k]] < row[h[k - 1]] else 0), cap1)
        o = min(o + 1, cap2) if a[k] == a[k - 1] else 0
        out[k] = (w, u, o)
    return out


def last_move(cfg: GridConfig, cur, prev) -> np.ndarray:
    """(B,) the move that led from ``prev`` to ``cur``: -1 none yet (prev NONE), else the side-free code
    0 advance (changed column), 1 stay, 2 down (road -> bay), 3 up (bay -> road)."""
    cur, prev = np.asarray(cur, np.int64), np.asarray(prev, np.int64)
    out = np.full(cur.shape, -1, np.int64)
    has = prev != NONE
    p = np.where(has, prev, cur)
    rc, rp = cfg.row[cur], cfg.row[p]
    out[has & (cur == p)] = 1
    out[has & (rc > rp)] = 2
    out[has & (rc < rp)] = 3
    out[has & (rc == rp) & (cur != p)] = 0
    return out


def human_features(cfg: GridConfig, agent, human, agent_prev, human_prev, t, hist=None) -> np.ndarray:
    """(B, N_FEATURES) float features of the human's decision in the given states (cell arrays in the
    codes of :mod:`narrow_road.grid.rules`; ``t`` the number of moves already played; ``hist`` the
    (B, 3) history of :func:`update_history`, zeros if None)."""
    a = np.atleast_1d(np.asarray(agent, np.int64))
    h = np.atleast_1d(np.asarray(human, np.int64))
    ap = np.broadcast_to(np.asarray(agent_prev, np.int64), a.shape)
    hp = np.broadcast_to(np.asarray(human_prev, np.int64), a.shape)
    t = np.broadcast_to(np.asarray(t, float), a.shape)
    n = cfg.n
    X = np.zeros((len(a), N_FEATURES))
    col_h, col_a = cfg.col[h], cfg.col[a]
    me_bay, o_bay = cfg.row[h] == 1, cfg.row[a] == 1
    me_road, o_road = ~me_bay, ~o_bay
    gap = col_a - col_h
    home = a == cfg.goal[AGENT]
    f = lambda name, v: X.__setitem__((slice(None), _IX[name]), v)  # noqa: E731
    f("bias", 1.0)
    f("me_bay", me_bay)
    way = me_road & o_road & (gap > 0) & ~home
    for g in (1, 2, 3):
        f(f"way{g}", way & (gap == g))
    f("way4+", way & (gap >= 4))
    f("obay1", me_road & o_bay & (gap == 1))
    f("obay2+", me_road & o_bay & (gap >= 2))
    f("bay_here", me_road & cfg.bay_mask[col_h])
    ahead = np.minimum(col_h + 1, n - 1)
    f("bay_ahead", me_road & cfg.bay_mask[ahead] & (ahead != col_h))
    f("beside", (gap == 0) & ~home)
    f("clear", (gap < 0) | home)
    bway = me_bay & o_road & (gap > 0) & ~home
    f("bway1", bway & (gap == 1))
    f("bway2", bway & (gap == 2))
    f("bway3+", bway & (gap >= 3))
    f("both_bay", me_bay & o_bay & (gap > 0))
    mm, om = last_move(cfg, h, hp), last_move(cfg, a, ap)
    for code, name in enumerate(("adv", "stay", "down", "up")):
        f(f"me_{name}", mm == code)
        f(f"o_{name}", om == code)
    near = way & (gap <= 3)
    f("way_o_adv", near & (om == 0))
    f("way_o_stay", near & (om == 1))
    f("way_me_stay", near & (mm == 1))
    f("way_o_up", near & (om == 3))
    f("bway_o_stay", bway & (om == 1))
    tt = np.minimum(t / T_SCALE, T_CAP)
    f("t", tt)
    f("progress", col_h / (n - 1))
    f("way_t", near * tt)
    if hist is not None:
        hist = np.asarray(hist, np.int64).reshape(len(a), N_HIST)
        f("me_wait2+", hist[:, 0] >= 2)
        f("me_wait4+", hist[:, 0] >= 4)
        f("me_upped", hist[:, 1] >= 1)
        f("way_upped", near & (hist[:, 1] >= 1))
        f("o_wait2+", hist[:, 2] >= 2)
    return X


def observation_features(obs: Observation, hist=None) -> np.ndarray:
    """:func:`human_features` of a human-side :class:`~narrow_road.policy.Observation`."""
    if obs.side != HUMAN:
        raise ValueError("these features describe the human's side (got an agent-side observation)")
    return human_features(obs.cfg, obs.agent, obs.human, obs.agent_prev, obs.human_prev, obs.t, hist)


__all__ = ["FEATURES", "N_FEATURES", "HIST_CAPS", "N_HIST", "human_features", "observation_features",
           "last_move", "update_history", "trajectory_history"]
