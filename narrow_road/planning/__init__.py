"""Planning on the grid game: a generic tabular MDP and its solvers, the agent's MDP with a human
model inside (paper and study rewards), the solved agent policy, exact policy evaluation in
web-game scores, and beta (the weight of the agent's own outcome).  The planning agents by name
(vi, vel-vi, social-vi, sarl, altruist) are :mod:`narrow_road.planning.agents`, one of the SPEC
providers the registry imports on its first look-up."""
from narrow_road.planning.beta import (BetaError, BetaReport, beta_from_scores, beta_from_svo,  # noqa: F401
                                       beta_report, check_beta, score_correlation)
from narrow_road.planning.build import (DEFAULT_GAMMA, REWARDS, SEED_SOLVE, BuildError, build_agent_mdp,  # noqa: F401
                                        reachable_pairs, running_states)
from narrow_road.planning.mdp import METHODS, MDPError, Solution, TabularMDP, policy_values, solve  # noqa: F401
from narrow_road.planning.policy import SolvedPolicy  # noqa: F401
from narrow_road.planning.evaluate import Prediction, evaluate  # noqa: F401
