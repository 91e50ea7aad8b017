"""``narrow-road reproduce``: the reproduction report - the paper's tables beside ours.

:func:`reproduce` runs the paper's protocol and writes ``DIR/report.md`` with PNG figures and the
numbers (``numbers.json`` plus one CSV per table):

1. the data: with ``--export`` the study's real games; without it the *embedded default* - the
   data-gathering agents (random, semi-careful, aggressive, semi-aggressive) play a shipped population
   (``collect``), i.e. the paper's protocol on synthetic people;
2. the paper's published results table (hard-coded below, labelled as the paper's), the rows the data
   gives per behavior, and every agent's row on the chosen population (default ``study-fit``, else
   ``mixed``) with 95% CIs and Holm-corrected tests against SARL, with a figure;
3. the human models (Laplace rule, with and without velocity; held-out log-likelihood by game), beta from
   the data, and the solved agents (vi, vel-vi, social-vi, sarl, altruist) under both reward variants;
4. the prediction table: each agent's exact expected score under the two models beside its observed score;
5. a beta sweep of the velocity VI agent on every shipped population, with the data's beta marked;
6. the survey table and the Nash-equilibrium follower figure (from the export);
7. "what reproduces and what does not", written from this run's numbers.

Each section degrades on its own: if a piece it needs is missing (another team's code, the export), the
report says ``not available: <reason>`` there and carries on.  Every file is written atomically (a
temporary file, then a rename); ``report.md`` is written last.  ``numbers.json`` lists the files the
report wrote; re-running into the same folder removes those an earlier report listed and this one did
not write (and nothing else), so the folder holds one run's results.
"""
from __future__ import annotations

import csv
import io
import json
import math
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from narrow_road.agents.played import played_policy
from narrow_road.agents.table import table_from_policy
from narrow_road.files import to_json, write_atomic
from narrow_road.data.io import write_dataset
from narrow_road.data.study import read_export
from narrow_road.data.survey import survey_means
from narrow_road.equilibria.classify import classify_trajectories
from narrow_road.experiments.collect import DATA_GATHERING, STUDY_NAMES, collect
from narrow_road.experiments.engine import run_episodes
from narrow_road.experiments.parallel import Task, run_tasks
from narrow_road.stats import compare_to_baseline, mean_ci, wilson_ci
from narrow_road.grid.rules import GridConfig
from narrow_road.humans.laplace import LaplaceModel, cross_validate
from narrow_road.humans.populations import population_names
from narrow_road.humans.recipe import recipe_names
from narrow_road.planning import SEED_SOLVE, SolvedPolicy, beta_report, build_agent_mdp, solve
from narrow_road.planning import evaluate as exact_evaluate
from narrow_road.policy_folders import read_manifest, resolve_policy_dir
from narrow_road.registry import make_agent, make_humans, saved_policies

# ---- the paper's published numbers (reference data: these are the PAPER's, not our output) ---------
# Table "scores" of the paper: average agent score, human score and social welfare per agent.
PAPER_SCORES = {
    "careful": (-2.29, -0.86, -3.15),
    "aggressive": (-16.27, -18.40, -34.67),
    "semi-aggressive": (-60.97, -62.11, -123.08),
    "random": (-59.40, -57.62, -117.02),
    "vi": (-6.34, -9.03, -15.37),
    "vel-vi": (-5.33, -6.03, -11.36),
    "social-vi": (-2.35, -4.09, -6.44),
    "sarl": (15.87, 17.12, 32.99),
}
PAPER_LABELS = {"careful": "Careful", "aggressive": "Aggressive", "semi-aggressive": "Semi-aggressive",
                "random": "Random", "vi": "Non-Velocity VI", "vel-vi": "Velocity VI",
                "social-vi": "Eq. Social VI", "sarl": "SARL", "semi-careful": "Semi-careful",
                "altruist": "Altruist (beta=0)"}
# Table "predictions": true score, prediction with velocity, prediction without velocity (None: N/A)
PAPER_PREDICTIONS = {
    "careful": (-2.29, -14.41, -4.86),
    "aggressive": (-16.27, -6.21, 1.14),
    "semi-aggressive": (-60.97, -56.47, -47.81),
    "vi": (-6.34, 0.51, 13.63),
    "vel-vi": (-5.33, 14.47, None),
    "social-vi": (-2.35, 12.34, None),
    "sarl": (15.87, 7.55, None),
}
# Table "survey results": Aggressively, Computer, Generously, Wisely, Predictable (1-7)
PAPER_SURVEY_QUESTIONS = ("aggressively_value", "computer_value", "generously_value", "wisely_value",
                          "predictable_value")
PAPER_SURVEY = {
    "careful": (3.94, 5.70, 4.23, 4.92, 4.28),
    "aggressive": (5.04, 5.83, 3.28, 4.59, 4.97),
    "semi-aggressive": (4.57, 5.73, 3.21, 4.33, 4.52),
    "random": (3.51, 5.64, 4.01, 3.72, 3.57),
    "vi": (4.88, 6.20, 3.27, 4.65, 4.82),
    "vel-vi": (4.82, 6.01, 4.20, 4.72, 4.76),
    "social-vi": (4.78, 5.60, 3.69, 4.92, 4.98),
    "sarl": (3.30, 5.58, 5.14, 5.01, 4.00),
}
PAPER_BETA = 0.13


def beta_value(x: float) -> float:
    """The data's β as the report uses it everywhere (SARL's solve, the sweep, figures, text): the formula's
    value rounded to 3 significant figures, so every place shows and uses one number."""
    return float(f"{float(x):.3g}")


def beta_str(x: float) -> str:
    return f"{float(x):.3g}"

STUDY_TO_AGENT = {"randomBehavior": "random", "semiCarefulBehavior": "semi-careful",
                  "aggressiveBehavior": "aggressive", "semiAggressiveBehavior": "semi-aggressive",
                  "carefulBehavior": "careful"}
# the humans the agents are evaluated on when none is asked for: the validated `study` model once shipped
DEFAULT_POPULATIONS = ("study", "study-fit", "mixed")
VALIDATION_RECIPES = ("laplace-vel", "bc")   # model classes validated beside the evaluation population
RULE_AGENTS = ("careful", "semi-careful", "aggressive", "semi-aggressive", "random")
# the shipped learned agents the report evaluates, by name (whatever else sits in policies/ is only
# evaluated when asked: ReportOptions.agents / `reproduce --agent SPEC`)
REPORT_LEARNED = ("ppo-mixed", "ppo-mixed-social", "maskable-ppo-mixed", "dqn-mixed")
# where the paper's rows sit among our agents: the paper's "Careful" row equals the games the study
# logged as semiCarefulBehavior (see the data rows); the report re-derives this from the data when it has it
PAPER_ROW_AT = {"careful": "semi-careful"}
# solved agents: name -> (velocity, beta or "data")
SOLVED_AGENTS = {"vi": (False, 1.0), "vel-vi": (True, 1.0), "social-vi": (True, 0.5), "sarl": (True, "data"),
                 "altruist": (True, 0.0)}


@dataclass
class ReportOptions:
    export: Path | None = None
    out: Path = Path("report")
    episodes: int = 5000                 # evaluation episodes per agent
    population: str | None = None        # default: study, else study-fit, else mixed
    seed: int = 0
    collect_episodes: int = 300          # per data-gathering agent (no export)
    collect_population: str | None = None  # default: the evaluation population
    sweep_episodes: int = 2000
    sweep_betas: tuple[float, ...] = tuple(np.round(np.linspace(0, 1, 11), 2))
    workers: int = 1
    cfg: GridConfig = field(default_factory=GridConfig)
    learned: bool = True                 # add the shipped SB3 agents of REPORT_LEARNED
    validation_models: tuple[str, ...] = VALIDATION_RECIPES   # recipes validated beside the population
    agents: tuple[str, ...] = ()         # further agent SPECs to evaluate (`reproduce --agent`)


@dataclass
class ReportResult:
    report: Path
    artefacts: list[Path]
    sections: dict[str, str]             # section -> "ok" | "not available: ..."
    numbers: dict


class _Unavailable(Exception):
    """A section cannot be built; the message is the reason shown in the report."""


def _fmt(x, nd=2) -> str:
    if x is None:
        return "N/A"
    if isinstance(x, (float, np.floating)):
        if math.isnan(x):
            return "n/a"
        return f"{x:.{nd}f}"
    return str(x)


