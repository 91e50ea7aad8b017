"""Validation of models of people by what they predict people do with an agent they have not seen.

:func:`validate` (``narrow-road validate-humans EXPORT --humans SPEC ...``) scores each model (a
:mod:`recipe <narrow_road.humans.recipe>`, refitted per fold, or a fixed SPEC, scored as is and flagged
"not refitted") on a study export (or any dataset of games against several behaviors):

* **Leave one agent out** (``loao``): for each behavior, the model is fitted on the games of the *other*
  behaviors only, then plays ``episodes`` games against that behavior's agent *as played*
  (:mod:`narrow_road.agents.played`: the agent its logged moves show).  Per agent and quantity - mean agent
  score, human score, welfare, collision rate, the share of games the agent passed first, mean steps - the
  prediction (the simulated mean) beside the real one (the agent's real games replayed through the rules,
  with the real mean's standard error and 95% interval: Student-t for means, Wilson for rates) and a 95%
  *predictive interval* for the mean of a sample of the real size (2.5% / 97.5% quantiles of the means of
  ``pi_draws`` resamples of that size from the simulated games).
* **In-sample** (``in-sample``): the same, fitted on every game (recipes only: a fixed SPEC has one set
  of rows, ``loao``, flagged not refitted - if it was fitted on these games they are in-sample rows).
* Summary per model and row kind: score MAE (agent score) and collision-rate MAE (percentage points),
  each beside the MAE a perfect model would have from the real means' own noise alone
  (``sqrt(2/pi) * SE_real`` averaged over the agents, the expected |error| of an exact prediction);
  Spearman rank correlation of the agents by agent score; coverage (share of agents whose real value lies
  in its predictive interval, for the score, the collision rate, and over all quantities); the chi-square
  of the scores ``sum ((pred - real) / SE_real)^2`` against the 95% point of a chi-square with one degree of
  freedom per agent (9.49 for four), and the same for the collision counts, binomial at the predicted rate
  ``sum (k - n p)^2 / (n p (1 - p))``.
* **Held-out move log-likelihood**: k-fold by game (:func:`narrow_road.humans.laplace.fold_assignment`),
  per move; for a fixed SPEC the in-sample value on every game.
* **Distributional score** (``dist_ll``): the mean log-likelihood of each real game's outcome features under
  the simulated distribution for its agent, summed over the features - outcome (arrived / collision /
  timeout), who passed first (agent / human / both / none), steps, and where each car first waited (the cell
  of its first move that was not an advance, or "never") - each a histogram of the simulated games with
  half a count added to every category (Jeffreys smoothing); a sum of marginal likelihoods, the way
  driving-simulation realism benchmarks (e.g. WOSAC) score simulated agents feature by feature.  Beside
  it, ``dist_ll_reference``: the same score of the real games under their own leave-one-game-out histograms
  (a reference, not a bound: a good model's thousands of simulated games can beat a histogram of ~85).

Same seed, same result: each agent's simulated games use one seed derived from ``seed`` and the agent,
shared by every model (common random numbers), and each fit gets its own generator from ``seed``.

The games are simulated by the ``simulate`` the caller passes in: the engine's
:func:`narrow_road.experiments.engine.run_episodes` (the command line, the report and the tests pass it), or
anything with its signature whose result has ``.dataset.games``.  The engine is a floor above the humans
(it plays any agent against any humans), so this module - which lives with the models it validates - does
not import it; the intervals come from :mod:`narrow_road.stats`, the toolkit's one statistics module.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy import stats as sps

from narrow_road.agents.played import behavior_agreement, played_policy
from narrow_road.files import atomic_writer
from narrow_road.data.records import Dataset, GameRecord
from narrow_road.data.validate import uncapped
from narrow_road.stats import mean_ci, wilson_ci
from narrow_road.grid.rules import (
    ADVANCE, AGENT, ARRIVED, COLLISION, FIRST_AGENT, FIRST_BOTH, FIRST_HUMAN, FIRST_NONE, HUMAN, N_ACTIONS, RUNNING,
    STAY, GridConfig, advance, initial_state,
)
from narrow_road.humans.laplace import fold_assignment
from narrow_road.humans.recipe import Recipe, game_loglik, resolve

QUANTITIES = ("agent_score", "human_score", "welfare", "collision_rate", "agent_first", "steps")
RATES = ("collision_rate", "agent_first")
FEATURES = ("outcome", "first", "steps", "agent_wait", "human_wait")
MIN_GAMES = 10
LEVEL_CHI2 = 0.95


class ValidationError(ValueError):
    """Data or models that cannot be validated; the message says which and why."""


# ---- outcome features of games --------------------------------------------------------------------

@dataclass
class GameFeatures:
    """Per-game outcome features (index = game), for real and simulated games alike."""

    agent_score: np.ndarray
    human_score: np.ndarray
    outcome: np.ndarray       # 0 arrived (both), 1 collision, 2 timeout (rules' outcome codes - 1)
    first: np.ndarray         # engine FIRST_* code: 0 none, 1 agent, 2 human, 3 both
    steps: np.ndarray
    agent_wait: np.ndarray    # 0 never, else 1 + the cell of its first move that was not an advance
    human_wait: np.ndarray

    def __len__(self):
        return len(self.agent_score)

    def values(self, q: str) -> np.ndarray:
        if q == "welfare":
            return self.agent_score + self.human_score
        if q == "collision_rate":
            return (self.outcome == 1).astype(float)
        if q == "agent_first":
            return (self.first == 1).astype(float)
        if q == "steps":
            return self.steps.astype(float)
        return getattr(self, q).astype(float)


def game_features(games: list[GameRecord], cfg: GridConfig) -> GameFeatures:
    """Replay ``games`` (all at once) through the rules and read their outcome features."""
    B = len(games)
    if B == 0:
        z = np.zeros(0)
        return GameFeatures(z, z, z.astype(int), z.astype(int), z.astype(int), z.astype(int), z.astype(int))
    c = uncapped(cfg)
    T = max(g.steps for g in games)
    lens = np.array([g.steps for g in games])
    aa = np.full((B, T), STAY, np.int64)
    ha = np.full((B, T), STAY, np.int64)
    ac = np.full((B, T), -1, np.int64)
    hc = np.full((B, T), -1, np.int64)
    for b, g in enumerate(games):
        n = g.steps
        aa[b, :n], ha[b, :n], ac[b, :n], hc[b, :n] = g.agent_actions, g.human_actions, g.agent_cells, g.human_cells
    s = initial_state(c, B)
    a_home = np.full(B, -1)
    h_home = np.full(B, -1)
    for t in range(T):
        live = lens > t
        hold = s.outcome.copy()
        s.outcome = np.where(live, s.outcome, -1)
        nxt = advance(c, s, aa[:, t], ha[:, t], illegal="stay")
        nxt.outcome = np.where(live, nxt.outcome, hold)
        s = nxt
        ok = live & (s.outcome != COLLISION)          # a move into a collision arrives nowhere
        a_home = np.where((a_home < 0) & ok & (s.agent == c.goal[AGENT]), t, a_home)
        h_home = np.where((h_home < 0) & ok & (s.human == c.goal[HUMAN]), t, h_home)
    out = np.where(s.outcome == ARRIVED, 0, np.where(s.outcome == COLLISION, 1, 2))
    out = np.where(s.outcome == RUNNING, 2, out)
    ah, hh = a_home >= 0, h_home >= 0
    first = np.full(B, FIRST_NONE)
    first = np.where(ah & (~hh | (a_home < h_home)), FIRST_AGENT, first)
    first = np.where(hh & (~ah | (h_home < a_home)), FIRST_HUMAN, first)
    first = np.where(ah & hh & (a_home == h_home), FIRST_BOTH, first)

    def wait(cells, acts, goal):
        cols = np.arange(T)[None]
        m = (cols < lens[:, None]) & (acts != ADVANCE) & (cells != goal) & (cells >= 0)
        k = np.where(m.any(axis=1), m.argmax(axis=1), -1)
        return np.where(k >= 0, 1 + cells[np.arange(B), np.maximum(k, 0)], 0)

    return GameFeatures(s.agent_score.astype(float), s.human_score.astype(float), out, first, lens.copy(),
                        wait(ac, aa, c.goal[AGENT]), wait(hc, ha, c.goal[HUMAN]))


def _categories(cfg: GridConfig) -> dict[str, int]:
    return {"outcome": 3, "first": 4, "steps": cfg.max_steps + 2, "agent_wait": cfg.n_cells + 1,
            "human_wait": cfg.n_cells + 1}


def _feature_codes(f: GameFeatures, cfg: GridConfig, name: str) -> np.ndarray:
    v = getattr(f, name)
    return np.minimum(v, cfg.max_steps + 1) if name == "steps" else v


def dist_ll(real: GameFeatures, sim: GameFeatures, cfg: GridConfig) -> dict[str, float]:
    """Mean per real game of log p_sim(feature), per feature (Jeffreys-smoothed histograms) and summed."""
    out = {}
    for name, K in _categories(cfg).items():
        h = np.bincount(_feature_codes(sim, cfg, name), minlength=K)[:K] + 0.5
        p = h / h.sum()
        out[name] = float(np.mean(np.log(p[_feature_codes(real, cfg, name)])))
    out["total"] = float(sum(out[n] for n in FEATURES))
    return out


def dist_ll_reference(real: GameFeatures, cfg: GridConfig) -> dict[str, float]:
    """The same score of the real games under their own leave-one-game-out histograms."""
    out = {}
    n = len(real)
    for name, K in _categories(cfg).items():
        x = _feature_codes(real, cfg, name)
        h = np.bincount(x, minlength=K)[:K].astype(float)
        p = (h[x] - 1 + 0.5) / (n - 1 + 0.5 * K)
        out[name] = float(np.mean(np.log(p)))
    out["total"] = float(sum(out[n] for n in FEATURES))
    return out


# ---- one agent: predicted vs real --------------------------------------------------------------------

def _real_summary(v: np.ndarray, rate: bool):
    n = len(v)
    if rate:
        k = int(round(v.sum()))
        ci = wilson_ci(k, n)
        p = k / n
        return float(p), math.sqrt(max(p * (1 - p), 1e-12) / n), ci.low, ci.high
    ci = mean_ci(v)
    se = float(v.std(ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
    return float(ci.mean), se, float(ci.low), float(ci.high)


def compare(real: GameFeatures, sim: GameFeatures, rng: np.random.Generator, draws: int = 2000) -> dict:
    """Per quantity: real mean, SE, 95% CI; predicted mean, its Monte Carlo SE, 95% predictive interval
    for a sample of the real size; covered; z = (pred - real) / SE_real."""
    n, N = len(real), len(sim)
    idx = rng.integers(N, size=(draws, n))
    out = {}
    for q in QUANTITIES:
        rv, sv = real.values(q), sim.values(q)
        r, se, lo, hi = _real_summary(rv, q in RATES)
        pred = float(sv.mean())
        means = sv[idx].mean(axis=1)
        pl, ph = (float(x) for x in np.quantile(means, [0.025, 0.975]))
        out[q] = {"real": r, "real_se": se, "real_low": lo, "real_high": hi, "pred": pred,
                  "pred_se": float(sv.std(ddof=1) / math.sqrt(N)) if N > 1 else float("nan"),
                  "pi_low": pl, "pi_high": ph, "covered": bool(pl <= r <= ph),
                  "z": (pred - r) / se if se > 0 else float("nan"), "n_real": n, "n_sim": N}
    k = int(round(real.values("collision_rate").sum()))
    p = min(max(out["collision_rate"]["pred"], 0.5 / N), 1 - 0.5 / N)
    out["collision_rate"]["real_count"] = k
    out["collision_rate"]["chi2_count"] = float((k - n * p) ** 2 / (n * p * (1 - p)))
    return out


# ---- the report ---------------------------------------------------------------------------------------

@dataclass
class AgentRow:
    model: str
    kind: str                 # loao | in-sample
    behavior: str
    agent: str                # the played agent's name
    quantities: dict
    dist_ll: dict
    dist_ll_reference: dict
    fit_games: int


@dataclass
class ModelSummary:
    model: str
    description: str
    refitted: bool
    kind: str
    agents: int
    score_mae: float
    score_mae_noise: float
    collision_mae_pp: float
    collision_mae_noise_pp: float
    rank_corr: float
    coverage_score: float
    coverage_collision: float
    coverage_all: float
    chi2_score: float
    chi2_collisions: float
    chi2_critical: float
    dist_ll: float
    dist_ll_reference: float
    move_ll: float = float("nan")     # held-out per move (k-fold) for a recipe; in-sample for a fixed SPEC
    move_ll_kind: str = ""
    fit_seconds: float = 0.0
    seconds: float = 0.0

    @property
    def passes(self) -> bool:
        return self.chi2_score < self.chi2_critical and self.chi2_collisions < self.chi2_critical \
            and self.coverage_score == 1.0


@dataclass
class ValidationReport:
    source: str
    behaviors: list[str]
    episodes: int
    seed: int
    folds: int
    summaries: list[ModelSummary]
    rows: list[AgentRow]
    played: list[dict] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"source": self.source, "behaviors": self.behaviors, "episodes": self.episodes, "seed": self.seed,
                "folds": self.folds, "played": self.played,
                "summaries": [asdict(s) | {"passes": s.passes} for s in self.summaries],
                "rows": [asdict(r) for r in self.rows]}

    def csv_rows(self) -> list[dict]:
        out = []
        for r in self.rows:
            for q, d in r.quantities.items():
                out.append({"model": r.model, "kind": r.kind, "behavior": r.behavior, "quantity": q,
                            **{k: d.get(k) for k in ("real", "real_se", "real_low", "real_high", "pred",
                                                     "pred_se", "pi_low", "pi_high", "covered", "z", "n_real",
                                                     "n_sim")}})
        return out


def summarize(rows: list[AgentRow]) -> dict:
    K = len(rows)
    q = lambda name, key: np.array([r.quantities[name][key] for r in rows], float)  # noqa: E731
    err = np.abs(q("agent_score", "pred") - q("agent_score", "real"))
    cerr = np.abs(q("collision_rate", "pred") - q("collision_rate", "real"))
    c = math.sqrt(2 / math.pi)
    rho = float(sps.spearmanr(q("agent_score", "pred"), q("agent_score", "real")).statistic) if K > 2 else float("nan")
    cov_all = np.mean([r.quantities[x]["covered"] for r in rows for x in QUANTITIES])
    ceil = np.array([r.dist_ll_reference["total"] for r in rows])
    dl = np.array([r.dist_ll["total"] for r in rows])
    n = q("agent_score", "n_real")
    return {
        "agents": K, "score_mae": float(err.mean()), "score_mae_noise": float(c * q("agent_score", "real_se").mean()),
        "collision_mae_pp": float(100 * cerr.mean()),
        "collision_mae_noise_pp": float(100 * c * q("collision_rate", "real_se").mean()),
        "rank_corr": rho,
        "coverage_score": float(np.mean([r.quantities["agent_score"]["covered"] for r in rows])),
        "coverage_collision": float(np.mean([r.quantities["collision_rate"]["covered"] for r in rows])),
        "coverage_all": float(cov_all),
        "chi2_score": float(np.sum(q("agent_score", "z") ** 2)),
        "chi2_collisions": float(np.sum(q("collision_rate", "chi2_count"))),
        "chi2_critical": float(sps.chi2.ppf(LEVEL_CHI2, K)),
        "dist_ll": float(np.sum(dl * n) / n.sum()), "dist_ll_reference": float(np.sum(ceil * n) / n.sum()),
    }


def _check_data(ds: Dataset, min_games: int) -> list[str]:
    behaviors = sorted({g.behavior for g in ds.games if g.scored and g.behavior is not None})
    if len(behaviors) < 2:
        have = behaviors[0] if behaviors else "none"
        raise ValidationError(f"leave-one-agent-out needs games against at least two behaviors; "
                              f"{ds.source or 'the data'} has {len(behaviors)} ({have})")
    for b in behaviors:
        n = sum(1 for g in ds.games if g.scored and g.behavior == b)
        if n < min_games:
            raise ValidationError(f"behavior {b!r} has only {n} scored games; at least {min_games} are needed "
                                  f"to compare means (drop it with --behaviors or collect more)")
    return behaviors


def sim_seed(seed: int, behavior: str) -> int:
    """The seed of one agent's simulated games: the same for every model (common random numbers)."""
    import zlib
    return int(np.random.SeedSequence([int(seed), zlib.crc32(behavior.encode())]).generate_state(1)[0])


