"""The abstraction's fidelity: the grid game's predicted outcomes beside the continuous scene's.

:func:`fidelity` compares, per agent x driver pair, the grid's predicted outcome distribution (the grid
game simulated with :func:`narrow_road.grid.rules.advance`, vectorised over episodes, against the driver's
grid counterpart, :func:`grid_outcomes`) with the continuous one over many seeds
(:func:`continuous_outcomes`).  ``narrow-road fidelity`` prints it; re-measure after changing the
abstraction (:mod:`.abstraction`), the pilot (:mod:`.pilot`) or the controller (:mod:`.controller`).

Fidelity, before and after (``fidelity(..., scenario=...)``, seeds 0..99: 100 continuous episodes per
pair; the grid rows, 2000 grid games against the driver's grid proxy, predict **0 collisions and the
human first in every pair**).  Continuous collision % / deadlock % (no one passed); *old* =
``view="cells", envelope=False`` (the previous lifting - it reproduces the previous measurements
exactly), *level* / *gap* = that view alone, *env* = the envelope alone, *new* = level view +
envelope (the default)::

                        passing-place                    |            shoulder
    agent    driver   old   level  gap    env    new     |  old   level  gap    env    new
    careful  pusher   0/0   0/0    0/0    0/0    0/0     |  0/0   0/0    0/0    0/0    0/0
    careful  yielder 41/18  0/59   4/84   0/0    0/0     |  2/0   2/0    2/0    0/3    0/3
    careful  tom     15/0   1/14  12/40   0/0    0/0     |  2/0   2/0    2/0    0/2    0/2
    sarl     pusher  72/0   4/0    4/0    0/0    0/0     | 100/0  0/0    0/0    0/0    0/0
    sarl     yielder  9/0   0/0    0/0    0/0    0/0     | 77/0   0/0    0/0    0/0    0/0
    sarl     tom      1/0   0/0    0/0    0/0    0/0     | 100/0  0/0    0/0    0/0    0/0
    vel-vi: as sarl, except gap alone on the shoulder (yielder 4/0, tom 5/0).
    passing-places (3 bays), old -> new: careful vs yielder 44/38 -> 0/0, vs tom 35/0 -> 0/0,
    sarl / vel-vi vs yielder 17/0 -> 0/0, vs tom 1/0 -> 0/0; the rest 0/0 in both.

With the new lifting no pair collides in 100 episodes (27 pairs, three presets); the deadlocks left
are careful vs yielder / tom on the shoulder (3 / 2 %, all five alike): the driver already stands in
the shoulder 12 m ahead, careful's table still says "pull over" at d = 1 (as on the grid, into the
next pull-over cell), the controller refuses a pull-in that close to a standing car (it keeps
``margin + exit_margin`` = 10 m so that either can pull out again - the old lifting, without that
rule, pulled in nose to nose on the same seeds and both pulled out into each other: its 2 %
collisions here), the ego stands on the
road and the driver waits for it to pass.
Agent scores come close to the grid's (sarl vs pusher on passing-place: grid 22.0, new 22.3, old
-67.9).  Who passes first still differs on the shoulder (the ego first in 14 % vs sarl, 51 % careful
vs yielder; never on the grid): the scripted yielder pulls over earlier than its grid proxy.

The envelope alone already removes every collision and deadlock above except the shoulder's; the
level view is what makes the *policy's* decisions fit the road: alone it takes sarl vs pusher from
72 / 100 % collisions to 4 / 0 %, and with the envelope it cuts the returns the envelope has to
hold for sarl by 40 - 75 % (env steps of 0.5 s per episode: 1.5 - 1.9 with the level view, 2.4 - 3.2 on
passing-place and 5.1 - 5.9 on the shoulder with segment cells); speed capped < 1 step per episode.

Why (the diagnosis behind each piece):

* A grid move is simultaneous and crosses a whole column (30 m) in one step; a car needs 3 s for it.
  SARL's and vel-vi's solved policies return from the pull-over cell when the oncoming car is
  *directly above* (d = 0): on the grid the other has moved on within the same step; with segment
  cells the other is anywhere in those 30 m, still approaching, and the ego pulls out in front of it.
  The level view says d = 0 only when the cars are level, so "return at d = 0" starts as the other
  passes; the envelope holds it until it has.  (sarl and vel-vi act alike: their greedy actions
  against these drivers coincide.)
* Two cars can share a column here, which the grid scores as a collision, so no grid policy was made
  for it: careful's table, on the road at d = 0, advances - into a standing car.  The level view
  shows such a car as d = 1 (coming), and the envelope brakes.
* careful leaves the bay at d = 2 expecting the other to come on in the same step; the scripted
  yielder waits, stopped on the road, and the two meet nose to nose (old: 41 % collisions, 18 %
  deadlocks; level view alone: 59 % deadlocks).  The envelope holds the return while a car on the
  road ahead is within ``clear_min`` (60 m, two columns) or its stopping reach; the yielder then
  drives past the pulled-over ego, and both pass.
* ``view="gap"`` (d by the bumper gap everywhere) fixes the returns as well, but moves the other's
  column elsewhere too: careful, whose table yields by d at its own column, decides to pull over
  too late for the bay on passing-places (with the envelope: 36 % deadlocks vs yielder, 50 seeds).
* The lookahead was measured and left off: moving the other car ``h`` seconds on double-counts the
  grid step already in d (a car one column away reaches me within one grid step), so policies that
  yield by distance yield a column early, on the road before the bay: careful vs pusher on
  passing-place deadlocked in 50 / 50 at h = 1.5 s and 3 s (segment view, envelope on; 0 at h = 0),
  and with the envelope off every h > 0 tried (0.75, 1, 1.5, 2, 3 s; segment and gap views) had more
  collisions over careful / sarl x the three drivers x two presets than h = 0 (gap view: 14 of 600
  at h = 0, 309 at 1 s, 484 at 2 s).  ``stop_cell`` (own cell at the stopping point; segment view)
  took careful vs tom to 0 % collisions without the envelope but not sarl (vs pusher still 100 %),
  so it is off too.
* Scores: the grid credits the agent its remaining path once the human arrives, here it drives it
  (and pays time per metre, not per whole column): careful vs pusher 21.0 on the grid, 23.0 here.

Under the new lifting the grid predicts the continuous outcome of these agents and drivers (no
collision, the human first on the passing places) but not every detail (who goes first on the
shoulder, a few deadlocks); what guarantees a safe return is the envelope, not the grid policy.
"""
from __future__ import annotations