def _md_table(header: list[str], rows: list[list]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in rows:
        out.append("| " + " | ".join(_fmt(v) for v in r) + " |")
    return "\n".join(out)


def _pfmt(p) -> str:
    if p is None or (isinstance(p, float) and math.isnan(p)):
        return "n/a"
    return "<0.0001" if p < 1e-4 else f"{p:.4f}"


def _ci_str(m) -> str:
    return f"{m.mean:.2f} ± {m.half_width:.2f}" if m.n > 1 else _fmt(m.mean)


class _Builder:
    """Collects the Markdown, the numbers and the files of one report; sections degrade on failure."""

    def __init__(self, opts: ReportOptions, console=None):
        self.o = opts
        self.out = Path(opts.out)
        self.md: list[str] = []
        self.numbers: dict = {"options": {k: (str(v) if isinstance(v, Path) else v) for k, v in {
            "export": opts.export, "episodes": opts.episodes, "population": opts.population, "seed": opts.seed,
            "collect_episodes": opts.collect_episodes, "sweep_episodes": opts.sweep_episodes,
            "sweep_betas": list(map(float, opts.sweep_betas)), "n": opts.cfg.n, "max_steps": opts.cfg.max_steps,
        }.items()}}
        self.files: dict[str, bytes] = {}     # relative path -> content, written at the end
        self.sections: dict[str, str] = {}
        self.console = console
        self.progress = None
        self.t0 = time.perf_counter()
        self.collected = None

    # ---- plumbing
    @contextmanager
    def section(self, key: str, title: str):
        self.md.append(f"\n## {title}\n")
        t = time.perf_counter()
        task = self.progress.add_task(title, total=None) if self.progress else None
        if self.console is not None and self.progress is None:      # not a terminal: a line per section
            self.console.print(f"report: {title} ...", highlight=False, markup=False)
        try:
            yield
            self.sections[key] = "ok"
        except _Unavailable as e:
            self.sections[key] = f"not available: {e}"
            self.md.append(f"_Not available: {e}_\n")
        except Exception as e:  # noqa: BLE001 - a failing section must not sink the report
            reason = f"{type(e).__name__}: {e}"
            self.sections[key] = f"not available: {reason}"
            self.md.append(f"_Not available: {reason}_\n")
            self.numbers.setdefault("errors", {})[key] = traceback.format_exc(limit=6)
        finally:
            self.numbers.setdefault("timings_s", {})[key] = round(time.perf_counter() - t, 3)
            if task is not None:
                self.progress.update(task, total=1, completed=1)
            elif self.console is not None:
                self.console.print(f"report: {title}: {self.sections.get(key, 'failed')} "
                                   f"({time.perf_counter() - t:.1f} s)", highlight=False, markup=False)

    def text(self, s: str):
        self.md.append(s.rstrip() + "\n")

    def csv(self, name: str, header: list[str], rows: list[list]) -> str:
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(header)
        for r in rows:
            w.writerow(["" if v is None else v for v in r])
        self.files[name] = buf.getvalue().encode()
        return name

    def figure(self, name: str, fig) -> str:
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
        import matplotlib.pyplot as plt  # matplotlib is heavy to import: loaded only when used
        plt.close(fig)
        self.files[name] = buf.getvalue()
        self.md.append(f"\n![{name}]({name})\n")
        return name


def _plt():
    import matplotlib  # matplotlib is heavy to import: loaded only when used
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # matplotlib is heavy to import: loaded only when used
    return plt


def _available_population(pref: str | None, cfg) -> tuple[str, str]:
    """(population name, note) - the requested one, else the first of DEFAULT_POPULATIONS available."""
    tried = []
    for name in ([pref] if pref else list(DEFAULT_POPULATIONS)):
        try:
            make_humans(name, cfg)
            return name, "; ".join(tried)
        except Exception as e:  # noqa: BLE001
            tried.append(f"{name}: {e}")
    if pref:
        raise ValueError(f"population {pref!r} is not available ({tried[0]})")
    raise ValueError("no population available: " + "; ".join(tried))


def _shipped_populations(cfg) -> list[str]:
    names = population_names()
    ok = []
    for n in names:
        try:
            make_humans(n, cfg)
            ok.append(n)
        except Exception:  # noqa: BLE001
            pass
    return ok


# ---- the report ------------------------------------------------------------------------------------

def reproduce(opts: ReportOptions, console=None) -> ReportResult:
    """Build the whole report into ``opts.out``; returns the written paths and each section's status."""
    b = _Builder(opts, console)
    cfg = opts.cfg
    st: dict = {}   # shared state between sections
    if console is not None and console.is_terminal:   # a spinner per section; elsewhere a line per section
        from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn  # ~20 ms: when shown
        b.progress = Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(),
                              console=console, transient=True)
        b.progress.start()
    try:
        _build(b, cfg, opts, st)
    finally:
        if b.progress is not None:
            b.progress.stop()
    return _write(b)


