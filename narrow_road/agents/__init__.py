"""The paper's agents and SARL, each a batched Policy available by name (see narrow_road.registry).

rule_based: careful, semi-careful, aggressive, semi-aggressive; randomized: random, fresh-random;
planned: vi, vel-vi, social-vi, sarl, altruist (solved MDPs over a fitted human model).
(The Theorem's strategies theorem-A, theorem-B, theorem-B-yield register from narrow_road.equilibria.theorem.)
"""
from narrow_road.agents import table  # noqa: F401  (registers table: SPECs)
from narrow_road.agents import randomized, rule_based  # noqa: F401  (register their names)
from narrow_road.agents import planned  # noqa: F401,E402  (vi, vel-vi, social-vi, sarl, altruist)
from narrow_road.agents import played  # noqa: F401,E402  (played:EXPORT#BEHAVIOR)

from narrow_road.registry import make_agent, register_humans_prefix  # noqa: E402


@register_humans_prefix("agent", "SPEC (an agent SPEC played on the human side: careful, theorem-B, random, ...)")
def _agent_as_human(rest: str, cfg, **kw):
    return make_agent(rest, cfg, **kw)