import numpy as np

from narrow_road.grid.rules import AGENT, ARRIVED, COLLISION, HUMAN, GridConfig, advance, initial_state
from narrow_road.policy import Policy, observe
from narrow_road.scenario.drivers import make_driver
from narrow_road.scenario.batched.drive import drive_batched
from narrow_road.scenario.evaluate import make_env, resolve_agent, run_episode
from narrow_road.scenario.road import preset


def grid_outcomes(grid: GridConfig, agent: Policy, human: Policy, episodes: int,
                  rng: np.random.Generator) -> dict:
    """Outcome distribution of the grid game (vectorised over ``episodes``)."""
    s = initial_state(grid, episodes)
    agent.reset(grid, AGENT, episodes, rng)
    human.reset(grid, HUMAN, episodes, rng)
    first = np.full(episodes, "", dtype=object)
    for _ in range(grid.max_steps):
        if s.done.all():
            break
        a = np.asarray(agent.act(observe(grid, s, AGENT), rng))
        h = np.asarray(human.act(observe(grid, s, HUMAN), rng))
        was_home = s.agent_home.copy()
        run = ~s.done
        s = advance(grid, s, a, h, illegal="stay")
        new_home = s.agent_home & ~was_home & run
        first[(first == "") & new_home] = "agent"
        h_arr = run & (s.outcome == ARRIVED) & (first == "")
        first[h_arr] = "human"
    col = s.outcome == COLLISION
    return {
        "collision": float(col.mean()),
        "agent_first": float((first == "agent").mean()),
        "human_first": float((first == "human").mean()),
        "no_pass": float(((first == "") & ~col).mean()),
        "agent_score": float(s.agent_score.mean()),
        "human_score": float(s.human_score.mean()),
    }