def _build(b: _Builder, cfg: GridConfig, o: ReportOptions, st: dict):

    src = "the study export" if o.export else "the embedded default (synthetic participants)"
    b.text("# narrow-road reproduction report\n")
    b.text(f"Source of the games: **{src}**. Seed {o.seed}; {o.episodes} evaluation episodes per agent; "
           f"grid n={cfg.n}, step cap {cfg.max_steps}.\n\n"
           "Numbers labelled *paper* are copied from the paper's tables (reference data, not produced here); "
           "every other number was computed by this run.")

    # -- population choice
    with b.section("population", "Populations"):
        pop, note = _available_population(o.population, cfg)
        st["population"] = pop
        st["shipped"] = _shipped_populations(cfg)
        b.numbers["population"] = pop
        b.numbers["shipped_populations"] = st["shipped"]
        b.text(f"Agents are evaluated on the population **{pop}**"
               + (f" (fallback: {note})" if note else "") + ". Shipped populations available: "
               + ", ".join(st["shipped"]) + ".")

    # -- data
    with b.section("data", "The data"):
        if o.export:
            ex = read_export(o.export, cfg)
            ds = ex.dataset.scored()
            st["tables"] = ex.tables
            b.text(f"Read `{Path(o.export).name}`: {len(ex.dataset)} games kept, {len(ds)} scored, "
                   f"{len(ex.skipped)} entries skipped (with reasons, see `narrow-road replay`).")
            b.numbers["data"] = {"source": "export", "games": len(ex.dataset), "scored": len(ds),
                                 "skipped": len(ex.skipped)}
        else:
            if "population" not in st:
                raise _Unavailable("no population to collect from")
            cpop = o.collect_population or st["population"]
            ds = collect(cfg, DATA_GATHERING, cpop, o.collect_episodes, o.seed)
            b.text(f"Collected {len(ds)} games: the four data-gathering agents ({', '.join(DATA_GATHERING)}) "
                   f"played {o.collect_episodes} fresh participants each of the population **{cpop}** "
                   "(the paper's data-gathering phase, on synthetic people).")
            b.collected = ds
            b.numbers["data"] = {"source": "collected", "population": cpop, "games": len(ds)}
        st["ds"] = ds

    # -- the paper's table, and the data's rows
    with b.section("paper_table", "Results: the paper's table and the data's rows"):
        rows = [[PAPER_LABELS[k], *v] for k, v in PAPER_SCORES.items()]
        b.text("**The paper's published results** (Table 'scores' of the paper; 446 participants):\n")
        b.text(_md_table(["agent (paper)", "agent score", "human score", "welfare"], rows))
        b.csv("paper_results.csv", ["agent", "agent_score", "human_score", "welfare"],
              [[k, *v] for k, v in PAPER_SCORES.items()])
        b.numbers["paper"] = {"scores": PAPER_SCORES, "beta": PAPER_BETA}
        if "ds" in st:
            drows, dnum = [], {}
            for beh in st["ds"].behaviors():
                gs = [g for g in st["ds"].games if g.behavior == beh and g.scored]
                a = np.array([g.agent_score for g in gs])
                h = np.array([g.human_score for g in gs])
                ca, ch, cw = mean_ci(a), mean_ci(h), mean_ci(a + h)
                name = STUDY_TO_AGENT.get(beh, beh)
                paper = PAPER_SCORES.get(name)
                drows.append([beh, len(gs), _ci_str(ca), _ci_str(ch), _ci_str(cw),
                              _fmt(paper[0]) if paper else "-", _fmt(paper[1]) if paper else "-"])
                dnum[beh] = {"n": len(gs), "agent": ca.to_dict(), "human": ch.to_dict(), "welfare": cw.to_dict()}
            matched = {beh: k for k, beh in _matching_rows(dnum)}
            if o.export:        # real games: where each paper row sits is what they show
                st["paper_row_at"] = {k: STUDY_TO_AGENT[beh] for beh, k in matched.items()
                                      if beh in STUDY_TO_AGENT and STUDY_TO_AGENT[beh] != k}
            for r in drows:        # a paper row these games equal although the study's name differs
                k = matched.get(r[0])
                if r[5] == "-" and k is not None:
                    r[5], r[6] = (f"{_fmt(PAPER_SCORES[k][0])} ({PAPER_LABELS[k]} row)",
                                  f"{_fmt(PAPER_SCORES[k][1])} ({PAPER_LABELS[k]} row)")
            label = "real games of the export" if o.export else "collected synthetic games"
            b.text(f"\n**Rows the data gives** ({label}; mean ± 95% t-interval half-width):\n")
            b.text(_md_table(["behavior", "games", "agent score", "human score", "welfare", "paper agent",
                              "paper human"], drows))
            b.csv("data_rows.csv", ["behavior", "games", "agent", "agent_low", "agent_high", "human", "human_low",
                                    "human_high", "welfare"],
                  [[k, v["n"], v["agent"]["mean"], v["agent"]["low"], v["agent"]["high"], v["human"]["mean"],
                    v["human"]["low"], v["human"]["high"], v["welfare"]["mean"]] for k, v in dnum.items()])
            b.numbers["data_rows"] = dnum

    # -- human models
    with b.section("models", "Human models (Laplace rule)"):
        if "ds" not in st:
            raise _Unavailable("no data")
        ds = st["ds"]
        st["model_v"] = LaplaceModel.fit(ds, velocity=True, cfg=cfg)
        st["model_nv"] = LaplaceModel.fit(ds, velocity=False, cfg=cfg)
        rows, num = [], {}
        for vel in (True, False):
            cv = cross_validate(ds, k=5, rng=np.random.default_rng(o.seed), velocity=vel, cfg=cfg)
            m = st["model_v"] if vel else st["model_nv"]
            rows.append(["with velocity" if vel else "without velocity", m.seen_states, m.moves,
                         cv.mean_log_likelihood, cv.accuracy])
            num["velocity" if vel else "no_velocity"] = {"seen_states": m.seen_states, "moves": m.moves,
                                                         "cv_loglik_per_move": cv.mean_log_likelihood,
                                                         "cv_accuracy": cv.accuracy}
        b.text("P(a|s) = (count(a,s)+1)/(n_s+|A_s|), fitted on every scored game; held-out quality by "
               "5-fold cross-validation by game:\n")
        b.text(_md_table(["model", "states seen", "moves", "held-out log-lik / move", "held-out accuracy"], rows))
        b.numbers["models"] = num

    # -- beta
    with b.section("beta", "β from the data"):
        if "ds" not in st:
            raise _Unavailable("no data")
        rep = beta_report(st["ds"])
        rows = [[r.group, r.games, r.correlation, r.beta, r.note] for r in rep.rows()]
        b.text("β = (1 - corr(R_agent, R_human)) / 2 over the final scores of the games:\n")
        b.text(_md_table(["games", "n", "correlation", "β", "note"], rows))
        b.csv("beta.csv", ["group", "games", "correlation", "beta", "note"], rows)
        st["beta"] = beta_value(rep.all.beta)
        b.numbers["beta"] = {r.group: {"games": r.games, "correlation": r.correlation, "beta": r.beta}
                             for r in rep.rows()}
        b.numbers["beta_used"] = st["beta"]
        nc = rep.no_collisions.beta
        b.text(f"\nThe paper used β = {PAPER_BETA}; this data gives β = {beta_str(st['beta'])} (the formula's "
               f"value to 3 significant figures: the one value SARL is solved with and every figure shows; "
               f"{beta_str(nc) if nc is not None else 'n/a'} with collisions excluded).")

    # -- agents
    with b.section("agents", "Agents"):
        _build_agents(b, cfg, o, st)

    # -- evaluation on the population
    with b.section("evaluation", "Results on the population"):
        _evaluation(b, cfg, o, st)

    with b.section("predictions", "Predictions of the human models"):
        _predictions(b, cfg, o, st)

    with b.section("validation", "How human are the simulated humans"):
        _validation(b, cfg, o, st)

    with b.section("reward_variants", "Reward variants: `paper` vs `seed`"):
        _reward_variants(b, cfg, o, st)

    with b.section("beta_sweep", "β sweep of the velocity VI agent"):
        _beta_sweep(b, cfg, o, st)

    with b.section("survey", "Survey"):
        _survey(b, o, st)

    with b.section("equilibrium", "Nash-equilibrium followers"):
        _equilibrium(b, o, st)

    with b.section("verdict", "What reproduces and what does not"):
        _verdict(b, o, st)

    b.text(f"\n---\nGenerated by `narrow-road reproduce` in {time.perf_counter() - b.t0:.1f} s. Section status: "
           + ", ".join(f"{k}: {v}" for k, v in b.sections.items()))


def _solve_agent(cfg, model, beta, velocity, reward, name):
    mdp = build_agent_mdp(cfg, model, beta=beta, velocity=velocity, reward=reward)
    sol = solve(mdp, **SEED_SOLVE) if reward == "seed" else solve(mdp)
    return SolvedPolicy(mdp, sol, name=name)


def _build_agents(b, cfg, o, st):
    agents, notes = {}, []
    for name in RULE_AGENTS:
        try:
            agents[name] = make_agent(name, cfg)
        except Exception as e:  # noqa: BLE001
            notes.append(f"{name}: {e}")
    solved_rows = []
    st["solved"] = {}
    if "model_v" in st:
        beta_data = st.get("beta")
        for reward in ("paper", "seed"):
            for name, (vel, beta) in SOLVED_AGENTS.items():
                if beta == "data":
                    if beta_data is None:
                        notes.append("sarl: no β from the data")
                        continue
                    beta = float(beta_data)
                model = st["model_v"] if vel else st["model_nv"]
                key = name if reward == "paper" else f"{name}[seed]"
                try:
                    p = _solve_agent(cfg, model, beta, vel, reward, key)
                except Exception as e:  # noqa: BLE001
                    notes.append(f"{key}: {type(e).__name__}: {e}")
                    continue
                st["solved"][key] = {"velocity": vel, "beta": beta, "reward": reward, "policy": p}
                if reward == "paper":
                    agents[key] = p
                else:
                    st.setdefault("seed_agents", {})[key] = p
                solved_rows.append([key, "yes" if vel else "no", beta_str(beta), reward, p.start_value])
    else:
        notes.append("solved agents: no human model (see the models section)")
    learned = _learned_agents(cfg, notes) if o.learned else {}
    agents.update(learned)
    for spec in o.agents:                 # asked for by name: built here, an error is a missing row
        try:
            agents[spec] = make_agent(spec, cfg)
        except Exception as e:  # noqa: BLE001
            notes.append(f"{spec}: {type(e).__name__}: {e}")
    st["agents"] = agents
    b.text("Rule-based and random agents come from the registry (`careful`, `semi-careful`, `aggressive`, "
           "`semi-aggressive`, `random` = the study's fixed random table). The planning agents are solved "
           "here against the Laplace model fitted on the data above (velocity model unless noted):\n")
    if solved_rows:
        b.text(_md_table(["agent", "velocity", "β", "reward", "value of the start state"], solved_rows))
    if learned:
        b.text("\nLearned agents (stable-baselines3, shipped in `policies/`, trained on `GridRoad-v0` against a "
               "population; see each manifest): " + ", ".join(f"`{k}`" for k in learned) + " - a fixed list; "
               "other policies only with `reproduce --agent SPEC`"
               + (" (asked for here: " + ", ".join(f"`{k}`" for k in o.agents) + ")" if o.agents else "") + ".\n")
        b.csv("solved_agents.csv", ["agent", "velocity", "beta", "reward", "start_value"], solved_rows)
    if notes:
        b.text("\nMissing: " + "; ".join(notes))
    b.numbers["agents"] = {"evaluated": list(agents), "missing": notes,
                           "solved": {k: {kk: vv for kk, vv in v.items() if kk != "policy"}
                                      for k, v in st["solved"].items()}}
    if not agents:
        raise _Unavailable("no agent could be built: " + "; ".join(notes))


def _learned_agents(cfg, notes: list) -> dict:
    """The shipped SB3 agents named in :data:`REPORT_LEARNED` (``sb3:NAME``, built through the ``sb3:`` SPEC;
    one that cannot load, e.g. without SB3, is a note) - a fixed list, so the report's tables do not change
    with whatever else is in ``policies/``."""
    out = {}
    for name in REPORT_LEARNED:
        try:
            m = read_manifest(resolve_policy_dir(name))
            ec = m.get("env_config") or {}
            trained = GridConfig(n=int(ec.get("n", 6)), bays=ec.get("bays"))
            if trained.n == cfg.n and np.array_equal(trained.bay_mask, cfg.bay_mask):
                out[f"sb3:{name}"] = make_agent(f"sb3:{name}", cfg)
            else:
                notes.append(f"sb3:{name}: trained on n={trained.n}, not this grid")
        except Exception as e:  # noqa: BLE001
            notes.append(f"sb3:{name}: {type(e).__name__}: {e}")
    return out