def validate(data: Dataset, models, *, simulate, tables: dict | None = None, cfg: GridConfig | None = None,
             episodes: int = 4000, seed: int = 0, folds: int = 5, pi_draws: int = 2000,
             min_games: int = MIN_GAMES, in_sample: bool = True, progress=None) -> ValidationReport:
    """Validate ``models`` (humans SPECs / recipe names, or :class:`Recipe` objects) on ``data``
    (module doc).  ``simulate``: the engine's ``run_episodes`` (module doc); ``tables``: the behaviors'
    exported tables (for the played agents); ``folds = 0`` skips the move likelihood; ``progress(message)``
    is called per stage."""
    import time


    say = progress or (lambda m: None)
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 2:
        raise ValidationError(f"episodes must be an integer >= 2, got {episodes!r}")
    if isinstance(folds, bool) or not isinstance(folds, (int, np.integer)) or folds < 0 or folds == 1:
        raise ValidationError(f"folds must be 0 (skip the move likelihood) or >= 2, got {folds!r}")
    games = [g for g in data.games if g.scored and g.steps > 0]
    ds = Dataset(games, data.skipped, data.source)
    behaviors = _check_data(ds, min_games)
    boards = {(g.n, g.bays) for g in games}
    if len(boards) != 1:
        raise ValidationError(f"the games are played on {len(boards)} boards; validate one board at a time")
    n, bays = next(iter(boards))
    cfg = (cfg or GridConfig()).with_(n=n, bays=bays)
    tables = tables or {}
    recipes = [m if isinstance(m, Recipe) else resolve(str(m), cfg) for m in models]
    if not recipes:
        raise ValidationError("no models to validate: pass --humans SPEC at least once")
    by_b = {b: [g for g in games if g.behavior == b] for b in behaviors}
    real = {b: game_features(by_b[b], cfg) for b in behaviors}
    ceiling = {b: dist_ll_reference(real[b], cfg) for b in behaviors}
    say(f"building the played agents of {len(behaviors)} behaviors")
    agents, played_info = {}, []
    for b in behaviors:
        info = behavior_agreement(ds, b, tables.get(b), cfg, seed=seed, reps=500)
        agents[b] = played_policy(ds, b, tables.get(b), cfg, name=f"played:{b}", info=info)
        played_info.append({"behavior": b, "verdict": info.verdict, "agree": info.agree, "moves": info.moves,
                            "table_weight": info.table_weight, "games": len(by_b[b])})
    ss = np.random.SeedSequence(int(seed))
    fold_of = fold_assignment(len(games), folds, np.random.default_rng(seed)) if folds else None
    moves = np.array([g.steps for g in games])
    summaries, rows = [], []
    for mi, rec in enumerate(recipes):
        t_model = time.perf_counter()
        fit_s = 0.0
        fit_rng = np.random.default_rng(ss.spawn(1)[0]) if mi == 0 else np.random.default_rng(
            np.random.SeedSequence([int(seed), mi]))

        def fit(train: list[GameRecord], label: str):
            nonlocal fit_s
            say(f"{rec.name}: fit {label}")
            t = time.perf_counter()
            try:
                pol = rec.fit(Dataset(train, [], ds.source), cfg, fit_rng)
            except (ValueError, KeyError, OSError) as e:
                raise ValidationError(f"{rec.name}: fitting {label} failed: {e}") from None
            fit_s += time.perf_counter() - t
            return pol

        def play(pol, b):
            res = simulate(cfg, agents[b], pol, int(episodes), sim_seed(seed, b), record=True,
                           agent_name=f"played:{b}", humans_name=rec.name)
            return game_features(res.dataset.games, cfg)

        def row(kind, b, pol, fit_games):
            say(f"{rec.name}: {kind}: play {episodes} games against played:{b}")
            sim = play(pol, b)
            prng = np.random.default_rng(np.random.SeedSequence([int(seed), mi, behaviors.index(b), kind == "loao"]))
            return AgentRow(rec.name, kind, b, f"played:{b}", compare(real[b], sim, prng, pi_draws),
                            dist_ll(real[b], sim, cfg), ceiling[b], fit_games)

        fixed_pol = None if rec.refitted else fit(games, "(fixed SPEC, not refitted)")
        # a fixed SPEC has one set of rows (its leave-one-agent-out rows are its in-sample rows)
        kinds = [("loao", None)] + ([("in-sample", None)] if in_sample and fixed_pol is None else [])
        model_rows = {}
        for kind, _ in kinds:
            rs = []
            if kind == "in-sample":
                pol = fit(games, "on every game")
                rs = [row(kind, b, pol, len(games)) for b in behaviors]
            else:
                for b in behaviors:
                    train = [g for g in games if g.behavior != b]
                    pol = fixed_pol or fit(train, f"without {b}")
                    rs.append(row(kind, b, pol, len(train) if fixed_pol is None else len(games)))
            model_rows[kind] = rs
            rows.extend(rs)
        # move likelihood
        ll, ll_kind = float("nan"), ""
        if fixed_pol is not None:
            v = game_loglik(fixed_pol, games, cfg)
            if v is not None:
                ll, ll_kind = float(v.sum() / moves.sum()), "in-sample (fixed SPEC)"
        elif folds:
            tot = 0.0
            ok = True
            for f in range(folds):
                tr = [g for g, k in zip(games, fold_of) if k != f]
                te = [g for g, k in zip(games, fold_of) if k == f]
                v = game_loglik(fit(tr, f"move-likelihood fold {f + 1}/{folds}"), te, cfg)
                if v is None:
                    ok = False
                    break
                tot += float(v.sum())
            if ok:
                ll, ll_kind = tot / moves.sum(), f"{folds}-fold held out"
        secs = time.perf_counter() - t_model
        for kind, rs in model_rows.items():
            summaries.append(ModelSummary(rec.name, rec.description, rec.refitted, kind, **summarize(rs),
                                          move_ll=ll, move_ll_kind=ll_kind, fit_seconds=fit_s, seconds=secs))
        say(f"{rec.name}: done in {secs:.1f} s")
    return ValidationReport(ds.source, behaviors, int(episodes), int(seed), int(folds), summaries, rows, played_info)


