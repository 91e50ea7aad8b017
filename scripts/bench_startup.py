"""Start-up time of the command line: ours beside the previous way, median of several runs, and the ratio.

    python scripts/bench_startup.py [--runs 7] [--baseline REF]

Each command runs in a fresh interpreter (``python -m narrow_road.cli ...``, what the ``narrow-road``
script does) with this checkout on PYTHONPATH, and once more with the *baseline* on PYTHONPATH: the
package as it was at git REF (default: the commit before the one that added ``narrow_road/files.py``,
the start of the lazy-import work, when the CLI imported scipy.stats and highway-env at start), exported to a temporary folder with ``git archive``.  Without git,
the baseline is this checkout plus ``import scipy.stats, highway_env`` - what the old start-up also paid.
Runs alternate ours / baseline, so machine load is shared fairly; the ratio is baseline / ours.  Both
trees get a byte-code cache (in a temporary folder, whatever PYTHONDONTWRITEBYTECODE says), as an
installed package has; ``--no-cache`` gives neither tree one (a first call; the dependencies keep theirs).

Targets (issue 10): ``narrow-road --help`` under 0.3 s, ``narrow-road evaluate --episodes 1000`` under 0.5 s.
``--json [PATH]`` writes the rows (ids ``startup.*``, see ``scripts/benchjson.py``); ``--quick`` takes the
median of 3 runs.

Measured 2026-12-17 against this session's start (``--baseline 81ff2ed``), on 2 shared cores at load 6.7-10.5
(every helper benchmarking at once: the walls are 3-4x a quiet machine's, so read the CPU columns and the
ratios; ``python -c 'import numpy'`` alone took 0.24-0.35 s of CPU in the same runs, 0.22 s quiet).
Median of 5, three runs (ours CPU / baseline CPU, ratio of CPU):

==================================  ====================  ====================  ====================
command                             run 1 (load 10.5)     run 2 (load 6.7)      run 3 (load 6.7-8.1)
==================================  ====================  ====================  ====================
``--help``                          0.090 / 0.093         0.088 / 0.090         0.118 / 0.117
``evaluate`` careful vs mixed       0.480 / 0.771  1.6x   0.589 / 0.736  1.25x  0.597 / 0.820  1.4x
``evaluate`` careful vs study       0.464 / 0.713  1.5x   0.568 / 0.837  1.5x   0.530 / 0.668  1.3x
3 agents vs study, ``--json``       0.718 / 1.026  1.4x   0.752 / 1.006  1.3x   0.736 / 0.962  1.3x
3 agents vs study, table output     0.721 / 1.333  1.85x  0.834 / 1.043  1.25x  0.907 / 1.155  1.3x
==================================  ====================  ====================  ====================

``--no-cache`` (median of 3, load 7.5): careful vs mixed 0.876 / 0.983, vs study 0.821 / 1.065, 3 agents
1.071 / 1.165 s CPU.  Ours minus ``import numpy`` is 0.20-0.24 s of CPU for one agent vs study (the
baseline's 0.33-0.49 s); what remains: the 2,000-resample bootstraps (12 multinomial draws, most of the
3-agent run's evaluation), the humans package's imports (``study`` loads the fitting code: bc ->
calibrate -> populations, players, laplace), about 35 dataclasses created at import.

Measured 2026-12-17 (the next session) against its start (``--baseline c22d192``), two runs at load 21 and 9
(six helpers at work: read the CPU columns), ours CPU / baseline CPU (wall ours / baseline):

==================================  ============================  ============================
command                             run 1 (load 16-21, median 5)  run 2 (load 9-10, median 7)
==================================  ============================  ============================
``--help``                          0.117 / 0.109 (0.57 / 0.45)   0.114 / 0.109 (0.30 / 0.28)
``evaluate`` careful vs mixed       0.690 / 0.640 (2.9 / 2.5)     0.695 / 0.704 (2.0 / 2.0)
``evaluate`` careful vs study       0.549 / 0.596 (2.2 / 2.2)     0.675 / 0.653 (2.0 / 1.7)
3 agents vs study, ``--json``       0.774 / 0.958 (3.8 / 3.6)     0.707 / 0.858 (2.1 / 2.6)
3 agents vs study, table output     0.919 / 1.053 (3.6 / 4.0)     0.863 / 1.035 (2.7 / 3.2)
``drive --episodes 10``             1.460 / 4.013 (3.7 / 11.4)    1.301 / 3.709 (3.7 / 10.1)
==================================  ============================  ============================

The three-agent rows lose the 12 multinomial bootstrap draws (the comparisons' percentile bootstrap is
computed exactly at 1,000 games: :func:`narrow_road.stats.exact_bootstrap_diff_ci`; 0.14 -> 0.016 s); ``drive``
no longer imports highway-env, gymnasium or multiprocessing on the batched road.  The one-agent rows are
unchanged: numpy's import is about half of them (``import numpy``: 0.32-0.40 s CPU in these runs), the
rest the humans package (every model of people is imported for any humans SPEC, ~25 ms quiet), the
engine's 50 steps against ``mixed`` (~40 ms quiet, most of it the long tail of a few games) and our
modules' imports.

Then (helper start2): a humans or agent SPEC imports only its provider module (the ``narrow_road.humans`` and
``narrow_road.agents`` packages import nothing), a recipe only its module (``narrow_road.RECIPE_INDEX``) and a
model file's format only its module (``narrow_road.MODEL_FORMATS``): ``mixed`` no longer loads the study model,
the trait / lapse / adaptive models; ``careful`` not the played agents; ``study`` not the adaptive people.
Ours CPU / baseline CPU (wall ours / baseline), median of 5 / 5 / 9 runs, the quietest session hour:

==================================  ============================  ============================  ============================
against ``c22d192``                 run 1 (load 3.2)              run 2 (load 2.6)              run 3 (load 2.2, median 9)
==================================  ============================  ============================  ============================
``--help``                          -                             0.123 / 0.123 (0.13 / 0.13)   -
``evaluate`` careful vs mixed       0.365 / 0.394 (0.38 / 0.41)   0.606 / 0.674 (0.94 / 1.09)   0.513 / 0.623 (0.53 / 0.65)
``evaluate`` careful vs study       0.421 / 0.465 (0.64 / 0.66)   0.623 / 0.643 (0.82 / 0.92)   0.513 / 0.520 (0.53 / 0.54)
3 agents vs study, ``--json``       0.579 / 0.777 (0.76 / 1.06)   0.720 / 0.830 (0.74 / 0.95)   -
==================================  ============================  ============================  ============================

Against ``622b144`` (just before these changes; median of 7, load 2.0-2.5): careful vs mixed 0.530 / 0.592 s CPU
(0.53 / 0.60 wall), careful vs study 0.544 / 0.562 (0.58 / 0.66).  ``import numpy`` was 0.36-0.43 s CPU in
these runs.  What ``study`` still imports and does not use: the recipe fitting (study_model's ``fit_member``
needs bc, and every recipe module imports ``humans.recipe``, whose own recipes import bc -> calibrate,
players, laplace, populations: ~25 ms at load 2), the last step being to move ``fit_member`` / ``fit_recipe``
/ the study recipes out of ``study_model`` and the registry core out of ``recipe``; about 40 dataclasses.

Then (helper start3, next session): ``study`` loads none of the fitting code (its recipes are
``humans/study_recipes.py``, the recipe registry ``humans/recipe_registry.py``, the lapse variant a
``narrow_road.MODEL_FORMATS`` entry), ``evaluate`` loads ``data.io`` only for ``--out``, the study's chain tables
are built with one table-sized array instead of four (``ensemble.legal_cumsum``, bit for bit numpy's arithmetic)
straight into ``run_chain``'s layout, and the shipped tables are memory-mapped: 49 -> 33 of our modules and 34 ->
22 dataclasses on the path of ``evaluate --agent careful``.  Against ``b45d175``, ``--quick`` (median of 3), ours CPU /
baseline CPU (wall ours / baseline); two helpers benchmarking beside it (load 4-5: the walls are twice the CPU):

==================================  ============================  ============================  ============================
command                             run 1 (load 3.8-4.3)          run 2 (load 4.3-4.9)          ``--no-cache`` (load 4.4-5.0)
==================================  ============================  ============================  ============================
``--help``                          0.115 / 0.249 (0.23 / 0.50)   0.109 / 0.236 (0.27 / 0.57)   0.169 / 0.322 (0.48 / 1.06)
``evaluate`` careful vs mixed       0.563 / 1.033 (1.13 / 2.11)   0.492 / 0.929 (1.26 / 2.32)   0.730 / 1.287 (2.94 / 3.46)
``evaluate`` careful vs study       0.499 / 0.946 (1.24 / 2.21)   0.511 / 0.919 (1.30 / 2.32)   0.717 / 1.451 (1.56 / 3.19)
3 agents vs study, ``--json``       0.637 / 2.142 (1.59 / 5.36)   0.704 / 1.827 (1.70 / 4.38)   0.771 / 2.149 (1.71 / 3.88)
3 agents vs study, table output     0.739 / 2.002 (1.39 / 3.50)   0.866 / 2.215 (2.15 / 5.10)   -
``drive --episodes 10``             1.114 / 3.729 (2.21 / 6.71)   1.425 / 5.125 (2.80 / 12.8)   -
==================================  ============================  ============================  ============================

``python -c 'import numpy'`` took 0.35-0.37 s CPU (0.54-1.01 wall) in those runs, ``python -c pass`` 0.07-0.10: numpy
is about 70% of the study row.  Against this session's start (``--baseline d41a375``, load 4.4): careful vs study
0.514 / 0.620 s CPU, 3 agents 0.577 / 0.675, ``--help`` 0.109 / 0.110.  In one process (``import`` and call times,
median of 5, two runs at load 3.4 and 5-6), ours / d41a375 in ms CPU: our imports beyond numpy (the CLI,
``evaluation_run``, ``study_model``) 87 / 135 and 66 / 89; the work (make the agent and humans, 1,000 episodes, the
JSON) 100 / 158 and 72 / 93, of which 22-25 ms is ``numpy.random``'s own import.  Without a byte-code cache (what
``PYTHONDONTWRITEBYTECODE=1`` gives every run of an editable checkout) compiling our modules adds 0.15-0.3 s CPU:
``python -m compileall -q narrow_road`` once, and even that environment reads the cache.

Then (helper startup4, 2026-12-17): each command runs what the console script runs - the tree's
``narrow_road.cli.entry`` (pyproject: ``narrow-road = narrow_road.cli:entry``), ``main`` in older trees.  After a plain
``evaluate`` that ran to its end, ``entry`` flushes stdout / stderr, runs the atexit handlers and ends the process with
``os._exit(0)``: the interpreter's teardown (freeing every module and object) is 30-45 ms of CPU once numpy is loaded
(``python -c 'import numpy'``: ~35 ms after its last line), a tenth of the run.  Also: ``mixed``'s types are mixed and
drawn in one pass per step (1.02-1.04x on a warm 1,000-game run), the per-state tables are built on the (agent,
human) pairs and repeated (first build 10-13.6 ms against 13-19), and the engine loads ``data.records`` only when it
records games.  Against ``e5abdf2`` (the session's start), ours CPU / baseline CPU (wall ours / baseline), alternating
fresh processes; the machine's speed moved between runs (``import numpy`` 0.23-0.28 s CPU), the ratios less:

==================================  ============================  ============================  ============================
command                             run 1 (load 1.1, median 15)   run 2 (load 1.0, median 15)   run 3 (load 0.8-1.0, median 7)
==================================  ============================  ============================  ============================
``--help``                          -                             -                             0.092 / 0.089 (0.09 / 0.09)
``evaluate`` careful vs mixed       0.311 / 0.370 (0.31 / 0.37)   0.409 / 0.482 (0.41 / 0.48)   0.335 / 0.450 (0.34 / 0.45)
``evaluate`` careful vs study       0.363 / 0.356 (0.36 / 0.36)   0.386 / 0.445 (0.39 / 0.45)   0.279 / 0.339 (0.28 / 0.34)
3 agents vs study, ``--json``       -                             -                             0.495 / 0.419 (0.50 / 0.42)
==================================  ============================  ============================  ============================

A fourth run (median 7, load 1.0): mixed 0.396 / 0.493, study 0.315 / 0.312, 3 agents 0.425 / 0.513.  What remains
of careful vs mixed beyond ``import numpy`` (~0.17 s quiet) and the interpreter (~0.05 s): ``numpy.random``'s import
(~20 ms, at the first generator), our modules' imports (~35 ms: ``stats`` ~9 with its six frozen dataclasses,
``streaming`` ~4.5, ``grid.rules`` ~4, ``players`` ~4, ``engine`` ~3.5), the per-state tables (~10 ms) and the
careful agent's table (~5-7 ms, most of it ``reachable_velocity_states``), and 50 steps of the six types (~45 ms
warm, no single hot spot).
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import benchjson

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = {
    "--help": ["--help"],
    "evaluate --episodes 1000": ["evaluate", "--agent", "careful", "--humans", "mixed", "--episodes", "1000",
                                 "--json"],
    "evaluate (study) 1000": ["evaluate", "--agent", "careful", "--episodes", "1000", "--json"],
    # the README's three agents against the default study humans: two planned agents (solved MDPs)
    "evaluate 3 agents (study) 1000": ["evaluate", "--agent", "sarl", "--agent", "vel-vi", "--agent", "careful",
                                       "--episodes", "1000", "--json"],
    "evaluate 3 agents, table output": ["evaluate", "--agent", "sarl", "--agent", "vel-vi", "--agent", "careful",
                                        "--episodes", "1000"],
    # the continuous road's headless drive at its defaults (the batched road, careful vs grid:study): start-up
    # plus ten short episodes; no target in the issue (its point: no highway-env for the batched road)
    "drive --episodes 10": ["drive", "--episodes", "10", "--json"],
}
TARGETS = {"--help": 0.3, "evaluate --episodes 1000": 0.5, "evaluate (study) 1000": 0.5,
           "evaluate 3 agents (study) 1000": 0.5, "evaluate 3 agents, table output": 0.5, "drive --episodes 10": None}
# peers: a bare interpreter, and importing gymnasium (what every RL toolkit's start-up pays)
PEERS = {"python -c pass": "pass", "python -c 'import numpy'": "import numpy",
         "python -c 'import gymnasium'": "import gymnasium"}
HEAVY = "import scipy.stats, highway_env  # the old start-up's heavy imports\n"
# a git baseline older than c41c90e patches typer 0.29's flag help on import (cli.vocab.plain_flags) and fails
# under the venv's typer 0.28, which lacks the patched method: mark the patch as done (it only changes --help's
# look; the old CLI imports typer at start anyway).  Or run the baseline under its own venv (--baseline-python).
TYPER_028 = "c41c90e"     # the first tree that runs under typer 0.28 as it is (no OLD_TYPER needed)
OLD_TYPER = ("try:\n    from typer import core as _core\n    _core.TyperOption._narrow_road_plain_flags = True\n"
             "except ImportError:\n    pass\n")


def _git(*args: str) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], check=True, capture_output=True, text=True).stdout.strip()


def _older_than(ref: str | None, commit: str) -> bool:
    """``ref`` (None: the default baseline, older than every such commit) does not contain ``commit``."""
    if ref is None:
        return True
    try:
        return subprocess.run(["git", "-C", str(ROOT), "merge-base", "--is-ancestor", commit, ref],
                              capture_output=True).returncode != 0
    except OSError:
        return True


def baseline_tree(ref: str | None, into: Path) -> tuple[Path | None, str]:
    """Export the package at ``ref`` into ``into``; (None, why) when git cannot."""
    try:
        if ref is None:
            added = _git("log", "--diff-filter=A", "--format=%H", "--", "narrow_road/files.py").splitlines()
            ref = f"{added[-1]}^" if added else "HEAD"
        sha = _git("rev-parse", "--short", ref)
        data = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", ref, "narrow_road"],
                              check=True, capture_output=True).stdout
    except (OSError, subprocess.CalledProcessError, IndexError) as e:
        return None, f"no git baseline ({e}); baseline = ours + {HEAVY.split('#')[0].strip()}"
    into.mkdir(parents=True, exist_ok=True)
    tar = into / "base.tar"
    tar.write_bytes(data)
    with tarfile.open(tar) as t:
        t.extractall(into, filter="data")
    return into, f"git {ref} ({sha})"


EXPORT = ROOT.parent / "shared" / "data" / "seed-study" / "road-game-export.json"
PYCACHE: str | None = None      # byte-code cache of both trees (as an installed package has one)


CPU: list[float] = []      # CPU seconds (user + system) of the last run_once's child


PYTHON = {"ours": sys.executable, "baseline": sys.executable}    # interpreters (venvs) of the two sides


def run_once(pythonpath: Path, args: list[str], prelude: str = "", code: str | None = None,
             python: str | None = None) -> float:
    import resource
    if code is None:
        # what the console script runs: the tree's ``entry`` (pyproject's ``narrow-road = narrow_road.cli:entry``:
        # main, then the end without the interpreter's teardown after a plain command), ``main`` in older trees
        code = prelude + ("import sys\nfrom narrow_road import cli\nsys.argv = ['narrow-road'] + sys.argv[1:]\n"
                          "getattr(cli, 'entry', cli.main)()\n")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONDONTWRITEBYTECODE", "PYTHONPYCACHEPREFIX")}
    env.update(PYTHONPATH=str(pythonpath), COLUMNS="120")
    if PYCACHE is None:     # --no-cache: both trees compiled from source every time (their dependencies keep theirs)
        env["PYTHONDONTWRITEBYTECODE"] = "1"
    else:
        env["PYTHONPYCACHEPREFIX"] = PYCACHE
    if "NARROW_ROAD_STUDY_EXPORT" not in env and EXPORT.is_file():
        env["NARROW_ROAD_STUDY_EXPORT"] = str(EXPORT)    # both trees find the same study export
    t0 = time.perf_counter()
    # cwd = the tree measured: ``python -c`` puts the working folder first on sys.path, so running both
    # sides from this checkout measured this checkout twice
    r = subprocess.run([python or PYTHON["ours"], "-c", code, *args], env=env, stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE, cwd=pythonpath)
    dt = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    CPU[:] = [after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime]
    if r.returncode not in (0,):
        raise SystemExit(f"{' '.join(args)} failed ({r.returncode}): {r.stderr.decode()[-400:]}")
    return dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7, help="runs of each command on each side (median)")
    ap.add_argument("--baseline", default=None,
                    help="git REF of the previous way (default: the commit before narrow_road/files.py was added)")
    ap.add_argument("--baseline-python", default=sys.executable,
                    help="interpreter of the baseline side (e.g. a venv with the dependencies it had)")
    ap.add_argument("--commands", default=None,
                    help="comma-separated names of COMMANDS to run (default all)")
    ap.add_argument("--no-cache", action="store_true",
                    help="no byte-code cache for either tree (a first call; the dependencies keep their own)")
    benchjson.add_arguments(ap)
    a = ap.parse_args()
    if a.quick:
        a.runs = min(a.runs, 3)
    PYTHON["baseline"] = a.baseline_python
    commands = COMMANDS if a.commands is None else {k: COMMANDS[k] for k in a.commands.split(",")}
    if a.runs < 1:
        raise SystemExit("--runs must be >= 1")
    global PYCACHE
    with tempfile.TemporaryDirectory() as tmp:
        PYCACHE = None if a.no_cache else str(Path(tmp) / "pycache")
        base, label = baseline_tree(a.baseline, Path(tmp) / "base")
        prelude = ((OLD_TYPER if PYTHON["baseline"] == PYTHON["ours"] and _older_than(a.baseline, TYPER_028) else "")
                   if base is not None else HEAVY)
        base = base or ROOT
        for args in commands.values():          # warm the byte-code caches of both trees
            run_once(ROOT, args)
            run_once(base, args, prelude, python=PYTHON["baseline"])
        print(f"start-up, median of {a.runs} runs{', no byte-code cache' if a.no_cache else ''}, wall and CPU "
              f"(user + system) seconds; load "
              f"{os.getloadavg()[0]:.1f}; baseline: {label}"
              + ("" if PYTHON["baseline"] == PYTHON["ours"] else f" under {PYTHON['baseline']}"))
        print(f"{'command':<44}{'ours wall':>10}{'cpu':>7}{'baseline wall':>15}{'cpu':>7}{'ratio':>8}"
              f"{'target':>8}")
        for name, args in commands.items():
            ours, theirs, oc, bc = [], [], [], []
            for _ in range(a.runs):
                ours.append(run_once(ROOT, args))
                oc.append(CPU[0])
                theirs.append(run_once(base, args, prelude, python=PYTHON["baseline"]))
                bc.append(CPU[0])
            mo, mb = statistics.median(ours), statistics.median(theirs)
            target = TARGETS[name]
            ok = "" if target is None else "ok" if mo < target else "over"
            print(f"{'narrow-road ' + name:<44}{mo:>10.3f}{statistics.median(oc):>7.3f}{mb:>15.3f}"
                  f"{statistics.median(bc):>7.3f}{mb / mo:>7.1f}x{'-' if target is None else f'{target:.1f}':>7} {ok}")
            slug = "-".join("".join(c if c.isalnum() else " " for c in name).split())
            slug += "-no-cache" if a.no_cache else ""
            benchjson.row(f"startup.{slug}", f"narrow-road {name}, fresh process"
                          f"{', no byte-code cache' if a.no_cache else ''}, median of {a.runs}", mo, "s wall",
                          peer=mb, peer_name=f"baseline {label.split()[-1].strip('()')}", better="lower",
                          target=None if target is None else f"< {target}", cpu=statistics.median(oc),
                          peer_cpu=statistics.median(bc))
        for name, code in PEERS.items():     # peers, in the same run
            w, c = [], []
            for _ in range(a.runs):
                w.append(run_once(ROOT, [], code=code))
                c.append(CPU[0])
            print(f"{'peer: ' + name:<44}{statistics.median(w):>10.3f}{statistics.median(c):>7.3f}")


if __name__ == "__main__":
    benchjson.run(main)