def _same_games(s, t) -> bool:
    return (abs(s.agent_score.mean - t.agent_score.mean) < 1e-9 and abs(s.human_score.mean - t.human_score.mean) < 1e-9
            and s.collision_rate.rate == t.collision_rate.rate and abs(s.mean_steps - t.mean_steps) < 1e-9)


def _identical_rows(b, cfg, res: dict, st: dict) -> None:
    """Say which agents gave identical rows, and why: with the same participants for every agent (common
    random numbers), two deterministic agents that choose alike on every state the games reach play the same
    games, however differently they were trained; how many table states they differ in shows that the
    difference lies off the path these participants take."""
    groups: list[list[str]] = []
    for k in res:
        for g in groups:
            if _same_games(res[g[0]].summary, res[k].summary):
                g.append(k)
                break
        else:
            groups.append([k])
    groups = [g for g in groups if len(g) > 1]
    out = []
    pol = st.get("agents") or {}
    for g in groups:
        diffs = [(k, _policy_difference(cfg, pol.get(g[0]), pol.get(k))) for k in g[1:]]
        known = [(k, d) for k, d in diffs if d is not None]
        out.append({"agents": g, "table_states_differing_from_first": {k: d[0] for k, d in known},
                    "table_states": known[0][1][1] if known else None})
        line = (f"**Identical rows: {', '.join(f'`{k}`' for k in g)}** give the same games on these participants "
                "(every mean equal to floating point).")
        if known:
            line += (" They are different policies - they choose differently from `" + g[0] + "` in "
                     + ", ".join(f"{d[0]} (`{k}`)" for k, d in known) + f" of the {known[0][1][1]} table states - "
                     "but alike on every state these participants lead to: each agent meets the same participants "
                     "(common random numbers), a deterministic agent's game is then fixed by its choices on the "
                     "reached states, and those agree.")
        if all(k.startswith("sb3:") for k in g):
            line += (" So the learned agents' training differences (β, action masking, algorithm) change their "
                     "choices only in positions these participants never bring about.")
        out_line = line
        b.text("\n" + out_line + "\n")
    st["identical_rows"] = out
    b.numbers["identical_rows"] = out


def paper_marker_agents(found: dict | None = None) -> dict:
    """paper row -> our agent it is drawn on: what the data's rows show (``found``, from the export), else
    :data:`PAPER_ROW_AT`; a paper row moved to another agent is no longer drawn on its namesake."""
    return dict(PAPER_ROW_AT if found is None else found)


def _run(cfg, agents: dict, humans: str, episodes: int, seed: int, workers: int):
    tasks = [Task(p, humans, episodes, seed, False, cfg, agent_name=name, humans_name=humans)
             for name, p in agents.items()]
    return dict(zip(agents, run_tasks(tasks, workers=workers)))


def _evaluation(b, cfg, o, st):
    if not st.get("agents") or "population" not in st:
        raise _Unavailable("no agents or no population")
    pop = st["population"]
    res = _run(cfg, st["agents"], pop, o.episodes, o.seed, o.workers)
    st["eval"] = res
    base = "sarl" if "sarl" in res else next(iter(res))
    groups = {k: {"agent": r.episodes.agent_score, "human": r.episodes.human_score, "welfare": r.episodes.welfare}
              for k, r in res.items()}
    comps = compare_to_baseline(groups, base, np.random.default_rng(o.seed), n_boot=1000) if len(res) > 1 else []
    st["comparisons"] = comps
    pmap = {(c.x, c.measure): c for c in comps}
    rows, csv_rows = [], []
    for k, r in res.items():
        s = r.summary
        paper = PAPER_SCORES.get(k)
        pa = pmap.get((k, "agent"))
        ph = pmap.get((k, "human"))
        rows.append([k, _ci_str(s.agent_score), _ci_str(s.human_score), _ci_str(s.welfare),
                     f"{s.collision_rate.rate:.3f}", f"{s.timeout_rate.rate:.3f}", f"{s.mean_steps:.1f}",
                     _pfmt(pa.p_holm) if pa else "(baseline)", _pfmt(ph.p_holm) if ph else "(baseline)",
                     _fmt(paper[0]) if paper else "-", _fmt(paper[1]) if paper else "-"])
        csv_rows.append([k, pop, s.episodes, s.agent_score.mean, s.agent_score.low, s.agent_score.high,
                         s.human_score.mean, s.human_score.low, s.human_score.high, s.welfare.mean,
                         s.welfare.low, s.welfare.high, s.collision_rate.rate, s.timeout_rate.rate, s.mean_steps,
                         s.first["agent"], s.first["human"], s.first["both"], s.first["none"],
                         pa.p_holm if pa else None, ph.p_holm if ph else None,
                         paper[0] if paper else None, paper[1] if paper else None])
    b.text(f"Every agent against the same {o.episodes} participants of **{pop}** (common random numbers, "
           f"seed {o.seed}). Mean ± 95% t-interval half-width; p: Welch's t-test against **{base}**, "
           "Holm-corrected over all agents × {agent, human, welfare}; the paper's numbers for reference.\n")
    b.text(_md_table(["agent", "agent score", "human score", "welfare", "collision", "timeout", "steps",
                      f"p agent vs {base}", f"p human vs {base}", "paper agent", "paper human"], rows))
    b.csv("results.csv", ["agent", "population", "episodes", "agent_score", "agent_low", "agent_high", "human_score",
                          "human_low", "human_high", "welfare", "welfare_low", "welfare_high", "collision_rate",
                          "timeout_rate", "mean_steps", "first_agent", "first_human", "first_both", "first_none",
                          "p_holm_agent_vs_base", "p_holm_human_vs_base", "paper_agent", "paper_human"], csv_rows)
    _identical_rows(b, cfg, res, st)
    b.csv("comparisons.csv", list(comps[0].to_dict()) if comps else ["none"], [list(c.to_dict().values()) for c in comps])
    b.numbers["evaluation"] = {"population": pop, "baseline": base,
                               "summaries": {k: r.summary.to_dict() for k, r in res.items()},
                               "comparisons": [c.to_dict() for c in comps]}
    # figure
    plt = _plt()
    names = list(res)
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(max(6, 0.9 * len(names) + 2), 4))
    for j, (meas, lab) in enumerate((("agent_score", "agent"), ("human_score", "human"))):
        m = [getattr(res[k].summary, meas).mean for k in names]
        e = [getattr(res[k].summary, meas).half_width for k in names]
        ax.bar(x + (j - 0.5) * 0.38, m, 0.38, yerr=e, capsize=3, label=f"{lab} score (ours, {pop})")
    # each paper row is drawn on the agent whose games it equals: the paper's Careful row on semi-careful
    at = paper_marker_agents(st.get("paper_row_at"))
    pk = [(k, at.get(k, k)) for k in PAPER_SCORES if at.get(k, k) in names]
    ax.scatter([names.index(a) - 0.19 for _, a in pk], [PAPER_SCORES[k][0] for k, _ in pk], marker="x", color="k",
               zorder=3, label="paper: agent score")
    ax.scatter([names.index(a) + 0.19 for _, a in pk], [PAPER_SCORES[k][1] for k, _ in pk], marker="+", color="k",
               zorder=3, label="paper: human score")
    for k, a in pk:
        if a != k:
            ax.annotate(f"paper's {PAPER_LABELS[k]} row", (names.index(a), PAPER_SCORES[k][0]), fontsize=6,
                        xytext=(4, 6), textcoords="offset points")
    b.numbers["paper_markers"] = {k: a for k, a in pk}
    ax.axhline(0, color="grey", lw=0.5)
    ax.set_xticks(x, names, rotation=30, ha="right")
    ax.set_ylabel("mean score (95% CI)")
    ax.set_title(f"Agents against {pop} ({o.episodes} episodes each)")
    ax.legend(fontsize=7)
    b.figure("figures/scores.png", fig)


