"""The agents that need no model of people, each a batched Policy available by name (see narrow_road.registry).

rule_based: careful, semi-careful, aggressive, semi-aggressive; randomized: random, fresh-random;
table: ``table:PATH#NAME`` (a study table, as the agent or mirrored as the human); played:
``played:EXPORT#BEHAVIOR`` (the agent the study's logged moves show); ``agent:SPEC`` (any agent played on
the human side).  These are the agents people are fitted and validated against, so this package imports
nothing of :mod:`narrow_road.humans` or :mod:`narrow_road.planning`: the agents that plan with a model of
people inside (vi, vel-vi, social-vi, sarl, altruist) are :mod:`narrow_road.planning.agents`, and the
Theorem's strategies (theorem-A, theorem-B, theorem-B-yield) register from narrow_road.equilibria.theorem.

Importing this package imports none of them: each module registering SPECs is a SPEC provider named in
:data:`narrow_road.SPEC_INDEX` (``agent:SPEC`` in :mod:`.as_human`), loaded when a SPEC needs it.
"""
