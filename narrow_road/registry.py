"""SPEC strings -> policies: the one place that turns a name on the command line into a Policy.

An agent SPEC is a registered name (``careful``, ``sarl``, ...) or a prefixed form
(``table:PATH#NAME``, ``sb3:policies/NAME``, ...); a humans SPEC is a population name, ``model:PATH``
or ``table:PATH#NAME``.  Sub-packages register their names and prefixes with the decorators below; the
registering modules (the providers) are named in :data:`narrow_road.SPEC_PROVIDERS` and imported on the
first look-up, so ``import narrow_road`` stays light and this low module imports nothing above it.  A
look-up imports the providers :data:`narrow_road.SPEC_INDEX` names for the SPEC first (``careful`` needs
neither the planners nor the equilibria), then the light providers, and loads
:data:`narrow_road.HEAVY_PROVIDERS` (gymnasium's) only for a SPEC they do not know, so ``evaluate --agent
careful`` never imports gymnasium.
Providers of saved policies also register a *catalogue* (:func:`register_catalogue`): what
:func:`saved_policies` lists, e.g. the shipped SB3 policies with their manifests.
Unknown SPECs raise :class:`SpecError` listing every valid name and form.
"""
from __future__ import annotations

from typing import Callable

from narrow_road import load_providers, spec_providers
from narrow_road.grid.rules import GridConfig

# name -> factory(cfg, **kw) -> Policy ; prefix -> factory(rest, cfg, **kw) -> Policy
_AGENTS: dict[str, tuple[Callable, str]] = {}
_HUMANS: dict[str, tuple[Callable, str]] = {}
_AGENT_PREFIXES: dict[str, tuple[Callable, str]] = {}
_HUMAN_PREFIXES: dict[str, tuple[Callable, str]] = {}

# prefix -> lister() -> [(SPEC, manifest)] of the saved policies of that prefix
_CATALOGUES: dict[str, Callable] = {}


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


def register_catalogue(prefix: str):
    """Register ``lister() -> [(SPEC, manifest dict)]``: the saved policies a SPEC prefix offers."""
    def deco(fn):
        _CATALOGUES[prefix] = fn
        return fn
    return deco


def saved_policies() -> list[tuple[str, dict]]:
    """Every saved policy the providers list (shipped ones: the package's ``policies/``), as
    ``(SPEC, manifest)`` pairs in SPEC order; the manifest says the env, side and algorithm."""
    _load_providers()
    out = []
    for prefix in sorted(_CATALOGUES):
        out += _CATALOGUES[prefix]()
    return sorted(out, key=lambda x: x[0])


def _load_providers(heavy: bool = True):
    load_providers(heavy)


def _resolve(spec: str, names, prefixes, kind: str, cfg: GridConfig, **kw):
    spec = spec.strip()
    # the providers the index names for this SPEC first, then the light ones, then all (module doc)
    for stage in ("indexed", "light", "all"):
        if stage == "indexed":
            only = spec_providers("agent" if kind == "agent" else "humans", spec)
            if not only:
                continue
            load_providers(only=only)
        else:
            _load_providers(stage == "all")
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