def _predictions(b, cfg, o, st):
    if "model_v" not in st or not st.get("agents"):
        raise _Unavailable("no human model or no agents")
    rows, csv_rows, num = [], [], {}
    real = b.numbers.get("data_rows", {})
    real_by_agent = {STUDY_TO_AGENT.get(k, k): v["agent"]["mean"] for k, v in real.items()}
    played = _played_agents(cfg, o, st) if o.export else {}
    for k, p in st["agents"].items():
        if k in played and k in real_by_agent:
            p = played[k]      # compared with the real games: the agent the participants faced
        preds = {}
        for tag, model in (("velocity", st["model_v"]), ("no_velocity", st["model_nv"])):
            try:
                pr = exact_evaluate(cfg, p, model)
                preds[tag] = float(pr.agent)
            except Exception as e:  # noqa: BLE001
                preds[tag] = None
                num.setdefault("notes", {})[f"{k}/{tag}"] = f"{type(e).__name__}: {e}"
        obs = st["eval"][k].summary.agent_score.mean if k in st.get("eval", {}) else None
        truth = real_by_agent.get(k) if o.export else None
        ref = truth if truth is not None else obs
        err = {t: (abs(v - ref) if v is not None and ref is not None else None) for t, v in preds.items()}
        pp = PAPER_PREDICTIONS.get(k)
        rows.append([k, obs, truth if truth is not None else "-", preds["velocity"], err["velocity"],
                     preds["no_velocity"], err["no_velocity"],
                     f"{pp[0]} / {pp[1]} / {_fmt(pp[2])}" if pp else "-"])
        csv_rows.append([k, obs, truth, preds["velocity"], err["velocity"], preds["no_velocity"], err["no_velocity"],
                         *(pp if pp else (None, None, None))])
        num[k] = {"observed_population": obs, "observed_real": truth, "predicted": preds, "error": err}
    if all(v is None for k, d in num.items() if k != "notes" for v in d["predicted"].values()):
        raise _Unavailable("every exact evaluation failed, e.g. " + next(iter(num.get("notes", {}).values()), "?"))
    st["predictions"] = num
    ref_label = ("the real games' score where the export has it (predicted for the agent as played, "
                 "`played:EXPORT#BEHAVIOR`), else the population score")
    b.text("Each agent's exact expected score under the Laplace models (with and without velocity), "
           f"beside its observed score; error = |prediction - observed| against {ref_label}. "
           "Paper column: true / with velocity / without velocity.\n")
    b.text(_md_table(["agent", f"observed ({st['population']})", "observed (real games)", "pred. velocity",
                      "error", "pred. no velocity", "error", "paper true / vel / no-vel"], rows))
    b.csv("predictions.csv", ["agent", "observed_population", "observed_real", "pred_velocity", "err_velocity",
                              "pred_no_velocity", "err_no_velocity", "paper_true", "paper_pred_velocity",
                              "paper_pred_no_velocity"], csv_rows)
    b.numbers["predictions"] = num


def _played_agents(cfg, o, st) -> dict:
    """Our agent name -> the study's agent as played (its logged moves, :mod:`narrow_road.agents.played`),
    for every data-gathering behavior of the data; cached in ``st``."""
    if "played" in st:
        return st["played"]
    ds = st.get("ds")
    out = {}
    if ds is not None:
        tables = st.get("tables") or {}
        for beh in ds.behaviors():
            name = STUDY_TO_AGENT.get(beh, beh)
            out[name] = played_policy(ds, beh, tables.get(beh), cfg, name=f"played:{beh}")
    st["played"] = out
    return out


def _validation_tables(cfg, st) -> dict:
    """The behaviors' tables: the export's, or (collected data) the data-gathering agents' own."""
    if st.get("tables"):
        return st["tables"]
    out = {}
    for name, beh in STUDY_NAMES.items():
        try:
            out[beh] = table_from_policy((st.get("agents") or {}).get(name) or _make(name, cfg), cfg)
        except Exception:  # noqa: BLE001 - a behavior without a table gets its logged moves only
            pass
    return out


def _make(name, cfg):
    return make_agent(name, cfg)


def _validation(b, cfg, o, st):
    """Leave-one-agent-out validation of the evaluation population and the model classes beside it
    (:mod:`narrow_road.humans.validation`), and whether SARL's advantage holds on validated humans."""
    if "ds" not in st or "population" not in st:
        raise _Unavailable("no data or no population")
    from narrow_road.humans.validation import figure, validate  # loads scipy (heavy): only when used
    pop = st["population"]
    recipes = [r for r in o.validation_models if r in recipe_names() and r != pop]
    episodes = int(min(o.episodes, 2000))
    rep = validate(st["ds"], [pop, *recipes], simulate=run_episodes, tables=_validation_tables(cfg, st), cfg=cfg,
                   episodes=episodes, seed=o.seed, folds=0)
    st["validation"] = rep
    src = "the study's real games" if o.export else "the collected games"
    b.text(f"Each model of people predicts what people do with an agent it has not seen: for each data-gathering "
           f"agent, the model is fitted on the games of the *other* agents only (a fixed population such as "
           f"`{pop}` is scored as is, flagged *not refitted*), then plays {episodes} games against that agent "
           f"*as played* (its logged moves, `played:EXPORT#BEHAVIOR`), beside {src}. Real means carry their own "
           "noise, so every error stands beside the error a perfect model would make from that noise alone; the "
           "chi-square sums ((predicted - real) / SE_real)^2 over the agents (collisions: binomial at the "
           "predicted rate) against its 95% point; coverage is the share of agents whose real value lies in the "
           "95% predictive interval for a sample of the real size; dist LL is the log-likelihood per real game of "
           "its outcome features (outcome, who passed first, steps, where each car waited) under the simulated "
           "games (reference: the real games' own leave-one-out histograms).\n")
    rows = [[s.model + ("" if s.refitted else " (not refitted)"), s.kind, f"{s.score_mae:.2f} ({s.score_mae_noise:.2f})",
             f"{s.collision_mae_pp:.1f} ({s.collision_mae_noise_pp:.1f})", s.rank_corr,
             f"{s.coverage_score:.0%} / {s.coverage_collision:.0%}", f"{s.chi2_score:.1f}", f"{s.chi2_collisions:.1f}",
             f"{s.chi2_critical:.2f}", "yes" if s.passes else "no", f"{s.dist_ll:.2f} ({s.dist_ll_reference:.2f})"]
            for s in rep.summaries]
    b.text(_md_table(["model", "rows", "score MAE (noise)", "collision MAE pp (noise)", "rank corr",
                      "coverage score / collisions", "chi2 score", "chi2 collisions", "chi2 95%", "within noise",
                      "dist LL (reference)"], rows))
    arows = []
    for r in rep.rows:
        if r.kind != "loao":
            continue
        a, c = r.quantities["agent_score"], r.quantities["collision_rate"]
        arows.append([r.model, r.behavior, a["n_real"], f"{a['real']:.2f} [{a['real_low']:.1f}, {a['real_high']:.1f}]",
                      f"{a['pred']:.2f} [{a['pi_low']:.1f}, {a['pi_high']:.1f}]", f"{c['real']:.0%}",
                      f"{c['pred']:.0%} [{c['pi_low']:.0%}, {c['pi_high']:.0%}]",
                      f"{r.quantities['steps']['real']:.1f} / {r.quantities['steps']['pred']:.1f}"])
    b.text("\nPer agent, leave one agent out (real mean [95% CI]; predicted [95% predictive interval]):\n")
    b.text(_md_table(["model", "agent (as played)", "games", "real agent score", "predicted", "real collisions",
                      "predicted", "steps real / pred"], arows))
    b.csv("validation.csv", ["model", "kind", "behavior", "quantity", "real", "real_se", "real_low", "real_high",
                             "pred", "pred_se", "pi_low", "pi_high", "covered", "z", "n_real", "n_sim"],
          [list(r.values()) for r in rep.csv_rows()])
    b.figure("figures/validation.png", figure(rep))
    b.numbers["validation"] = {"summaries": rep.to_dict()["summaries"], "played": rep.played,
                               "episodes": episodes}
    # the plain answer: does SARL's advantage reproduce on validated humans?
    main = next(s for s in rep.summaries if s.model == pop and s.kind == "loao")
    valid = main.passes
    b.text("\n" + _sarl_on_validated(st, pop, main, valid))


def _sarl_on_validated(st, pop, main, valid) -> str:
    head = (f"**`{pop}` is {'within' if valid else 'not within'} the real games' noise** when it predicts an "
            f"agent it has not seen (chi-square of the scores {main.chi2_score:.1f} and of the collisions "
            f"{main.chi2_collisions:.1f} against {main.chi2_critical:.2f}; score MAE {main.score_mae:.2f} vs "
            f"{main.score_mae_noise:.2f} from noise alone"
            + ("" if main.refitted else "; a fixed population, not refitted per agent, so these rows are partly "
               "in-sample") + "). ")
    ev = st.get("eval") or {}
    if "sarl" not in ev:
        return head + "SARL was not evaluated, so its advantage cannot be judged here."
    comps = [c for c in st.get("comparisons", []) if c.measure == "agent"]
    better = sorted(c.x for c in comps if c.diff > 0 and c.p_holm < 0.01)
    worse = sorted(c.x for c in comps if c.diff < 0 and c.p_holm < 0.01)
    rank, tied = _rank(ev, "sarl", "agent_score")
    s = ev["sarl"].summary.agent_score
    adv = rank == 1 and not tied and not better and len(worse) == len(ev) - 1
    on = "validated humans" if valid else "the best available humans (not validated)"
    verdict = ("SARL's advantage reproduces" if adv and valid else
               "SARL is best here, but on humans that are not validated the advantage is not established"
               if adv else "SARL's advantage does not reproduce")
    return head + (f"On {on} (`{pop}`), SARL's agent score is {s.mean:.2f} ± {s.half_width:.2f}, rank {rank} of "
                   f"{len(ev)}" + (f" (tied with {', '.join(tied)})" if tied else "")
                   + f"; significantly better than SARL (Holm p < 0.01): {', '.join(better) or 'none'}. "
                   f"**{verdict}.**")


