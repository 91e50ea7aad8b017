"""The README's speed table, generated from the benchmarks' rows (``scripts/bench_*.py --json``).

    python scripts/speed_table.py                      # every bench of BENCHES 3 times, then the README table
    python scripts/speed_table.py --bench scenario --bench rl --runs 3 [--quick]
    python scripts/speed_table.py --render             # only regenerate the table from the stored results
    python scripts/speed_table.py --check              # exit 1 when the README's table is stale
    python scripts/speed_table.py --list               # the benches and the arguments they run with

Runs: for each of ``--runs`` rounds, each chosen bench runs in a fresh process (``python scripts/bench_X.py
ARGS --json TMP``, this checkout on PYTHONPATH; rounds alternate the benches so a change of load falls on all
of them), and its document (rows, commit, date, load; ``scripts/benchjson.py``) is appended to ``--results``
(default ``benchmarks/speed-results.json``), written atomically after every bench, so an interrupted pass
keeps what it measured.  A bench that fails is reported (the end of its output) and the pass goes on.
Progress goes to stderr, one line per bench; ``--verbose`` passes the benches' own printout through.

The table: one line per row id, from that row's runs at its newest commit (full-size runs preferred over
``--quick`` ones at the same commit), the last three of them: ours and the peer as min-max, the ratio (how
many times better ours is: a rate ours / peer, a time peer / ours) as min-max, the target and whether all,
some or none of those runs met it, the load range (1-min load average when the row was measured) and the
runs used.  It is written between ``<!-- speed-table:begin -->`` and ``<!-- speed-table:end -->`` in
``--readme`` (default README.md) and nothing else of the file changes.

What a pass costs (2026-12-17, 2 cores shared with six other jobs, load 6-18): one ``--quick`` round of every
bench took 42 min wall and 10.7 min of CPU (the benches are single-threaded, plus about a minute of the study
server's paced load), so on a quiet machine a ``--quick`` round is about 12 min and three about 35 min.  A
full-size round is estimated at 35-40 min on a quiet machine (PPO 50k steps x 3, 1e8 episodes x 2, the old
``human-ll`` and ``study`` fits, 7-run start-up medians): about 2 h for three.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "scripts"
BEGIN, END = "<!-- speed-table:begin -->", "<!-- speed-table:end -->"
DEFAULT_RESULTS = ROOT / "benchmarks" / "speed-results.json"
DEFAULT_README = ROOT / "README.md"
KEEP = 3          # runs per row in the table

# name -> (script, arguments the table runs it with); the default pass runs them all in this order
BENCHES: dict[str, tuple[str, list[str]]] = {
    "startup": ("bench_startup.py", ["--baseline", "b45d175"]),
    "planning": ("bench_planning.py", []),
    "evaluate": ("bench_evaluate.py", []),
    "data": ("bench_data.py", []),
    "equilibria": ("bench_equilibria.py", []),
    "rl": ("bench_rl.py", []),
    "scenario": ("bench_scenario.py", ["--no-replay"]),     # the PPO-on-replayed-steps runs are not rows
    # the PPO rows alone at the size (50,000 steps) and evaluate's 3 agents x 1e6 alone, for a pass
    # that runs the rest --quick: a full-size run of a row is preferred over quick ones at the same commit
    "scenario-ppo": ("bench_scenario.py", ["--ppo-only", "--no-replay"]),
    "evaluate-study": ("bench_evaluate.py", ["--study-only"]),
    "rl-native": ("bench_rl.py", ["--native-only"]),          # (c) alone: the native vector envs' rows
    "recording": ("bench_recording.py", []),
    "humans-fit": ("bench_humans.py", ["--fit-ways", "--no-old"]),
    "humans-ll": ("bench_humans.py", ["--human-ll"]),
    "study": ("bench_study.py", []),
}


class ResultsError(ValueError):
    """A results file that cannot be read (the message names the file and where)."""


# ---- the results file -------------------------------------------------------------------------------------

def _is_num(x) -> bool:
    return x is None or (isinstance(x, (int, float)) and not isinstance(x, bool))


def check_results(doc, where: str = "results") -> list[dict]:
    """The runs of a results document, checked (ResultsError naming the run and row otherwise)."""
    if not isinstance(doc, dict) or not isinstance(doc.get("runs"), list):
        raise ResultsError(f"{where}: not a speed-results file (want an object with a 'runs' list)")
    for i, run in enumerate(doc["runs"], 1):
        if not isinstance(run, dict) or not isinstance(run.get("rows"), list):
            raise ResultsError(f"{where}: run {i}: want an object with a 'rows' list")
        for k in ("bench", "date"):
            if not isinstance(run.get(k), str):
                raise ResultsError(f"{where}: run {i}: '{k}' must be a string")
        for j, r in enumerate(run["rows"], 1):
            at = f"{where}: run {i} ({run['bench']}), row {j}"
            if not isinstance(r, dict):
                raise ResultsError(f"{at}: not an object")
            for k in ("id", "what", "units"):
                if not isinstance(r.get(k), str) or not r[k]:
                    raise ResultsError(f"{at}: '{k}' must be a non-empty string")
            for k in ("ours", "peer", "ratio", "load"):
                if not _is_num(r.get(k)):
                    raise ResultsError(f"{at} ({r['id']}): '{k}' must be a number or null")
            if r.get("target") is not None:
                try:
                    parse_target(r["target"])
                except ValueError as e:
                    raise ResultsError(f"{at} ({r['id']}): {e}") from None
    return doc["runs"]


def load_results(path: Path, missing_ok: bool = False) -> list[dict]:
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        if missing_ok:
            return []
        raise ResultsError(f"{path}: no such results file (run the benches first)") from None
    except OSError as e:
        raise ResultsError(f"{path}: cannot read ({e.strerror or e})") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise ResultsError(f"{path}: not JSON (line {e.lineno}, column {e.colno}: {e.msg})") from None
    return check_results(doc, str(path))


def write_results(path: Path, runs: list[dict]) -> None:
    sys.path.insert(0, str(ROOT))
    from narrow_road.files import write_atomic
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps({"schema": 1, "runs": runs}, indent=1, allow_nan=False) + "\n")


def append_run(path: Path, run: dict) -> None:
    """Add one bench run's document to the results file (read, append, atomic write)."""
    runs = load_results(path, missing_ok=True)
    check_results({"runs": [run]}, "the new run")
    write_results(path, runs + [run])


