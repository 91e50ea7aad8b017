"""The humans SPEC ``agent:SPEC``: any agent SPEC played on the human side.  A SPEC provider
(:data:`narrow_road.SPEC_INDEX`)."""
from __future__ import annotations

from narrow_road.registry import make_agent, register_humans_prefix


@register_humans_prefix("agent", "SPEC (an agent SPEC played on the human side: careful, theorem-B, random, ...)")
def _agent_as_human(rest: str, cfg, **kw):
    return make_agent(rest, cfg, **kw)
