"""The agents that need no model of people, each a batched Policy available by name (see narrow_road.registry).

rule_based: careful, semi-careful, aggressive, semi-aggressive; randomized: random, fresh-random;
table: ``table:PATH#NAME`` (a study table, as the agent or mirrored as the human); played:
``played:EXPORT#BEHAVIOR`` (the agent the study's logged moves show); ``agent:SPEC`` (any agent played on
the human side).  These are the agents people are fitted and validated against, so this package imports
nothing of :mod:`narrow_road.humans` or :mod:`narrow_road.planning`: the agents that plan with a model of
people inside (vi, vel-vi, social-vi, sarl, altruist) are :mod:`narrow_road.planning.agents`, and the
Theorem's strategies (theorem-A, theorem-B, theorem-B-yield) register from narrow_road.equilibria.theorem.
"""
from narrow_road.agents import table  # noqa: F401  (registers table: SPECs)
from narrow_road.agents import randomized, rule_based  # noqa: F401  (register their names)
from narrow_road.agents import played  # noqa: F401,E402  (played:EXPORT#BEHAVIOR)

from narrow_road.registry import make_agent, register_humans_prefix  # noqa: E402


@register_humans_prefix("agent", "SPEC (an agent SPEC played on the human side: careful, theorem-B, random, ...)")
def _agent_as_human(rest: str, cfg, **kw):
    return make_agent(rest, cfg, **kw)