# ---- the table --------------------------------------------------------------------------------------------

def parse_target(t: str) -> tuple[str, str, float]:
    """``">= 20000"`` -> ("ours", ">=", 20000.0); ``"ratio >= 0.5"`` -> ("ratio", ">=", 0.5)."""
    parts = str(t).split()
    on = "ours"
    if len(parts) == 3 and parts[0] in ("ours", "ratio"):
        on, parts = parts[0], parts[1:]
    if len(parts) != 2 or parts[0] not in (">=", "<=", "<", ">"):
        raise ValueError(f"target {t!r}: want 'OP NUMBER' or 'ratio OP NUMBER' (OP one of >= <= < >)")
    try:
        value = float(parts[1])
    except ValueError:
        raise ValueError(f"target {t!r}: {parts[1]!r} is not a number") from None
    return on, parts[0], value


def _meets(r: dict, target: str) -> bool | None:
    on, op, value = parse_target(target)
    x = r.get(on)
    if x is None:
        return None
    return {">=": x >= value, "<=": x <= value, "<": x < value, ">": x > value}[op]


def _scale(hi: float) -> tuple[float, str]:
    a = abs(hi)
    if a >= 1e6:
        return 1e6, " M"
    if a >= 1e4:
        return 1e3, "k"
    return 1.0, ""


def _digits(x: float) -> int:
    """Decimals that give ``x`` three significant digits (none at 100 and above)."""
    return 0 if x == 0 or abs(x) >= 100 else max(0, 2 - math.floor(math.log10(abs(x))))


def fmt_range(lo: float | None, hi: float | None, suffix: str = "") -> str:
    """``96,000, 117,000`` -> ``96-117k``; one value when lo == hi; ``-`` when missing."""
    if lo is None or hi is None:
        return "-"
    s, unit = _scale(hi)
    d = _digits(hi / s)
    a, b = f"{lo / s:,.{d}f}", f"{hi / s:,.{d}f}"
    return (a if a == b else f"{a}-{b}") + unit + suffix


def _span(vals) -> tuple[float | None, float | None]:
    v = [x for x in vals if x is not None]
    return (min(v), max(v)) if v else (None, None)


def table_rows(runs: list[dict]) -> list[dict]:
    """One summary per row id: the runs used (last KEEP at the row's newest commit), ranges, target."""
    entries: dict[str, list[tuple[dict, dict]]] = {}
    for run in runs:
        for r in run["rows"]:
            entries.setdefault(r["id"], []).append((run, r))

    def key(run):
        return (run.get("commit") or "?") + ("+dirty" if run.get("dirty") else "")
    out = []
    for rid, es in entries.items():
        newest = key(es[-1][0])
        same = [e for e in es if key(e[0]) == newest]
        full = [e for e in same if not e[0].get("quick")]
        use = (full or same)[-KEEP:]
        last = use[-1][1]
        target = last.get("target")
        met = [_meets(r, target) for _, r in use] if target else []
        out.append({"id": rid, "bench": use[-1][0]["bench"], "what": last["what"], "units": last["units"],
                    "ours": _span(r.get("ours") for _, r in use), "peer": _span(r.get("peer") for _, r in use),
                    "peer_name": last.get("peer_name"), "ratio": _span(r.get("ratio") for _, r in use),
                    "load": _span(r.get("load") for _, r in use), "target": target,
                    "met": sum(bool(m) for m in met), "n": len(use), "commit": newest,
                    "quick": not full, "dates": (use[0][0]["date"], use[-1][0]["date"])})
    order: dict[str, int] = {}
    for i, (script, _) in enumerate(BENCHES.values()):
        order.setdefault(script.removesuffix(".py"), i)
    return sorted(out, key=lambda s: order.get(s["bench"], len(order)))     # stable: file order within a bench