def _reward_variants(b, cfg, o, st):
    seeds = st.get("seed_agents") or {}
    if not seeds or "population" not in st:
        raise _Unavailable("no `seed`-reward agents were solved (see the agents section)")
    res = _run(cfg, seeds, st["population"], o.episodes, o.seed, o.workers)
    st["seed_eval"] = res
    rows, num = [], {}
    for k, r in res.items():
        base = k.replace("[seed]", "")
        pr = st.get("eval", {}).get(base)
        s = r.summary
        rows.append([base, _ci_str(pr.summary.agent_score) if pr else "-", _ci_str(s.agent_score),
                     _ci_str(pr.summary.human_score) if pr else "-", _ci_str(s.human_score),
                     f"{pr.summary.timeout_rate.rate:.3f}" if pr else "-", f"{s.timeout_rate.rate:.3f}",
                     st["solved"][k]["policy"].start_value])
        num[base] = {"seed": s.to_dict(), "paper": pr.summary.to_dict() if pr else None}
    b.text("The same agents solved with the study's own implementation of the reward (`seed`: state rewards, "
           "γ = 0.995, in-place value iteration from V = R to a change below 1e-4, no +30 credit when the human "
           f"arrives first) instead of the paper's Problem Specification (`paper`), on **{st['population']}**:\n")
    b.text(_md_table(["agent", "agent score (paper)", "agent score (seed)", "human (paper)", "human (seed)",
                      "timeout (paper)", "timeout (seed)", "start value (seed)"], rows))
    b.csv("reward_variants.csv", ["agent", "paper_agent", "seed_agent", "paper_human", "seed_human",
                                  "paper_timeout", "seed_timeout"],
          [[k, v["paper"]["agent_score"]["mean"] if v["paper"] else None, v["seed"]["agent_score"]["mean"],
            v["paper"]["human_score"]["mean"] if v["paper"] else None, v["seed"]["human_score"]["mean"],
            v["paper"]["timeout_rate"]["rate"] if v["paper"] else None, v["seed"]["timeout_rate"]["rate"]]
           for k, v in num.items()])
    b.numbers["reward_variants"] = num


def _sweep_one(cfg, o, st, pops, betas, reward):
    """{population: {beta: summary}} and {beta: policy} of the velocity VI agent solved under ``reward``."""
    tag = "" if reward == "paper" else "[seed]"
    pols = {bt: _solve_agent(cfg, st["model_v"], bt, True, reward, f"vel-vi{tag}-b{beta_str(bt)}") for bt in betas}
    tasks, keys = [], []
    for pop in pops:
        for bt, p in pols.items():
            tasks.append(Task(p, pop, o.sweep_episodes, o.seed, False, cfg, agent_name=f"vel-vi{tag} β={beta_str(bt)}",
                              humans_name=pop))
            keys.append((pop, bt))
    table = {}
    for (pop, bt), r in zip(keys, run_tasks(tasks, workers=o.workers)):
        table.setdefault(pop, {})[bt] = r.summary
    return table, pols


def _flat(d: dict) -> bool:
    """Every β gave the same games' means (agent, human, collisions, steps) - to floating point."""
    ref = next(iter(d.values()))
    return all(abs(s.agent_score.mean - ref.agent_score.mean) < 1e-9 and abs(s.human_score.mean - ref.human_score.mean)
               < 1e-9 and s.collision_rate.rate == ref.collision_rate.rate and abs(s.mean_steps - ref.mean_steps) < 1e-9
               for s in d.values())


def _beta_sweep(b, cfg, o, st):
    if "model_v" not in st:
        raise _Unavailable("no velocity human model")
    pops = st.get("shipped") or []
    if not pops:
        raise _Unavailable("no shipped population is available")
    betas = sorted(set(float(x) for x in o.sweep_betas) | ({float(st["beta"])} if st.get("beta") is not None else set()))
    tables, pols = {}, {}
    for reward in ("paper", "seed"):
        tables[reward], pols[reward] = _sweep_one(cfg, o, st, pops, betas, reward)
    table = tables["paper"]
    rows = [[reward, pop, bt, s.agent_score.mean, s.agent_score.half_width, s.human_score.mean, s.human_score.half_width,
             s.collision_rate.rate, s.timeout_rate.rate] for reward, t in tables.items() for pop, d in t.items()
            for bt, s in d.items()]
    b.csv("beta_sweep.csv", ["reward", "population", "beta", "agent", "agent_ci", "human", "human_ci",
                             "collision_rate", "timeout_rate"], rows)
    num = {reward: {pop: {str(bt): {"agent": s.agent_score.mean, "human": s.human_score.mean,
                                    "collision_rate": s.collision_rate.rate, "timeout_rate": s.timeout_rate.rate}
                          for bt, s in d.items()} for pop, d in t.items()} for reward, t in tables.items()}
    b.numbers["beta_sweep"] = num["paper"]
    b.numbers["beta_sweep_seed"] = num["seed"]
    st["sweep"] = table
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for row, reward in enumerate(("paper", "seed")):
        for pop, d in tables[reward].items():
            bs = sorted(d)
            for ax, meas in zip(axes[row], ("agent_score", "human_score")):
                m = np.array([getattr(d[x], meas).mean for x in bs])
                e = np.array([getattr(d[x], meas).half_width for x in bs])
                ax.plot(bs, m, marker="o", ms=3, label=pop)
                ax.fill_between(bs, m - e, m + e, alpha=0.15)
        for ax, lab in zip(axes[row], ("agent score", "human score")):
            if st.get("beta") is not None:
                ax.axvline(st["beta"], color="k", ls="--", lw=1, label=f"β from the data = {beta_str(st['beta'])}")
            ax.axvline(PAPER_BETA, color="r", ls=":", lw=1, label=f"paper's β = {PAPER_BETA}")
            ax.set_ylabel(f"{reward} reward: mean {lab}", fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("β (weight of the agent's own outcome)")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"Velocity VI agent solved at each β (top: the paper's reward, bottom: the study's `seed` "
                 f"reward) against the data's model, {o.sweep_episodes} episodes per point, 95% CI bands")
    b.text(f"The velocity VI agent solved at each β ∈ {{{', '.join(beta_str(x) for x in betas)}}} against the "
           "velocity Laplace model of the data, under the paper's reward and under the study's own (`seed`) "
           "reward, evaluated on every shipped population with the same participants at every β (common random "
           f"numbers). The dashed line is the formula's β from the data, the dotted one the paper's {PAPER_BETA}.")
    b.figure("figures/beta_sweep.png", fig)
    # why the curves are (or are not) flat
    ref = max(betas)
    analysis = {}
    for reward in ("paper", "seed"):
        flat = [pop for pop, d in tables[reward].items() if _flat(d)]
        diff = {bt: _policy_difference(cfg, p, pols[reward][ref]) for bt, p in pols[reward].items()}
        changed = {bt: d[0] for bt, d in diff.items() if d is not None}
        analysis[reward] = {"flat_on": flat, "states_compared": next((d[1] for d in diff.values() if d), None),
                            "states_changed_vs_beta_max": {str(k): v for k, v in changed.items()}}
    b.numbers["beta_sweep_analysis"] = analysis
    pa, sa = analysis["paper"], analysis["seed"]
    most = max(pa["states_changed_vs_beta_max"].values(), default=0)
    lines = []
    if len(pa["flat_on"]) == len(pops):
        lines.append(
            f"**The sweep is flat on every population under the paper's reward**: all {len(betas)} values of β give "
            "the same games (means equal to floating point), so no β is \"best\". Why: in the paper's reward β "
            "enters only the arrival terms - the agent arriving first scores 30 - (1-β)·remaining(human), the human "
            "arriving first 30 - β·remaining(agent) - i.e. whoever arrives first, the other is credited its "
            "remaining path as if driven free. Both players lose the same 100 in a collision and both gain from an "
            "early end, so the two interests nearly coincide and β only trades a few steps of remaining path. "
            f"Solved at different β the agent does choose differently, but in at most {most} of "
            f"{pa['states_compared']} table states (vs β = {beta_str(ref)}), and none of those states is reached "
            "against these populations: the games are identical.")
    else:
        lines.append(f"Under the paper's reward the sweep is flat on {', '.join(pa['flat_on']) or 'no population'} "
                     f"(β changes the policy in at most {most} of {pa['states_compared']} table states).")
    smost = max(sa["states_changed_vs_beta_max"].values(), default=0)
    if len(sa["flat_on"]) == len(pops):
        lines.append(
            "**Under the study's `seed` reward β does not change play either**"
            + (f": the solved policies are the same in every one of the {sa['states_compared']} table states at "
               "every β" if smost == 0 else f": the policies differ in at most {smost} table states, none reached")
            + ". There β enters only the agent-arrives-first terminal (30 - (1-β)·remaining(human)); the human's "
            "arrival credits nobody and a collision is -100 whatever β, so avoiding the crash and arriving fix the "
            "choice before β matters.")
    else:
        changed = [p for p in pops if p not in sa["flat_on"]]
        lines.append(f"**Under the study's `seed` reward β changes play** on {', '.join(changed)} (the policies "
                     f"differ in up to {smost} table states); see the lower panels.")
    b.text("\n" + "\n\n".join(lines))
    best = {pop: max(d, key=lambda x: d[x].agent_score.mean) for pop, d in table.items()}
    if len(pa["flat_on"]) < len(pops):
        b.text("\nβ with the best agent score per population (paper reward): "
               + ", ".join(f"{p}: {beta_str(bt)} ({table[p][bt].agent_score.mean:.2f})" for p, bt in best.items()
                           if p not in pa["flat_on"]))
    b.numbers["beta_sweep_best"] = {p: bt for p, bt in best.items() if p not in pa["flat_on"]}


