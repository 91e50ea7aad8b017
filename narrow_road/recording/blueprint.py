"""The default rerun blueprint of a narrow-road recording: the scene large, plots and log beside it.

Both recorders (grid and scenario) use one entity layout, so one blueprint serves both:

* ``world/**``                  static scenery shared by every episode (the board, or road/bays/markings);
* ``episode/<k>/scene/**``      what moves in episode ``k`` (players, vehicles, the grid overlay);
* ``episode/<k>/series/<g>/*``  time series, one plot per group ``g`` (``scores``, ``speed``, ``gap``, ...);
* ``episode/<k>/decision/values``  bar chart of the agent's action values at the current decision;
* ``episode/<k>/log/**``        text logs (``moves``/``decisions``/``driver``, ``outcome``);
* ``episode/<k>/frame``         the rendered frame (scenario, optional);
* ``run/info``, ``run/error``    what the file records, and the exception of a failed run (:mod:`.stream`).

Each episode gets one tab: a large 2-D view of ``world`` + its scene on the left (60 %), and on the
right its time series, the value bars and the text log stacked.  A long road (``wide=True``, the scenario)
gets the scene as a full-width strip on top instead, framed on the road and its bays, with the plots
underneath - in a side panel a 200 m road is a thin line in mostly empty space.  The action-value bar chart
is titled with its bars' actions in order (rerun's bar charts carry no category names).  At most ``max_tabs`` episodes get a
tab (the others are still in the file: add a view for them in the viewer).  The time panel opens on
the ``step`` timeline.
"""
from __future__ import annotations

from typing import Sequence

import rerun.blueprint as rrb

WORLD = "world"
MAX_TABS = 12


def episode_path(episode: int) -> str:
    return f"episode/{int(episode)}"


GRID_ACTIONS = ("advance", "stay", "down", "up")
SCENARIO_ACTIONS = ("advance", "stay", "pull over", "return")


def bars_title(actions: Sequence[str]) -> str:
    return " | ".join(actions)


def _episode_tab(k: int, series: Sequence[str], bars: bool, bounds, name: str | None, frames: bool = False,
                 wide: bool = False, actions: Sequence[str] = GRID_ACTIONS):
    ep = episode_path(k)
    scene = rrb.Spatial2DView(
        name=name or f"episode {k}",
        origin="/",
        contents=[f"/{WORLD}/**", f"/{ep}/scene/**"],
        visual_bounds=(rrb.VisualBounds2D(x_range=bounds[0], y_range=bounds[1])
                       if bounds is not None else None),
    )
    if frames:  # the rendered frame under the scene
        scene = rrb.Vertical(scene, rrb.Spatial2DView(name="rendered frame", origin=f"/{ep}/frame"),
                             row_shares=[3, 2])
    plots: list = [rrb.TimeSeriesView(name=g, origin=f"/{ep}/series/{g}") for g in series]
    rest: list = []
    if bars:
        rest.append(rrb.BarChartView(name=bars_title(actions), origin=f"/{ep}/decision/values"))
    rest.append(rrb.TextLogView(name="decisions", contents=[f"/{ep}/log/**", "/run/**"]))
    if wide:
        return rrb.Vertical(scene, rrb.Horizontal(rrb.Vertical(*plots), rrb.Vertical(*rest), column_shares=[3, 2]),
                            row_shares=[2, 3], name=f"episode {k}")
    return rrb.Horizontal(scene, rrb.Vertical(*plots, *rest), column_shares=[3, 2], name=f"episode {k}")


def default_blueprint(episodes: int | Sequence[int], *, series: Sequence[str] = ("scores",),
                      bars: bool = True, bounds: tuple[tuple[float, float], tuple[float, float]] | None = None,
                      max_tabs: int = MAX_TABS, timeline: str = "step", frames: bool = False, wide: bool = False,
                      actions: Sequence[str] = GRID_ACTIONS) -> rrb.Blueprint:
    """Blueprint with one tab per episode (the first ``max_tabs``).

    ``episodes``: a count or the episode numbers.  ``series``: the time-series groups, one plot
    each.  ``bars``: include the action-value bar chart.  ``bounds``: ((x0, x1), (y0, y1)) the scene
    view opens on (the whole road), None lets the viewer fit it.  ``frames``: add a view of
    ``episode/<k>/frame`` (the rendered image) under the scene.  ``wide``: the scene as a full-width strip
    on top (a long road).  ``actions``: the names of the value bars, in order (the bar chart's title).
    """
    ks = list(range(episodes)) if isinstance(episodes, int) else [int(k) for k in episodes]
    if not ks:
        raise ValueError("default_blueprint needs at least one episode")
    if max_tabs < 1:
        raise ValueError(f"max_tabs must be >= 1, got {max_tabs}")
    tabs = [_episode_tab(k, series, bars, bounds, None, frames, wide, actions) for k in ks[:max_tabs]]
    root = tabs[0] if len(tabs) == 1 else rrb.Tabs(*tabs, active_tab=0)
    return rrb.Blueprint(
        root,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="expanded", timeline=timeline),
        auto_views=False,
    )


def grid_blueprint(episodes: int | Sequence[int], n: int, **kw) -> rrb.Blueprint:
    """The grid recorder's blueprint: the 2 x n board framed with a margin."""
    return default_blueprint(episodes, series=("scores",), bars=True,
                             bounds=((-0.75, n - 0.25), (-0.9, 1.9)), **kw)


def scenario_blueprint(episodes: int | Sequence[int], cfg, bars: bool = True, **kw) -> rrb.Blueprint:
    """The scenario recorder's blueprint for a :class:`~narrow_road.scenario.road.ScenarioConfig`:
    the whole road and its bays in view, speed / gap / time-to-collision / scores plotted."""
    L = float(cfg.road_length)
    # the road, its bays and the labels beside them (two 3.5 m rows of speeds off the south edge, the bays'
    # names beyond their outer edge; rerun draws y downwards, so the speeds show above the road)
    y0, y1 = -cfg.lane_width / 2 - 9.0, cfg.lane_width / 2 + cfg.bay_width + 5.5
    m = 0.02 * L
    return default_blueprint(episodes, series=("speed", "gap", "ttc", "scores"), bars=bars,
                             bounds=((-m, L + m), (y0, y1)), wide=True, actions=SCENARIO_ACTIONS, **kw)


__all__ = ["bars_title", "GRID_ACTIONS", "SCENARIO_ACTIONS", "default_blueprint", "grid_blueprint", "scenario_blueprint", "episode_path", "WORLD", "MAX_TABS"]