def _target_cell(s: dict) -> str:
    if not s["target"]:
        return ""
    on, op, value = parse_target(s["target"])
    scale, unit = _scale(value)
    text = f"{'ratio ' if on == 'ratio' else ''}{op} {value / scale:,g}{unit}"
    verdict = "met" if s["met"] == s["n"] else "missed" if s["met"] == 0 else f"met {s['met']}/{s['n']}"
    return f"{text}: {verdict}"


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def render(runs: list[dict], results_name: str = "benchmarks/speed-results.json") -> str:
    """The markdown between the markers (without them): a note on how it was made, then the table."""
    rows = table_rows(runs)
    if not rows:
        return f"_No benchmark results in `{results_name}` yet: run `python scripts/speed_table.py`._\n"
    lines = [f"Generated by `python scripts/speed_table.py` from `{results_name}`; do not edit by hand. Per row: "
             f"the last {KEEP} runs at the row's newest commit (min-max); ratio = how many times better ours is than "
             "the peer in the same run (a rate ours / peer, a time peer / ours); load = 1-min load average "
             f"while the row ran, on {_cpus(runs)}.", "",
             "| row | what | units | ours | peer | ratio | target | load | runs |",
             "|---|---|---|---|---|---|---|---|---|"]
    for s in rows:
        peer = "-" if s["peer"][0] is None else f"{s['peer_name'] or 'peer'}: {fmt_range(*s['peer'])}"
        sha, _, dirty = s["commit"].partition("+")
        runs_cell = f"{s['n']}{' quick' if s['quick'] else ''} @{sha[:7]}{'+' + dirty if dirty else ''}"
        lines.append("| " + " | ".join(_cell(c) for c in (
            f"`{s['id']}`", s["what"], s["units"], fmt_range(*s["ours"]), peer, fmt_range(*s["ratio"], "x"),
            _target_cell(s), _load_cell(*s["load"]), runs_cell)) + " |")
    return "\n".join(lines) + "\n"


def _load_cell(lo, hi) -> str:
    if lo is None:
        return "-"
    a, b = f"{lo:.1f}", f"{hi:.1f}"
    return a if a == b else f"{a}-{b}"


def _cpus(runs: list[dict]) -> str:
    c = sorted({r.get("cpus") for r in runs if r.get("cpus")})
    return f"{'/'.join(map(str, c))} cores" if c else "an unknown machine"


def split_readme(text: str, where: str = "README.md") -> tuple[str, str, str]:
    """(before and including the begin marker's line, the table, from the end marker's line on)."""
    if text.count(BEGIN) != 1 or text.count(END) != 1:
        raise ResultsError(f"{where}: want exactly one {BEGIN} and one {END} (found {text.count(BEGIN)} and "
                           f"{text.count(END)})")
    b = text.index(BEGIN) + len(BEGIN)
    e = text.index(END)
    if e < b:
        raise ResultsError(f"{where}: {END} comes before {BEGIN}")
    nl = text.find("\n", b)
    head_end = len(text) if nl < 0 or nl >= e else nl + 1
    return text[:head_end], text[head_end:e], text[e:]


def updated_readme(text: str, table: str, where: str = "README.md") -> str:
    head, _, tail = split_readme(text, where)
    if not head.endswith("\n"):
        head += "\n"
    return head + table + tail


def is_stale(readme: Path, results: Path) -> bool:
    text = Path(readme).read_text()
    _, current, _ = split_readme(text, str(readme))
    return current != render(load_results(results), _rel(results))


def write_readme(readme: Path, results: Path) -> bool:
    """Regenerate the table in ``readme`` from ``results``; True if the file changed."""
    sys.path.insert(0, str(ROOT))
    from narrow_road.files import write_atomic
    text = Path(readme).read_text()
    new = updated_readme(text, render(load_results(results), _rel(results)), str(readme))
    if new != text:
        write_atomic(readme, new)
    return new != text


def _rel(p: Path) -> str:
    try:
        return str(Path(p).resolve().relative_to(ROOT))
    except ValueError:
        return Path(p).name


# ---- running the benches ----------------------------------------------------------------------------------

