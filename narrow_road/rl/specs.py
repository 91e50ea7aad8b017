"""SPEC registrations of the RL package (light: torch and SB3 load only when a SPEC is built).

* agent prefix ``sb3``: ``sb3:policies/NAME``, ``sb3:NAME`` (a manifest name), ``sb3:PATH#stochastic``;
* humans prefix ``sb3``: the same for models trained on the human's side (``HumanSide-v0``).
(``bc:PATH``, a behaviour-cloned player, is registered by :mod:`narrow_road.humans`.)
"""
from __future__ import annotations

from narrow_road.registry import register_agent_prefix, register_humans_prefix


def _load(rest, cfg, side_name):
    from narrow_road.rl.policies import PolicyLoadError, _parse_spec_rest, load_sb3_policy
    ref, det = _parse_spec_rest(rest)
    pol = load_sb3_policy(ref, cfg, deterministic=det)
    if pol.manifest.get("side", "agent") != side_name:
        raise PolicyLoadError(f"sb3:{rest} was trained as the {pol.manifest.get('side', 'agent')}; "
                              f"it cannot play the {side_name} (valid: policies whose manifest side is "
                              f"{side_name!r})")
    return pol


@register_agent_prefix("sb3", "policies/NAME | NAME | PATH[#stochastic] (a trained SB3 model, see `narrow-road train`)")
def _sb3_agent(rest, cfg, **kw):
    return _load(rest, cfg, "agent")


@register_humans_prefix("sb3", "policies/NAME | NAME (an SB3 model trained on the human side)")
def _sb3_humans(rest, cfg, **kw):
    return _load(rest, cfg, "human")

