"""SPEC strings -> policies: the one place that turns a name on the command line into a Policy.

An agent SPEC is a registered name (``careful``, ``sarl``, ...) or a prefixed form
(``table:PATH#NAME``, ``sb3:policies/NAME``, ...); a humans SPEC is a population name, ``model:PATH``
or ``table:PATH#NAME``.  Sub-packages register their names and prefixes with the decorators below;
:func:`make_agent` / :func:`make_humans` import them lazily so ``import narrow_road`` stays light.
Unknown SPECs raise :class:`SpecError` listing every valid name and form.
"""
from __future__ import annotations

import importlib
from typing import Callable

from narrow_road.grid.rules import GridConfig

# name -> factory(cfg, **kw) -> Policy ; prefix -> factory(rest, cfg, **kw) -> Policy
_AGENTS: dict[str, tuple[Callable, str]] = {}
_HUMANS: dict[str, tuple[Callable, str]] = {}
_AGENT_PREFIXES: dict[str, tuple[Callable, str]] = {}
_HUMAN_PREFIXES: dict[str, tuple[Callable, str]] = {}

# modules whose import registers their entries
_PROVIDERS = (
    "narrow_road.agents",
    "narrow_road.humans",
    "narrow_road.rl",
)


class SpecError(ValueError):
    """A SPEC that names nothing known; the message lists the valid forms."""


def register_agent(name: str, help: str = ""):
    def deco(fn):
        _AGENTS[name] = (fn, help)
        return fn
    return deco


def register_humans(name: str, help: str = ""):
    def deco(fn):
        _HUMANS[name] = (fn, help)
        return fn
    return deco


def register_agent_prefix(prefix: str, help: str = ""):
    def deco(fn):
        _AGENT_PREFIXES[prefix] = (fn, help)
        return fn
    return deco


def register_humans_prefix(prefix: str, help: str = ""):
    def deco(fn):
        _HUMAN_PREFIXES[prefix] = (fn, help)
        return fn
    return deco


def _load_providers():
    for mod in _PROVIDERS:
        importlib.import_module(mod)


def _resolve(spec: str, names, prefixes, kind: str, cfg: GridConfig, **kw):
    _load_providers()
    spec = spec.strip()
    if spec in names:
        return names[spec][0](cfg, **kw)
    if ":" in spec:
        prefix, rest = spec.split(":", 1)
        if prefix in prefixes:
            return prefixes[prefix][0](rest, cfg, **kw)
    raise SpecError(f"unknown {kind} SPEC {spec!r}. Valid: " + valid_forms(kind))


def valid_forms(kind: str) -> str:
    _load_providers()
    names, prefixes = (_AGENTS, _AGENT_PREFIXES) if kind == "agent" else (_HUMANS, _HUMAN_PREFIXES)
    forms = sorted(names) + [f"{p}:{h or '...'}" for p, (_, h) in sorted(prefixes.items())]
    return ", ".join(forms)


def make_agent(spec: str, cfg: GridConfig | None = None, **kw):
    """Agent SPEC -> Policy playing the agent side."""
    return _resolve(spec, _AGENTS, _AGENT_PREFIXES, "agent", cfg or GridConfig(), **kw)


def make_humans(spec: str, cfg: GridConfig | None = None, **kw):
    """Humans SPEC -> Policy playing the human side (a population draws a participant per episode)."""
    return _resolve(spec, _HUMANS, _HUMAN_PREFIXES, "humans", cfg or GridConfig(), **kw)


def agent_names() -> list[str]:
    _load_providers()
    return sorted(_AGENTS)


def human_names() -> list[str]:
    _load_providers()
    return sorted(_HUMANS)
