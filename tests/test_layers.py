"""The house's floors: every module's imports (parsed, module- and function-level) follow the layers

    root, files, stats -> grid -> data -> policy, registry -> agents -> humans -> planning, equilibria
      -> experiments, scenario, recording -> rl -> study -> cli

(each module imports only from its own layer or those before it), there are no import cycles between
modules nor between the packages of one layer, a function-level import of the package's own modules is
there only because the module it imports loads a heavy third-party dependency (and says so in a
comment), and nothing but the package root imports a module by name (the SPEC providers).

Why the agents, the humans and the planners are three floors (they were one, "humans, planning, agents"):
models of people are fitted and validated against the agents the study's people met - rules, study
tables, the agents as played (``agents``) - so those agents need no model of people; an agent that plans
puts a model of people inside its MDP (``planning``: the MDP builder, the solvers, and the planned agents
vi / sarl / ... of ``planning.agents``), and the equilibria's best responses use the planner's queries.
The validation of the human models plays them against the agents as played through the engine, a floor
higher: its callers pass the engine's ``run_episodes`` in (``humans.validation.validate(simulate=...)``).
``stats`` (intervals and tests, numpy only) is the toolkit's one statistics module, on the lowest floor."""
from __future__ import annotations

import ast
import importlib.util
from collections import defaultdict
from pathlib import Path

import pytest

import narrow_road

PKG = Path(narrow_road.__file__).resolve().parent

# floors, lowest first: a module's floor is that of its sub-package (or single module) under narrow_road
LAYERS = [
    {"", "files", "blas", "stats"},  # the package root (names the providers, registers gym ids), file writing, BLAS
                                     # threads, statistics (intervals and tests)
    {"grid"},
    {"data"},
    {"policy", "registry", "policy_folders"},   # policy_folders: saved policies' manifests and digests
    {"agents"},                     # the agents people met: rules, tables, random, as played (no model of people)
    {"humans"},                     # models of people, fitted and validated against those agents
    {"planning", "equilibria"},     # agents that plan with a model of people inside; best responses
    {"experiments", "scenario", "recording"},
    {"rl"},
    {"study"},
    {"cli"},
]
# third-party packages heavy enough to import only where used (seconds of start-up between them; numpy
# and gymnasium: 0.3-0.5 s each, more than `narrow-road --help` may take), and the standard library's process
# pools (multiprocessing and concurrent.futures: 25-40 ms, a tenth of a short `evaluate`, which runs in one)
HEAVY = {"numpy", "gymnasium", "torch", "stable_baselines3", "sb3_contrib", "highway_env", "ray", "scipy", "matplotlib", "pandas",
         "rerun", "pyarrow", "pettingzoo", "fastapi", "starlette", "pydantic", "sqlalchemy", "uvicorn", "psycopg",
         "pygame", "selenium", "typer", "click", "rich", "multiprocessing", "concurrent"}
