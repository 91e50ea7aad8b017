"""The SPEC index (narrow_road.SPEC_INDEX): every registered name and prefix is there under the provider
that registers it, and a look-up of an indexed SPEC imports only its providers."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import narrow_road
from narrow_road import registry

ROOT = Path(__file__).resolve().parents[1]


def _provider_of(fn) -> str:
    """The provider (of SPEC_PROVIDERS) whose import runs the module that registered ``fn``."""
    mod = fn.__module__
    found = [p for p in narrow_road.SPEC_PROVIDERS if mod == p or mod.startswith(p + ".")]
    assert found, f"{fn} is registered by {mod}, which is no provider"
    return max(found, key=len)


def test_every_light_name_and_prefix_is_indexed_under_its_provider():
    narrow_road.load_providers(heavy=False)
    for kind, names, prefixes in (("agent", registry._AGENTS, registry._AGENT_PREFIXES),
                                  ("humans", registry._HUMANS, registry._HUMAN_PREFIXES)):
        index = narrow_road.SPEC_INDEX[kind]
        registered = {**{n: f for n, (f, _) in names.items()}, **{p + ":": f for p, (f, _) in prefixes.items()}}
        # the package's own SPECs: test modules (collected into this process) register names of their own
        registered = {k: f for k, f in registered.items() if f.__module__.split(".")[0] == "narrow_road"}
        heavy = {k for k, f in registered.items() if _provider_of(f) in narrow_road.HEAVY_PROVIDERS}
        missing, stale = set(registered) - heavy - set(index), set(index) - set(registered)
        assert not missing, f"{kind} SPECs registered but not in narrow_road.SPEC_INDEX (add them): {sorted(missing)}"
        assert not stale, f"narrow_road.SPEC_INDEX names {kind} SPECs nobody registers: {sorted(stale)}"
        for key, fn in registered.items():
            if key not in heavy:
                assert _provider_of(fn) in index[key], (kind, key, index[key])
    assert narrow_road.spec_providers("agent", " sarl ") == narrow_road.SPEC_INDEX["agent"]["sarl"]
    assert narrow_road.spec_providers("humans", "pop:x.json") == ("narrow_road.humans.populations",)
    assert narrow_road.spec_providers("agent", "sb3:policies/x") == () == narrow_road.spec_providers("agent", "?")


def test_an_indexed_spec_imports_only_its_providers():
    code = ("import sys\nfrom narrow_road.registry import make_agent, make_humans\n"
            "make_agent('careful'); make_humans('mixed'); make_humans('agent:aggressive')\n"
            "print(sorted(m for m in sys.modules if m.startswith(('narrow_road.planning', 'narrow_road.equilibria',"
            " 'narrow_road.experiments', 'narrow_road.rl', 'gymnasium'))))\n"
            "make_agent('theorem-B')\n"
            "print(sorted(m for m in sys.modules if m.startswith(('narrow_road.planning', 'narrow_road.experiments'))))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert r.returncode == 0, r.stderr
    first, second = r.stdout.splitlines()
    assert first == "[]", first
    assert "narrow_road.experiments.collect" not in second, second
