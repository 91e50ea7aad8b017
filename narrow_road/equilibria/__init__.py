"""Equilibria of the grid game: exact best responses, exploitability of strategy pairs, the paper's
Theorem strategies and the classification of human trajectories against them.

What the exact computation finds on the paper's 2 x 6 grid (``narrow-road equilibrium``; horizon
200, web-game scoring):

* The Theorem's pair, A (always advance / up) as the agent and B as the human, has no profitable
  deviation from the start for either side (values 25 and 23; exploitability 0 and 0): a Nash
  equilibrium.  It is *not* subgame perfect under the web game's rules, in which an agent that
  arrives stays parked on ``a1``: off the path, with the human waiting in ``b1`` (its start column's
  pull-over cell), A drives on and parks above it, and the human can never come up again
  (e.g. state ``a4 b1,a5 a1``: A's ``left`` is worth -73, ``stay`` 26).
* Under the paper's own rules (``semantics="paper"``, ``--rules paper``: a player that arrives leaves
  the board and the other plays on) the trap does not exist, and both assignments of the pair, with
  either selection of B's "may either" choices, are subgame perfect: no profitable deviation in any
  reachable subgame - the Theorem, verified.
* The symmetric assignment, B as the agent and A as the human, is subgame perfect: the human's
  arrival ends the game, so no parked player blocks anyone.
* The study's ``careful`` agent is not exactly B: with the other directly above it on the road it
  waits one more step in the pull-over row, where B comes up at once; against A that costs one
  point on the path (value 22 against the best response's 23; the deviation ``up`` in state
  ``a3 b3,a4 a3`` as the human, ``b4 a4,a4 a3`` as the agent).

Modules: :mod:`.game` (the reachable game graph, built with the rules), :mod:`.best_response`
(best responses, exploitability, deviations), :mod:`.theorem` (strategies A and B, allowed action
sets), :mod:`.classify` (human trajectories vs A and B, with Wilson intervals).
"""
from narrow_road.equilibria.best_response import (BestResponse, BestResponsePolicy, Deviation,  # noqa: F401
                                                  Exploitability, SideReport, best_response, default_horizon,
                                                  exploitability)
from narrow_road.equilibria.classify import TrajectoryReport, classify_trajectories  # noqa: F401
from narrow_road.equilibria.game import GameGraph, game_graph  # noqa: F401
from narrow_road.equilibria.theorem import TheoremPolicy, allowed  # noqa: F401