# cycles (all import levels) that are known and owned: each entry names its owner, who removes it (their
# modules' function-level imports are left to the owner too) - none today
KNOWN_CYCLES: list[set[str]] = []
# imports up a floor that are known and owned (the same authors): (module, target) - none today
KNOWN_UPWARD: set[tuple[str, str]] = set()
# packages of one floor importing each other, known and owned (none today)
KNOWN_PACKAGE_CYCLES: list[set[str]] = []
# imports by name outside the package root, known and owned (none today)
KNOWN_BY_NAME: set[str] = set()
# function-level imports of the package's own light modules, there for the start-up of a short command alone
# (module, target), each with a comment saying so: `narrow-road evaluate --episodes 1000` (target < 0.5 s, numpy
# alone 0.2-0.3 s) loads the dataset writer only for --out, and playing a conditional model (the default study
# humans) does not load the study export's reader that only its fit uses.  Moving that code out of the module would
# split one concept over two modules for a few milliseconds; this keeps the exception to named edges (the engine
# builds game records only when games are recorded).
LAZY_FOR_STARTUP: set[tuple[str, str]] = {("narrow_road.cli.evaluation_run", "narrow_road.data.io"),
                                          ("narrow_road.humans.conditional", "narrow_road.data.study"),
                                          ("narrow_road.experiments.engine", "narrow_road.data.records")}


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PKG.rglob("*.py")):
        parts = list(p.relative_to(PKG.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


MODS = _modules()


def _resolve(name: str) -> str:
    while name and name not in MODS:
        name = name.rpartition(".")[0]
    return name


def _imports(mod: str):
    """(target module or '!heavy', function_level, node, source lines) of every import in ``mod``."""
    path = MODS[mod]
    src = path.read_text(encoding="utf-8")
    lines = src.splitlines()
    out = []

    def walk(node, func):
        for ch in ast.iter_child_nodes(node):
            inner = func or isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(ch, ast.Import):
                for a in ch.names:
                    top = a.name.split(".")[0]
                    if top == "narrow_road":
                        out.append((_resolve(a.name), func, ch))
                    elif top in HEAVY:
                        out.append(("!" + top, func, ch))
            elif isinstance(ch, ast.ImportFrom):
                if ch.level:
                    out.append(("!relative", func, ch))
                elif ch.module and ch.module.split(".")[0] == "narrow_road":
                    for a in ch.names:
                        full = f"{ch.module}.{a.name}"
                        out.append((full if full in MODS else _resolve(ch.module), func, ch))
                elif ch.module and ch.module.split(".")[0] in HEAVY:
                    out.append(("!" + ch.module.split(".")[0], func, ch))
            walk(ch, inner)

    walk(ast.parse(src), False)
    return [(t, f, n, "\n".join(lines[n.lineno - 1:n.end_lineno])) for t, f, n in out]


IMPORTS = {m: _imports(m) for m in MODS}


def _floor(mod: str) -> int | None:
    parts = mod.split(".")
    name = parts[1] if len(parts) > 1 else ""
    for i, floor in enumerate(LAYERS):
        if name in floor:
            return i
    return None


def _parents(mod: str) -> list[str]:
    p = mod.split(".")
    return [".".join(p[:i]) for i in range(1, len(p))]


def _edges(module_level_only: bool) -> dict[str, set[str]]:
    """mod -> modules its import runs: the targets and the package __init__s importing them initialises."""
    g = defaultdict(set)
    for m, imps in IMPORTS.items():
        mine = set(_parents(m)) | {m}
        for t, func, _, _ in imps:
            if t.startswith("!") or (module_level_only and func):
                continue
            if t != m:
                g[m].add(t)
            g[m].update(p for p in _parents(t) if p in MODS and p not in mine)
    return g


def _cycles(g: dict[str, set[str]], nodes) -> list[set[str]]:
    """Strongly connected components with more than one node (iterative Tarjan)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for root in nodes:
        if root in index:
            continue
        work = [(root, iter(sorted(g.get(root, ()))))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(g.get(w, ())))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = set()
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.add(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(comp)
    return out


def _heavy_at_import() -> dict[str, set[str]]:
    """The heavy third-party packages importing each module loads (module-level imports, transitively)."""
    g = _edges(module_level_only=True)
    direct = {m: {t[1:] for t, func, _, _ in imps if t.startswith("!") and not func and t != "!relative"}
              for m, imps in IMPORTS.items()}
    out = {}
    for m in MODS:
        seen, todo = set(), [m]
        while todo:
            x = todo.pop()
            if x not in seen:
                seen.add(x)
                todo.extend(g.get(x, ()))
        out[m] = set().union(*(direct.get(x, set()) for x in seen))
    return out


def test_every_module_has_a_floor():
    lost = sorted(m for m in MODS if _floor(m) is None)
    assert not lost, f"modules in no layer (add their package to LAYERS in {__file__}): {lost}"


def test_no_module_imports_from_a_higher_floor():
    bad = []
    for m, imps in IMPORTS.items():
        for t, func, node, _ in imps:
            if t == "!relative":
                bad.append(f"{m}:{node.lineno} relative import (use the full narrow_road.* name)")
            elif not t.startswith("!") and _floor(t) > _floor(m) and (m, t) not in KNOWN_UPWARD:
                bad.append(f"{m}:{node.lineno} imports {t} ({'in a function' if func else 'at the top'}): "
                           f"floor {_floor(m)} reaches up to floor {_floor(t)}")
    assert not bad, "imports that reach up a floor:\n  " + "\n  ".join(bad)


def test_nothing_imports_the_command_line():
    bad = [f"{m}:{n.lineno}" for m, imps in IMPORTS.items() if not m.startswith("narrow_road.cli")
           for t, _, n, _ in imps if t.startswith("narrow_road.cli")]
    assert not bad, f"library modules importing narrow_road.cli: {bad}"


def test_no_import_cycles_between_modules():
    found = _cycles(_edges(module_level_only=False), sorted(MODS))
    new = [sorted(c) for c in found if not any(c <= k for k in KNOWN_CYCLES)]
    assert not new, f"import cycles (counting function-level imports): {new}"
    # a known cycle that is gone must leave KNOWN_CYCLES, so the list never hides a new one
    stale = [sorted(k) for k in KNOWN_CYCLES if not any(k <= c for c in found)]
    assert not stale, f"KNOWN_CYCLES lists cycles that no longer exist; remove them: {stale}"


def test_no_module_level_import_cycles():
    assert not _cycles(_edges(module_level_only=True), sorted(MODS))


def test_no_cycles_between_packages_of_one_floor():
    g = defaultdict(set)
    for m, ts in _edges(module_level_only=False).items():
        for t in ts:
            pm, pt = m.split(".")[:2], t.split(".")[:2]
            if pm != pt and _floor(m) == _floor(t):
                g[".".join(pm)].add(".".join(pt))
    cyc = _cycles(g, sorted(g))
    known = [{".".join(x.split(".")[:2]) for x in k} for k in KNOWN_CYCLES] + KNOWN_PACKAGE_CYCLES
    cyc = [sorted(c) for c in cyc if not any(c <= k for k in known)]
    assert not cyc, f"packages of one floor importing each other: {cyc}"


def _comment_above(mod: str, node) -> str:
    """The comment lines right above an import (a reason too long for the import's own line)."""
    lines = MODS[mod].read_text(encoding="utf-8").splitlines()[:node.lineno - 1]
    out = []
    while lines and lines[-1].strip().startswith("#"):
        out.append(lines.pop())
    return "\n".join(out)


def test_lazy_for_startup_lists_only_function_level_imports_that_exist():
    found = {(m, t) for m, imps in IMPORTS.items() for t, func, _, _ in imps if func}
    assert LAZY_FOR_STARTUP <= found, f"LAZY_FOR_STARTUP names imports that are gone: {LAZY_FOR_STARTUP - found}"


def test_function_level_imports_only_for_heavy_dependencies():
    heavy = _heavy_at_import()
    bad = []
    for m, imps in IMPORTS.items():
        for t, func, node, text in imps:
            if not func or t == "!relative":
                continue
            where = f"{m}:{node.lineno}"
            if t.startswith("!"):
                if "#" not in text:
                    bad.append(f"{where} imports {t[1:]} in a function without a comment saying why")
                continue
            if any(m in k for k in KNOWN_CYCLES) or (m, t) in KNOWN_UPWARD:
                continue        # the owner of the cycle (or upward import) moves these when it breaks it
            if (m, t) in LAZY_FOR_STARTUP:
                if "#" not in text and "#" not in _comment_above(m, node):
                    bad.append(f"{where} imports {t} in a function for start-up without a comment saying so")
                continue
            extra = heavy[t] - heavy[m]
            if not extra:
                bad.append(f"{where} imports {t} in a function; it loads nothing heavy: import it at the top")
            elif "#" not in text:
                bad.append(f"{where} imports {t} (loads {', '.join(sorted(extra))}) without a comment saying why")
    assert not bad, "function-level imports:\n  " + "\n  ".join(bad)


def test_only_the_package_root_imports_by_name():
    bad = []
    for m, path in MODS.items():
        if m == "narrow_road" or m in KNOWN_BY_NAME:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call):
                f = node.func
                name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
                if name in ("import_module", "__import__"):
                    bad.append(f"{m}:{node.lineno}")
    assert not bad, f"imports by name outside narrow_road/__init__.py (name them in SPEC_PROVIDERS): {bad}"


@pytest.mark.parametrize("provider", narrow_road.SPEC_PROVIDERS)
def test_every_spec_provider_is_a_module_above_the_registry(provider):
    assert importlib.util.find_spec(provider) is not None, provider
    assert _floor(provider) > _floor("narrow_road.registry")


def test_the_layer_check_sees_a_violation(tmp_path):
    """The checker itself: an upward import inside a function and a two-module cycle are found."""
    global IMPORTS
    saved = IMPORTS
    try:
        IMPORTS = {**saved, "narrow_road.grid.rules": saved["narrow_road.grid.rules"]
                   + [("narrow_road.cli", True, ast.parse("import narrow_road.cli").body[0], "")]}
        with pytest.raises(AssertionError, match="reaches up"):
            test_no_module_imports_from_a_higher_floor()
        IMPORTS = {**saved, "narrow_road.grid.rules": saved["narrow_road.grid.rules"]
                   + [("narrow_road.grid.states", False, ast.parse("import narrow_road.grid.states").body[0], "")]}
        with pytest.raises(AssertionError):
            test_no_module_level_import_cycles()
    finally:
        IMPORTS = saved