def run_bench(name: str, quick: bool, verbose: bool) -> dict:
    """One bench in a fresh process; its JSON document (with ``table`` = name) or RuntimeError."""
    script, args = BENCHES[name]
    with tempfile.TemporaryDirectory(prefix="speed-table-") as tmp:
        out = Path(tmp) / "rows.json"
        log = Path(tmp) / "log.txt"
        cmd = [sys.executable, str(SCRIPTS / script), *args, *(["--quick"] if quick else []), "--json", str(out)]
        env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        with open(log, "w") as f:
            if verbose:
                r = subprocess.run(cmd, cwd=ROOT, env=env, stdout=sys.stderr)
            else:
                r = subprocess.run(cmd, cwd=ROOT, env=env, stdout=f, stderr=subprocess.STDOUT)
        if r.returncode != 0 or not out.exists():
            tail = log.read_text()[-1500:] if not verbose else ""
            raise RuntimeError(f"{script} {' '.join(args)} exited with {r.returncode}\n{tail}")
        doc = json.loads(out.read_text())
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    doc["table"] = name
    # CPU seconds of the bench and its children: about the wall time it would take on a quiet machine
    doc["cpu_seconds"] = round(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime, 3)
    return doc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bench", action="append", default=None, metavar="NAME",
                    help=f"bench to run (repeatable; default all: {', '.join(BENCHES)})")
    ap.add_argument("--runs", type=int, default=3, help="rounds of the chosen benches (default 3)")
    ap.add_argument("--quick", action="store_true", help="run the benches with --quick (smaller sizes)")
    ap.add_argument("--results", type=Path, default=DEFAULT_RESULTS, help="the results file (appended per run)")
    ap.add_argument("--readme", type=Path, default=DEFAULT_README, help="the file holding the table's markers")
    ap.add_argument("--render", action="store_true", help="no runs: regenerate the table from --results")
    ap.add_argument("--check", action="store_true", help="no runs: exit 1 if the table is stale w.r.t. --results")
    ap.add_argument("--no-readme", action="store_true", help="run and store, do not touch --readme")
    ap.add_argument("--list", action="store_true", help="print the benches and their arguments")
    ap.add_argument("--verbose", action="store_true", help="pass the benches' own printout through (stderr)")
    a = ap.parse_args(argv)
    try:
        return _main(a)
    except (ResultsError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted (the runs finished so far are stored)", file=sys.stderr)
        return 130


def _main(a) -> int:
    if a.list:
        for name, (script, args) in BENCHES.items():
            print(f"{name:<12} python scripts/{script} {' '.join(args)}".rstrip())
        return 0
    if a.check:
        if is_stale(a.readme, a.results):
            print(f"error: the speed table in {a.readme} is stale w.r.t. {a.results}: run python "
                  f"scripts/speed_table.py --render", file=sys.stderr)
            return 1
        print(f"{a.readme}: the speed table matches {a.results}", file=sys.stderr)
        return 0
    if not a.render:
        names = a.bench or list(BENCHES)
        unknown = [n for n in names if n not in BENCHES]
        if unknown:
            raise ResultsError(f"unknown --bench {', '.join(unknown)} (benches: {', '.join(BENCHES)})")
        if a.runs < 1:
            raise ResultsError("--runs must be at least 1")
        if not a.no_readme:
            split_readme(Path(a.readme).read_text(), str(a.readme))      # fail before an hour of runs, not after
        load_results(a.results, missing_ok=True)
        failed, t_all = [], time.perf_counter()
        for i in range(1, a.runs + 1):
            for name in names:
                t0 = time.perf_counter()
                print(f"[run {i}/{a.runs}] {name}: python scripts/{BENCHES[name][0]} "
                      f"{' '.join(BENCHES[name][1] + (['--quick'] if a.quick else []))} (load {os.getloadavg()[0]:.1f})",
                      file=sys.stderr, flush=True)
                try:
                    doc = run_bench(name, a.quick, a.verbose)
                except RuntimeError as e:
                    failed.append(f"run {i} {name}")
                    print(f"[run {i}/{a.runs}] {name}: FAILED: {e}", file=sys.stderr, flush=True)
                    continue
                append_run(a.results, doc)
                print(f"[run {i}/{a.runs}] {name}: {len(doc['rows'])} rows in {time.perf_counter() - t0:.0f} s wall, "
                      f"{doc['cpu_seconds']:.0f} s CPU, stored in {a.results}", file=sys.stderr, flush=True)
        print(f"all runs: {time.perf_counter() - t_all:.0f} s" + (f"; failed: {', '.join(failed)}" if failed else ""),
              file=sys.stderr)
        if a.no_readme:
            return 1 if failed else 0
    changed = write_readme(a.readme, a.results)
    print(f"{a.readme}: speed table {'regenerated' if changed else 'already up to date'} from {a.results}",
          file=sys.stderr)
    return 1 if (not a.render and failed) else 0


if __name__ == "__main__":
    sys.exit(main())