def _survey(b, o, st):
    ds = st.get("ds")
    if ds is None or not any(g.survey for g in ds.games):
        b.text("Paper's survey table (reference):\n")
        b.text(_md_table(["agent (paper)", "aggressively", "computer", "generously", "wisely", "predictable"],
                         [[PAPER_LABELS[k], *v] for k, v in PAPER_SURVEY.items()]))
        raise _Unavailable("the games carry no survey answers (the survey needs the study export, --export)")
    tab = survey_means(ds, PAPER_SURVEY_QUESTIONS)
    rows, csv_rows = [], []
    for r in tab.rows:
        name = STUDY_TO_AGENT.get(r.behavior, r.behavior)
        paper = PAPER_SURVEY.get(name)
        rows.append([r.behavior, r.games] + [f"{r.mean[q]:.2f} (paper {paper[i]:.2f})" if paper else f"{r.mean[q]:.2f}"
                                             for i, q in enumerate(PAPER_SURVEY_QUESTIONS)])
        csv_rows.append([r.behavior, r.games] + [r.mean[q] for q in PAPER_SURVEY_QUESTIONS]
                        + [r.n[q] for q in PAPER_SURVEY_QUESTIONS])
    b.text("Mean of each 1-7 answer per agent in the export (the paper's value in brackets where the paper "
           "reports that agent):\n")
    b.text(_md_table(["behavior", "answered", "aggressively", "computer", "generously", "wisely", "predictable"], rows))
    b.csv("survey.csv", ["behavior", "answered", *PAPER_SURVEY_QUESTIONS, *[f"n_{q}" for q in PAPER_SURVEY_QUESTIONS]],
          csv_rows)
    b.numbers["survey"] = {r.behavior: {"answered": r.games, "mean": r.mean, "n": r.n} for r in tab.rows}
    if tab.out_of_scale:
        b.text(f"\n{len(tab.out_of_scale)} answers outside 1-7 were left out.")


def _equilibrium(b, o, st):
    ds = st.get("ds")
    if ds is None:
        raise _Unavailable("no data")
    res = classify_trajectories(ds)
    labels = _classification_labels(res)
    n = len(labels)
    if n == 0:
        raise _Unavailable("no trajectory was classified")
    classes = ["careful", "aggressive", "neither"]
    classes += sorted(set(labels) - set(classes))
    rows, num = [], {}
    for c in classes:
        k = sum(1 for x in labels if x == c)
        ci = wilson_ci(k, n)
        rows.append([c, k, ci.rate * 100, ci.low * 100, ci.high * 100])
        num[c] = ci.to_dict()
    label = "human trajectories of the export" if o.export else "human trajectories of the collected games"
    b.text(f"Each of the {n} {label} classified as consistent with the careful strategy, the aggressive "
           "strategy (the two that can be in equilibrium), or neither; 95% Wilson intervals:\n")
    b.text(_md_table(["strategy", "games", "%", "95% low", "95% high"], rows))
    b.csv("equilibrium.csv", ["strategy", "games", "percent", "low", "high"], rows)
    b.numbers["equilibrium"] = num
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.5))
    pct = np.array([r[2] for r in rows])
    err = np.array([[r[2] - r[3] for r in rows], [r[4] - r[2] for r in rows]])
    ax.bar([r[0] for r in rows], pct, yerr=err, capsize=4, color=["tab:green", "tab:red", "tab:grey"][:len(rows)]
           + ["tab:blue"] * max(0, len(rows) - 3))
    for i, r in enumerate(rows):
        ax.text(i, r[4] + 1, f"{r[1]}", ha="center", fontsize=8)
    ax.set_ylabel("% of participants (95% CI)")
    ax.set_title("Participants following an equilibrium strategy")
    b.figure("figures/equilibrium.png", fig)


def _classification_labels(res) -> list[str]:
    """Per-trajectory labels from whatever classify_trajectories returns (a list of labels, a list of
    objects with a ``label``/``strategy`` attribute, a dict game -> label, or an object with ``labels``)."""
    if hasattr(res, "labels"):
        res = res.labels
    elif hasattr(res, "per_game"):
        res = res.per_game
    if isinstance(res, dict):
        res = list(res.values())
    out = []
    for x in res:
        if isinstance(x, str):
            out.append(x)
        elif isinstance(x, dict):
            out.append(str(x.get("label") or x.get("strategy") or x.get("class")))
        else:
            out.append(str(getattr(x, "label", None) or getattr(x, "strategy", None) or getattr(x, "cls", x)))
    return out