def continuous_outcomes(agent_spec: str, driver_spec: str, preset_name: str, episodes: int,
                        seed: int, driver_params: dict | None = None, scenario: dict | None = None,
                        engine: str = "batched") -> dict:
    """The same statistics from continuous episodes (seeds ``seed .. seed + episodes - 1``), run on the
    batched scene (``engine="batched"``, default) or one highway-env episode after another (``"single"``):
    the same rows either way."""
    seeds = [seed + i for i in range(episodes)]
    if engine == "batched":
        rows = drive_batched(agent_spec, driver_spec, preset_name, seeds, driver_params=driver_params,
                             scenario=scenario, details=False)
    else:
        env = make_env(preset_name, driver_spec, driver_params, scenario)
        rows = [run_episode(env, agent_spec, s) for s in seeds]
        env.close()
    first = np.array([r["first"] for r in rows], dtype=object)
    col = np.array([r["outcome"] == "collision" for r in rows])
    return {
        "collision": float(col.mean()),
        "agent_first": float((first == "agent").mean()),
        "human_first": float((first == "human").mean()),
        "no_pass": float(((first == "") & ~col).mean()),
        "agent_score": float(np.mean([r["agent_score"] for r in rows])),
        "human_score": float(np.mean([r["human_score"] for r in rows])),
        # how often the ego's safety envelope stepped in (env steps per episode)
        "deferred_steps": float(np.mean([r["deferred_steps"] for r in rows])),
        "braking_steps": float(np.mean([r["braking_steps"] for r in rows])),
    }


FIDELITY_COLUMNS = ("agent", "driver", "source", "collision", "agent_first", "human_first", "no_pass",
                    "agent_score", "human_score", "deferred_steps", "braking_steps")


def fidelity(agents: list[str], drivers: list[str], preset_name: str = "passing-place",
             episodes: int = 50, seed: int = 0, grid_episodes: int = 2000,
             scenario: dict | None = None, engine: str = "batched") -> list[dict]:
    """Rows of the fidelity table: for each agent x driver, a 'grid' row (predicted) and a
    'continuous' row (observed).  A scripted continuous driver is represented on the grid by its
    :meth:`~narrow_road.scenario.drivers.Driver.grid_proxy`; a ``grid:SPEC`` driver by its own policy.
    ``scenario``: ScenarioConfig overrides of the continuous runs, e.g. ``{"lookahead": 0, "envelope":
    False}`` for the old lifting.  ``no_pass`` is the deadlock rate (neither car passed, no collision);
    ``deferred_steps`` / ``braking_steps`` (continuous rows; None on the grid) are the env steps per
    episode in which the ego's safety envelope held a return / capped its speed.

    The scores differ by construction in one rule: the grid credits the agent its remaining path when
    the human arrives first, the continuous scene lets it drive the rest (see NarrowRoadEnv)."""
    cfg = preset(preset_name, **dict(scenario or {}))
    grid = cfg.grid_config()
    rows = []
    for a_spec in agents:
        for d_spec in drivers:
            rng = np.random.default_rng([seed, 7])
            agent = resolve_agent(a_spec, grid)
            proxy = make_driver(d_spec, grid=grid).grid_proxy(grid)
            g = grid_outcomes(grid, agent, proxy, grid_episodes, rng)
            c = continuous_outcomes(a_spec, d_spec, preset_name, episodes, seed, scenario=scenario, engine=engine)
            rows.append({"agent": a_spec, "driver": d_spec, "source": "grid", **g,
                         "deferred_steps": None, "braking_steps": None})
            rows.append({"agent": a_spec, "driver": d_spec, "source": "continuous", **c})
    return rows


__all__ = ["grid_outcomes", "continuous_outcomes", "fidelity", "FIDELITY_COLUMNS"]
