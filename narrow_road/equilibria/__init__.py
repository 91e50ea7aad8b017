"""Equilibria of the grid game: exact best responses, exploitability of strategy pairs, the paper's
Theorem strategies and the classification of human trajectories against them."""
from narrow_road.equilibria.best_response import (BestResponse, Deviation, Exploitability, SideReport,  # noqa: F401
                                                  best_response, default_horizon, exploitability)
from narrow_road.equilibria.classify import TrajectoryReport, classify_trajectories  # noqa: F401
from narrow_road.equilibria.game import GameGraph, game_graph  # noqa: F401
from narrow_road.equilibria.theorem import TheoremPolicy, allowed  # noqa: F401
