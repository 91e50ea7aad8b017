"""CLI commands on agents: ``agents`` (the names), ``predict`` (exact expected scores against a human
model) and ``equilibrium`` (exploitability of the Theorem's pair and of any two agent SPECs)."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import numpy as np
import typer

from narrow_road import registry
from narrow_road.planning.agents import PLANNED
from narrow_road.cli.app import app
from narrow_road.cli.common import console, fail, print_json, table
from narrow_road.cli.vocab import NOTATION, hidden, one
from narrow_road.cli.models import load_model_or_fail, read_games_or_fail
from narrow_road.equilibria import classify_trajectories, exploitability
from narrow_road.grid.rules import AGENT, GameConfigError, GridConfig, HUMAN
from narrow_road.planning import evaluate
from narrow_road.registry import SpecError, make_agent
from narrow_road.cli.models import load_model_or_fail
from narrow_road.equilibria import exploitability
from narrow_road.grid.rules import AGENT, HUMAN, GameConfigError, GridConfig


@app.command()
def agents(json_out: bool = typer.Option(False, "--json", help="machine-readable JSON")):
    """List the agent names and SPEC forms with a line of help each."""

    registry._load_providers()
    rows = [{"name": n, "help": h} for n, (_, h) in sorted(registry._AGENTS.items())]
    rows += [{"name": f"{p}:...", "help": h} for p, (_, h) in sorted(registry._AGENT_PREFIXES.items())]
    if json_out:
        print_json({"agents": rows})
        return
    console.print(table("agents (use a name or a prefixed SPEC)", ["SPEC", "what it is"],
                        [[r["name"], r["help"]] for r in rows]))


def _make_agent_or_fail(spec: str, cfg, **kw):

    try:
        return make_agent(spec, cfg, **kw)
    except SpecError as e:
        fail(str(e))
    except (ValueError, OSError, KeyError, TypeError) as e:
        fail(f"agent SPEC {spec!r}: {e}")


@app.command()
def predict(
    model: Path = typer.Option(..., "--model", help="human MODEL.json written by `fit`"),
    agent: List[str] = typer.Option(..., "--agent", help="agent SPEC (name or table:PATH#NAME); repeatable"),
    plan_with_model: bool = typer.Option(True, "--plan-with-model/--plan-with-default",
                                         help="planning agents (vi, sarl, ...) solve against MODEL "
                                              "(default) or against their default human model"),
    horizon: Optional[int] = typer.Option(None, "--horizon", help="cap the game at this many steps "
                                          "(default: uncapped when every game ends, else the step cap)"),
    json_out: bool = typer.Option(False, "--json", help="machine-readable JSON"),
):
    """Exact expected scores of agents against a human model.

    Agent, human and welfare scores [game units], the collision and timeout probabilities and the expected
    game length [grid steps].
    """

    if not model.is_file():
        fail(f"--model {model}: no such file")
    m = load_model_or_fail(model)
    cfg = m.model_cfg
    rows = []
    for spec in agent:
        kw = {"model": m} if (plan_with_model and spec.strip() in PLANNED) else {}
        pol = _make_agent_or_fail(spec, cfg, **kw)
        try:
            pr = evaluate(cfg, pol, m, velocity=m.velocity, horizon=horizon)
        except ValueError as e:
            fail(f"cannot evaluate {spec!r} against {model}: {e}")
        rows.append({"agent": spec, "agent_score": pr.agent_score, "human_score": pr.human_score,
                     "welfare": pr.welfare, "collision_prob": pr.collision_prob, "arrival_prob": pr.arrival_prob,
                     "timeout_prob": pr.timeout_prob, "expected_steps": pr.expected_steps, "states": pr.states,
                     "horizon": pr.horizon, "beta": getattr(pol, "beta", None)})
    if json_out:
        print_json({"model": str(model), "velocity": m.velocity, "n": cfg.n, "predictions": rows})
        return
    console.print(table(f"exact expected scores against {model.name}",
                        ["agent", "agent", "human", "welfare", "P(collision)", "P(timeout)", "steps"],
                        [[r["agent"], r["agent_score"], r["human_score"], r["welfare"],
                          f"{r['collision_prob']:.3f}", f"{r['timeout_prob']:.3f}", r["expected_steps"]]
                         for r in rows]))


def _strategy(spec: str, cfg, side: int):
    pol = _make_agent_or_fail(spec.strip(), cfg)
    try:
        pol.reset(cfg, side, 1, np.random.default_rng(0))
    except ValueError as e:
        fail(f"{spec!r} cannot play the {'agent' if side == 0 else 'human'} side: {e}")
    return pol


def _report(e) -> dict:
    from dataclasses import asdict

    return {"agent_strategy": e.agent_strategy, "human_strategy": e.human_strategy, "rules": e.semantics,
            "horizon": e.horizon,
            "states": e.n_states, "nash": e.is_nash, "subgame_perfect": e.is_equilibrium,
            "agent": asdict(e.agent), "human": asdict(e.human)}


def _dev_table(title, devs):
    return table(title, ["side", "state", "on path", "plays", "value", "better", "value", "gain"],
                 [[d.side, d.state, "yes" if d.on_path else "no", d.strategy_action, f"{d.strategy_value:.4g}",
                   d.better_action, f"{d.deviation_value:.4g}", f"{d.gain:.4g}"] for d in devs])


@app.command()
def equilibrium(
    agent: Optional[str] = typer.Option(None, "--agent", help="agent SPEC playing the agent side"),
    humans: Optional[str] = typer.Option(None, "--humans", help="agent SPEC playing the human side "
                                         "(also theorem-A, theorem-B, theorem-B-yield)"),
    horizon: Optional[int] = typer.Option(None, "--horizon", help="steps of the game (default 200: the "
                                          "uncapped game; the simulator's cap is 50)"),
    deviations: int = typer.Option(5, "--deviations", help="deviations to show per side"),
    n: int = typer.Option(6, "--n", help="grid columns"),
    rules: str = typer.Option("web", "--rules", help="web: the study's web game (parked agent, credit); "
                              "paper: the paper's game (a finished player leaves the board)"),
    trajectories: Optional[Path] = typer.Option(None, "--trajectories",
                                                help="also classify the human trajectories of this export / "
                                                     "dataset as careful (B), aggressive (A) or neither"),
    json_out: bool = typer.Option(False, "--json", help="machine-readable JSON"),
    human: Optional[str] = hidden(None, "--human"),
):
    """Exploitability of the Theorem's pairs (and --agent vs --humans), with deviations.

    Exploitability = best-response value minus the strategy's value, per side, for the Theorem's pair,
    the study's rules for it, and --agent vs --humans; states and moves in the study's notation.
    """

    try:
        cfg = GridConfig(n=n)
    except GameConfigError as e:
        fail(str(e))
    if rules not in ("web", "paper"):
        fail(f"--rules {rules!r}: expected web or paper")
    human = one("--humans", humans, human=human)
    if (agent is None) != (human is None):
        fail("give both --agent and --humans (or neither for the Theorem's pairs only)")
    pairs = [("theorem-A", "theorem-B"), ("theorem-B", "theorem-A"), ("aggressive", "careful"),
             ("careful", "aggressive")]
    if agent is not None:
        pairs.append((agent, human))
    results = []
    for a, h in pairs:
        e = exploitability(cfg, _strategy(a, cfg, AGENT), _strategy(h, cfg, HUMAN), horizon=horizon,
                           agent_name=a, human_name=h, max_deviations=max(deviations, 0), semantics=rules)
        results.append(e)
    traj = None
    if trajectories is not None:

        traj = classify_trajectories(read_games_or_fail(trajectories))
    if json_out:
        out = {"n": n, "rules": rules, "pairs": [_report(e) for e in results]}
        if traj is not None:
            from dataclasses import asdict
            out["trajectories"] = {"data": str(trajectories), "games": traj.n_games, "excluded": traj.excluded,
                                   "rates": [asdict(r) for r in traj.rates], "labels": traj.labels}
        print_json(out)
        return
    rows = []
    for e in results:
        for s in (e.agent, e.human):
            first = s is e.agent
            rows.append([e.agent_strategy if first else "", e.human_strategy if first else "", s.side,
                         *(f"{v:.4g}" for v in (s.value, s.best_response, s.exploitability, s.max_subgame_gain)),
                         s.n_deviations,
                         ("yes" if e.is_nash else "no") if first else "",
                         ("yes" if e.is_equilibrium else "no") if first else ""])
    console.print(table(f"exploitability = best response - value, per side ({rules} rules, horizon "
                        f"{results[0].horizon}, exact)",
                        ["agent", "human", "side", "value", "BR", "expl.", "subgame", "devs", "NE", "SPE"], rows))
    console.print("subgame: largest best-response gain in any reachable subgame; devs: states with a "
                  "profitable one-shot deviation; NE: no gain from the start; SPE: no deviation anywhere")
    k = max(deviations, 0)
    for e in results:
        devs = [d for s in (e.agent, e.human) for d in s.deviations[:k]]
        if devs:
            console.print(_dev_table(f"profitable one-shot deviations: {e.agent_strategy} vs {e.human_strategy}",
                                     devs))
        path = [d for s in (e.agent, e.human) for d in s.subgame_gains if d.on_path][:2 * k]
        if path and not any(d.on_path for d in devs):
            console.print(_dev_table(f"best response gains on the path (first move of the best response): "
                                     f"{e.agent_strategy} vs {e.human_strategy}", path))
    if any(s.deviations or s.subgame_gains for e in results for s in (e.agent, e.human)):
        console.print(NOTATION)
    if traj is not None:
        console.print(table(f"human trajectories of {trajectories} vs the Theorem's strategies "
                            f"({traj.n_games} games, 95% Wilson CIs)", ["label", "games", "%", "95% CI"],
                            [[r.label, r.count, f"{100 * r.rate:.1f}", f"{100 * r.low:.1f} - {100 * r.high:.1f}"]
                             for r in traj.rates]))