# ---- the figure --------------------------------------------------------------------------------------

def plot(report: ValidationReport, path, kind: str = "loao", quantity: str = "agent_score") -> None:
    """:func:`figure` written to ``path`` (PNG, atomically)."""
    import matplotlib.pyplot as plt  # matplotlib is heavy to import: loaded only when used

    fig = figure(report, kind, quantity)
    with atomic_writer(path, "wb") as f:
        fig.savefig(f, format="png", dpi=110)
    plt.close(fig)


def figure(report: ValidationReport, kind: str = "loao", quantity: str = "agent_score"):
    """Predicted vs real per agent, one panel per model: the real mean with its 95% CI and the prediction
    with its 95% predictive interval for a sample of the real size (a matplotlib Figure)."""
    import matplotlib  # matplotlib is heavy to import: loaded only when used
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # matplotlib is heavy to import: loaded only when used

    models = list(dict.fromkeys(r.model for r in report.rows if r.kind == kind))
    fig, axes = plt.subplots(1, max(len(models), 1), figsize=(3.4 * max(len(models), 1) + 0.6, 3.6),
                             squeeze=False, sharey=True)
    for ax, m in zip(axes[0], models):
        rs = [r for r in report.rows if r.model == m and r.kind == kind]
        x = np.arange(len(rs))
        d = [r.quantities[quantity] for r in rs]
        real = np.array([v["real"] for v in d])
        ax.errorbar(x - 0.12, real, yerr=[real - [v["real_low"] for v in d], [v["real_high"] for v in d] - real],
                    fmt="o", color="black", capsize=3, label="real (95% CI)")
        pred = np.array([v["pred"] for v in d])
        ax.errorbar(x + 0.12, pred, yerr=[pred - [v["pi_low"] for v in d], [v["pi_high"] for v in d] - pred],
                    fmt="s", color="tab:blue", capsize=3, label="predicted (95% PI)")
        ax.set_xticks(x, [r.behavior.replace("Behavior", "") for r in rs], rotation=30, fontsize=8)
        summ = next((s for s in report.summaries if s.model == m and s.kind == kind), None)
        title = m if summ is None else f"{m}\nMAE {summ.score_mae:.1f}, chi2 {summ.chi2_score:.1f}"
        ax.set_title(title + ("" if summ is None or summ.refitted else " (not refitted)"), fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(quantity.replace("_", " ") + (" (leave one agent out)" if kind == "loao" else ""))
    axes[0][0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return fig


__all__ = ["validate", "ValidationReport", "ModelSummary", "AgentRow", "ValidationError", "game_features",
           "GameFeatures", "compare", "dist_ll", "dist_ll_reference", "summarize", "plot", "figure", "QUANTITIES", "FEATURES"]
