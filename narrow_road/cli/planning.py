"""CLI commands on planning: ``beta`` (beta from the scores of games) and ``solve`` (the agent's MDP
against a human model -> a policy file in the study's table format)."""
from __future__ import annotations

from pathlib import Path

import typer

from narrow_road.agents.table import TableError, table_from_policy, write_policy_file
from narrow_road.cli.app import app
from narrow_road.cli.common import FORCE_HELP, console, fail, guard_out, print_json, table
from narrow_road.cli.models import _kv, load_model_or_fail, read_games_or_fail
from narrow_road.cli.vocab import NOTATION, check_out
from narrow_road.planning import (BetaError, BuildError, MDPError, METHODS, REWARDS, SEED_SOLVE, SolvedPolicy,
                                  build_agent_mdp, solve as solve_mdp)
from narrow_road.planning.beta import beta_report
from narrow_road.planning.beta import BetaError, beta_report
from narrow_road.agents.table import TableError, write_policy_file
from narrow_road.planning import (METHODS, REWARDS, SEED_SOLVE, BetaError, BuildError, MDPError,
    SolvedPolicy, build_agent_mdp, solve as solve_mdp)


@app.command()
def beta(
    export: Path = typer.Argument(..., help="study export JSON or a .jsonl/.parquet dataset"),
    json_out: bool = typer.Option(False, "--json", help="machine-readable JSON"),
):
    """The paper's beta = (1 - corr(R_agent, R_human)) / 2 from the games' scores.

    Over all scored games, without collisions, and per agent.
    """

    ds = read_games_or_fail(export)
    try:
        rep = beta_report(ds)
    except BetaError as e:
        fail(f"{export}: {e}")
    rows = [{"group": r.group, "games": r.games, "correlation": r.correlation, "beta": r.beta, "note": r.note}
            for r in rep.rows()]
    if json_out:
        print_json({"data": str(export), "rows": rows})
        return
    console.print(table("beta = (1 - corr(R_agent, R_human)) / 2", ["group", "games", "corr", "beta", "note"],
                        [[r["group"], r["games"], "-" if r["correlation"] is None else f"{r['correlation']:.4f}",
                          "-" if r["beta"] is None else f"{r['beta']:.4f}", r["note"]] for r in rows]))


@app.command()
def solve(
    model: Path = typer.Option(..., "--model", help="human MODEL.json written by `fit`"),
    beta_: float = typer.Option(..., "--beta", help="weight of the agent's own outcome, in [0, 1]"),
    out: Path = typer.Option(..., "--out", help="POLICY.json to write (study table format)"),
    gamma: float = typer.Option(None, "--gamma", help="discount (default 0.999 paper, 0.995 seed)"),
    reward: str = typer.Option("paper", "--reward", help="paper | seed"),
    method: str = typer.Option(None, "--method", help="exact | vi | vi-inplace (default exact; seed: the study's in-place VI)"),
    name: str = typer.Option("solved", "--name", help="table name inside the policy file"),
    json_out: bool = typer.Option(False, "--json", help="machine-readable JSON"),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Solve the agent's MDP against a human model; write the greedy policy as a study table.

    The table maps states in the study's notation (``a4 b1,a5 a1``: agent cell, human cell, then their
    previous cells) to the agent's move (left / stay / down / up).
    """
    guard_out(out, [model], force)

    if reward not in REWARDS:
        fail(f"--reward {reward!r}: expected one of {', '.join(REWARDS)}")
    if method is not None and method not in METHODS:
        fail(f"--method {method!r}: expected one of {', '.join(METHODS)}")
    check_out(out, inputs=[model])
    m = load_model_or_fail(model)
    try:
        mdp = build_agent_mdp(m.model_cfg, m, beta=beta_, velocity=m.velocity, reward=reward, gamma=gamma)
        kw = dict(SEED_SOLVE) if reward == "seed" and method in (None, SEED_SOLVE["method"]) else {}
        kw.setdefault("method", method or "exact")
        sol = solve_mdp(mdp, **kw)
    except (BetaError, BuildError, MDPError) as e:
        fail(str(e))
    pol = SolvedPolicy(mdp, sol, name=name)
    tab = table_from_policy(pol, pol.grid)
    meta = {"kind": "policy", "beta": mdp.info["beta"], "gamma": mdp.gamma, "reward": reward,
            "velocity": m.velocity, "start_value": pol.start_value, "n": m.model_cfg.n,
            "bays": list(m.model_cfg.bays) if m.model_cfg.bays is not None else None,
            "method": kw["method"], "model": str(model), "states": mdp.n_states}
    try:
        write_policy_file(out, {name: tab}, meta)
    except (TableError, OSError) as e:
        fail(f"cannot write {out}: {e}")
    res = dict(meta, out=str(out), table=name, keys=len(tab), iterations=sol.iterations,
               seconds=sol.seconds)
    if json_out:
        print_json(res)
        return
    console.print(table(f"solved -> {out}#{name}", ["field", "value"], _kv(res)))
    console.print(f"{out}#{name} maps each state to the agent's move (play it as table:{out}#{name}). " + NOTATION)