def _verdict(b, o, st):
    lines = []
    beta = st.get("beta")
    if beta is not None:
        rel = "far from" if abs(beta - PAPER_BETA) > 0.05 else "close to"
        lines.append(f"**β**: the formula gives β = {beta_str(beta)} on this data, {rel} the paper's {PAPER_BETA}"
                     + (" (the study export's scores are dominated by collisions, where both players lose 100 "
                        "together, so the correlation is near 1 and β near 0)" if o.export and beta < 0.05 else "")
                     + ".")
    ev = st.get("eval") or {}
    if ev and "sarl" in ev:
        s = ev["sarl"].summary
        comps = [c for c in st.get("comparisons", []) if c.measure in ("agent", "human")]
        worse = [c for c in comps if c.diff > 0 and c.p_holm < 0.01]        # other agent better than sarl
        beaten = [c for c in comps if c.diff < 0 and c.p_holm < 0.01]
        rank_a, tied_a = _rank(ev, "sarl", "agent_score")
        rank_h, tied_h = _rank(ev, "sarl", "human_score")
        tied = sorted(set(tied_a) & set(tied_h))
        strict = rank_a == 1 and rank_h == 1 and not worse
        lines.append(f"**SARL best?** The paper: SARL has the best agent and human scores (p < 0.01). Here on "
                     f"{st['population']}: SARL ranks {rank_a}/{len(ev)} by agent score "
                     f"({s.agent_score.mean:.2f}) and {rank_h}/{len(ev)} by human score ({s.human_score.mean:.2f})"
                     + (f", tied with {', '.join(tied)} (identical games on these participants)" if tied else "")
                     + "; significantly better than SARL (Holm p < 0.01): "
                     + (", ".join(sorted({f'{c.x} ({c.measure})' for c in worse})) or "none")
                     + "; significantly worse: " + (", ".join(sorted({f'{c.x} ({c.measure})' for c in beaten})) or "none")
                     + ". " + ("Does not reproduce as stated." if not strict else
                               "Best, but not better than " + ", ".join(tied) + ": SARL's advantage is not reproduced."
                               if tied else "Reproduces."))
        if "vel-vi" in ev:
            d = s.agent_score.mean - ev["vel-vi"].summary.agent_score.mean
            diff = _policy_difference(o.cfg, st["agents"].get("sarl"), st["agents"].get("vel-vi"))
            lines.append(f"**SARL vs velocity VI (β=1)**: the paper reports {PAPER_SCORES['sarl'][0] - PAPER_SCORES['vel-vi'][0]:+.2f} "
                         f"agent score for SARL; here {d:+.2f}"
                         + (f" (the two solved policies choose differently in {diff[0]} of the {diff[1]} states the "
                            "study's tables cover)" if diff else "") + ".")
    if ev:
        pk = [k for k in ev if k in PAPER_SCORES]
        if len(pk) >= 3:
            ours = np.array([ev[k].summary.agent_score.mean for k in pk])
            paper = np.array([PAPER_SCORES[k][0] for k in pk])
            from scipy.stats import spearmanr  # scipy is heavy to import: loaded only when used
            rho = spearmanr(ours, paper).statistic
            lines.append(f"**Ordering of agents** (agent score, {len(pk)} agents the paper reports): Spearman "
                         f"ρ = {rho:.2f} between this run on {st['population']} and the paper.")
    dr = b.numbers.get("data_rows") or {}
    if o.export and dr:
        bits = []
        for beh, v in dr.items():
            k = STUDY_TO_AGENT.get(beh, beh)
            if k in PAPER_SCORES:
                inside = v["agent"]["low"] <= PAPER_SCORES[k][0] <= v["agent"]["high"]
                bits.append(f"{k}: data {v['agent']['mean']:.2f} vs paper {PAPER_SCORES[k][0]:.2f}"
                            f" ({'within' if inside else 'outside'} the 95% CI)")
        if bits:
            lines.append("**Data-gathering agents in the real games** (agent score): " + "; ".join(bits) + ".")
    if dr:
        same = _matching_rows(dr)
        if same:
            lines.append("**The paper's results table and the data**: " + "; ".join(
                f"the paper's {PAPER_LABELS[k]} row ({PAPER_SCORES[k][0]:.2f}, {PAPER_SCORES[k][1]:.2f}) equals the "
                f"{beh} games of the data to 0.01" + (" - a different agent than the label says" if STUDY_TO_AGENT.get(beh) != k else "")
                for k, beh in same) + ".")
    rv = b.numbers.get("reward_variants") or {}
    if rv:
        bits = []
        for k, v in rv.items():
            if v["paper"] is None:
                continue
            bits.append(f"{k}: {v['paper']['agent_score']['mean']:.2f} → {v['seed']['agent_score']['mean']:.2f} "
                        f"(timeouts {v['paper']['timeout_rate']['rate']:.2f} → {v['seed']['timeout_rate']['rate']:.2f})")
        lines.append("**`paper` vs `seed` reward** (agent score paper → seed): " + "; ".join(bits) + ". "
                     "The paper's text says the β = 0 agent 'moves down and remains there forever'; "
                     + (f"under `seed` the altruist times out in {rv['altruist']['seed']['timeout_rate']['rate']:.0%} of games"
                        f" and under `paper` in {rv['altruist']['paper']['timeout_rate']['rate']:.0%}."
                        if "altruist" in rv and rv["altruist"]["paper"] else "see the table above."))
    val = st.get("validation")
    if val is not None:
        best = min((x for x in val.summaries if x.kind == "loao"), key=lambda x: x.chi2_score)
        lines.append(f"**Validated humans**: leave one agent out, the best model of people here is `{best.model}` "
                     f"(score chi-square {best.chi2_score:.1f} vs {best.chi2_critical:.2f}, score MAE "
                     f"{best.score_mae:.2f} vs {best.score_mae_noise:.2f} from the real means' noise); see "
                     "'How human are the simulated humans'.")
    pr = st.get("predictions") or {}
    if pr:
        ev_err = [v["error"]["velocity"] for v in pr.values() if v["error"].get("velocity") is not None]
        nv_err = [v["error"]["no_velocity"] for v in pr.values() if v["error"].get("no_velocity") is not None]
        if ev_err:
            paper_v = np.mean([abs(p[1] - p[0]) for p in PAPER_PREDICTIONS.values()])
            lines.append(f"**Predictions**: mean absolute error of the exact predictions {np.mean(ev_err):.2f} with "
                         f"velocity" + (f", {np.mean(nv_err):.2f} without" if nv_err else "")
                         + f" (paper: {paper_v:.2f} with velocity). The paper's conclusion that the model predicts "
                         "badly " + ("holds here too." if np.mean(ev_err) > 5 else "does not carry over: here it predicts well."))
    eq = b.numbers.get("equilibrium") or {}
    if eq and "neither" in eq:
        lines.append(f"**Equilibrium strategies**: {eq['neither']['rate']:.0%} of the participants followed neither "
                     "equilibrium strategy (the paper: 'most of the participants did not follow a strategy that could be "
                     "in a Nash equilibrium').")
    if not o.export:
        lines.append("_This run used synthetic participants (no --export): the numbers test the protocol, not the "
                     "paper's human results; run with the study export for the real-data rows._")
    if not lines:
        raise _Unavailable("no numbers to compare (earlier sections failed)")
    b.text("\n".join(f"- {x}" for x in lines))
    b.numbers["verdict"] = lines


def _rank(ev: dict, name: str, measure: str) -> tuple[int, list[str]]:
    """Competition rank of ``name`` by mean ``measure`` (1 = best; ties share a rank) and the agents whose
    mean equals its own (to 1e-9)."""
    m = {k: getattr(r.summary, measure).mean for k, r in ev.items()}
    rank = 1 + sum(v > m[name] + 1e-9 for v in m.values())
    return rank, [k for k, v in m.items() if k != name and abs(v - m[name]) <= 1e-9]


def _matching_rows(data_rows: dict) -> list[tuple[str, str]]:
    """(paper agent, data behavior) pairs whose mean agent and human scores agree to 0.01."""
    out = []
    for k, (pa, ph, _) in PAPER_SCORES.items():
        for beh, v in data_rows.items():
            if abs(v["agent"]["mean"] - pa) < 0.01 and abs(v["human"]["mean"] - ph) < 0.01:
                out.append((k, beh))
    return out


def _policy_difference(cfg, p, q):
    """(states where p and q choose differently, states compared) over the study's table states."""
    if p is None or q is None:
        return None
    try:
        tp, tq = table_from_policy(p, cfg), table_from_policy(q, cfg)
    except Exception:  # noqa: BLE001
        return None
    return sum(tp[k] != tq.get(k) for k in tp), len(tp)


def _earlier_files(out: Path) -> list[str]:
    """The files an earlier report in ``out`` listed in its numbers.json (relative paths), if any."""
    try:
        listed = json.loads((out / "numbers.json").read_text(encoding="utf-8")).get("files") or []
    except (OSError, ValueError, AttributeError):
        return []
    return [f for f in listed if isinstance(f, str)]


def _write(b: _Builder) -> ReportResult:
    """Every file of the report, atomically, ``report.md`` last; then the files an earlier report in the
    same folder listed and this one did not write are removed (nothing else in the folder is touched), so
    the folder never mixes two runs' results."""
    out = b.out
    out.mkdir(parents=True, exist_ok=True)
    earlier = _earlier_files(out)
    rels = list(b.files) + (["collected.jsonl"] if b.collected is not None else []) + ["numbers.json", "report.md"]
    b.numbers["files"] = rels
    written = []
    for rel, data in b.files.items():
        written.append(write_atomic(out / rel, data))
    if b.collected is not None:  # the collected games, so fit / beta / solve can be rerun on them
        written.append(write_dataset(b.collected, out / "collected.jsonl"))
    b.numbers["sections"] = b.sections
    written.append(write_atomic(out / "numbers.json", to_json(_jsonable(b.numbers))))
    md = "\n".join(b.md) + "\n"
    report = write_atomic(out / "report.md", md)
    written.append(report)
    root = out.resolve()
    for rel in sorted(set(earlier) - set(rels)):
        p = (out / rel).resolve()
        if p.is_relative_to(root) and p.is_file():      # only what the earlier report listed, inside out
            p.unlink()
            if p.parent != root and not any(p.parent.iterdir()):
                p.parent.rmdir()
    return ReportResult(report, written, dict(b.sections), b.numbers)


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, float) and (math.isnan(o) or math.isinf(o)):
        return None
    if isinstance(o, np.floating):
        return _jsonable(float(o))
    if isinstance(o, np.integer):
        return int(o)
    if hasattr(o, "to_dict"):
        return _jsonable(o.to_dict())
    return o


__all__ = ["reproduce", "ReportOptions", "ReportResult", "PAPER_SCORES", "PAPER_PREDICTIONS", "PAPER_SURVEY",
           "PAPER_BETA"]
