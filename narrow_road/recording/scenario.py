"""Rerun recordings of continuous rollouts of the single-track road scenario.

World frame (that of :mod:`narrow_road.scenario.road`): x along the road [m], y lateral, the bays on
the +y side (drawn below the road: rerun's 2-D y axis points down, like the grid's pull-over row).

Static (``world/``, logged once per file):

* ``world/road/surface`` the road strip and ``world/road/bays`` the bays (Boxes2D, bays labelled);
* ``world/road/markings`` the edge lines (continuous; dashed where a bay opens, as highway-env draws);
* ``world/grid`` the abstraction's cells (Boxes2D labelled ``a1..`` / ``b..`` where a bay is).

Per episode ``k`` (``episode/<k>/``), at every env step on the ``step`` sequence timeline and the
``sim_time`` duration timeline (seconds of simulated time):

* ``scene/vehicles/<name>``   oriented box outline (LineStrips2D) labelled with name and speed;
* ``scene/headings/<name>``   heading arrow (Arrows2D, 1 s of travel at the current speed, >= 2 m);
  (a car taken off the road at its destination gets one ``Clear`` row and is not drawn again);
* ``scene/cells/<name>``      the grid cell the abstraction puts each car in (Boxes2D overlay);
* ``series/speed/<name>`` (while on the road), ``series/gap/gap`` and ``series/ttc/ttc`` (while both
  are on the road; an infinite time to collision is logged as NaN, a gap in the plot),
  ``series/scores/<name>`` (every step);
* ``decision/values``         the ego's value of each manoeuvre (order advance, stay, pull over,
  return) at its decision epochs, when its policy has values (SARL and the other solved agents);
* ``log/decisions``           one TextLog per decision epoch of the ego (and whenever its manoeuvre
  was unavailable): manoeuvre, what was executed, the values, logged at the step it was taken in;
* ``log/driver``              the oncoming driver's manoeuvre whenever it changes;
* ``log/outcome``             one TextLog at the last step;
* ``frame``                   the rendered rgb frame (JPEG-compressed rr.Image), only with ``frames=True``.

Episodes are :func:`narrow_road.scenario.evaluate.run_episode` runs with seeds ``seed, seed + 1, ...``
(its ``on_step`` hook does the logging), so a recording shows exactly the episodes ``drive`` scores.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import rerun as rr

from narrow_road.grid.rules import AGENT, HUMAN, cell_name
from narrow_road.recording.blueprint import WORLD, scenario_blueprint
from narrow_road.recording.columns import ColumnBuffer, log_style
from narrow_road.recording.grid import AGENT_BLUE, HUMAN_RED
from narrow_road.scenario import DEFAULT_DRIVER
from narrow_road.recording.stream import open_recording
from narrow_road.scenario.evaluate import resolve_agent, run_episode
from narrow_road.scenario.road import RoadGeometry

ROAD_GREY = (110, 110, 110)
MARKING_WHITE = (235, 235, 235)
BAY_GREEN = (80, 160, 80)
GRID_CELL = (150, 150, 190, 120)
DASH, GAP = 3.0, 3.0  # dashed marking: metres drawn, metres left out
MANOEUVRES = ("advance", "stay", "pull over", "return")  # the env's manoeuvre codes 0..3
LABEL_GAP = 3.5          # m between the road's edge and the speed / bay name labels beside it


def box_corners(x: float, y: float, heading: float, length: float, width: float) -> np.ndarray:
    """(5, 2) closed outline of a car centred at (x, y) with ``heading`` [rad] (0 = +x): front-left,
    front-right, rear-right, rear-left, front-left, in world coordinates."""
    c, s = np.cos(heading), np.sin(heading)
    fwd, left = np.array([c, s]) * length / 2, np.array([-s, c]) * width / 2
    ctr = np.array([x, y], float)
    pts = [ctr + fwd + left, ctr + fwd - left, ctr - fwd - left, ctr - fwd + left]
    return np.array(pts + pts[:1])


def dashes(x0: float, x1: float, y: float, dash: float = DASH, gap: float = GAP) -> list[np.ndarray]:
    """Segments of a dashed line along x from x0 to x1 at height y."""
    out, x = [], x0
    while x < x1 - 1e-9:
        out.append(np.array([[x, y], [min(x + dash, x1), y]]))
        x += dash + gap
    return out


def log_road(stream: rr.RecordingStream, cfg) -> None:
    """The static road of a :class:`~narrow_road.scenario.road.ScenarioConfig`: surface, bays,
    edge markings and the abstraction's grid cells."""

    geom = RoadGeometry(cfg)
    L, hw = float(cfg.road_length), cfg.lane_width / 2
    stream.log(f"{WORLD}/road/surface", rr.Boxes2D(
        mins=[[0.0, -hw]], sizes=[[L, cfg.lane_width]], colors=[ROAD_GREY], labels=["single-track road"],
        show_labels=False, draw_order=1.0), static=True)
    if cfg.bays:
        stream.log(f"{WORLD}/road/bays", rr.Boxes2D(
            mins=[[s, hw] for s, _ in cfg.bays], sizes=[[ln, cfg.bay_width] for _, ln in cfg.bays],
            colors=[BAY_GREEN], labels=[f"bay {k + 1}" for k in range(len(cfg.bays))], show_labels=False,
            draw_order=1.0), static=True)
        # the bays' names beyond their outer edge, clear of the grid cells' labels inside them
        stream.log(f"{WORLD}/road/bay_names", rr.Points2D(
            [[s + ln / 2, hw + cfg.bay_width + LABEL_GAP] for s, ln in cfg.bays], radii=[0.01],
            colors=[BAY_GREEN], labels=[f"bay {k + 1}" for k in range(len(cfg.bays))], show_labels=True,
            draw_order=1.0), static=True)
    # markings: north edge continuous; south edge continuous except where a bay opens (dashed);
    # each bay's outer edge and ends continuous
    strips: list[np.ndarray] = [np.array([[0.0, -hw], [L, -hw]])]
    cuts = sorted({0.0, L, *[s for s, _ in cfg.bays], *[min(L, s + ln) for s, ln in cfg.bays]})
    for x0, x1 in zip(cuts, cuts[1:]):
        if x1 - x0 < 1e-6:
            continue
        if cfg.bay_at((x0 + x1) / 2) >= 0:
            strips += dashes(x0, x1, hw)
        else:
            strips.append(np.array([[x0, hw], [x1, hw]]))
    yb = hw + cfg.bay_width
    for s, ln in cfg.bays:
        strips.append(np.array([[s, hw], [s, yb], [s + ln, yb], [s + ln, hw]]))
    stream.log(f"{WORLD}/road/markings", rr.LineStrips2D(
        strips, colors=[MARKING_WHITE], radii=[0.08], draw_order=2.0), static=True)
    gcfg = cfg.grid_config()
    cells = [c for c in range(gcfg.n_cells) if gcfg.exists[c]]
    polys = [geom.cell_polygon(c) for c in cells]
    stream.log(f"{WORLD}/grid", rr.Boxes2D(
        mins=[p.min(axis=0) for p in polys], sizes=[p.max(axis=0) - p.min(axis=0) for p in polys],
        labels=[cell_name(gcfg, c) for c in cells], colors=[GRID_CELL], radii=[0.04], show_labels=True,
        draw_order=3.0), static=True)


def vehicle_rows(x: float, y: float, heading: float, speed: float, length: float, width: float,
                 name: str) -> tuple[dict, dict]:
    """One car's row fields: its oriented outline labelled with name and speed (LineStrips2D, the label
    kept for hovering; the drawn label is :func:`speed_label_row`'s), and its heading arrow (Arrows2D, 1 s
    of travel at the current speed, at least 2 m)."""
    reach = max(abs(speed) * 1.0, 2.0)
    return ({"strips": box_corners(x, y, heading, length, width), "labels": f"{name} {speed:.1f} m/s"},
            {"origins": [x, y], "vectors": [np.cos(heading) * reach, np.sin(heading) * reach]})


def speed_label_row(x: float, speed: float, name: str, lane_width: float) -> dict:
    """The car's name and speed, drawn beside the road (below its south edge; the human's label a row
    further out), so it never sits on the grid cells' or the bays' labels."""
    row = 0 if name == "agent" else 1
    return {"positions": [x, -lane_width / 2 - LABEL_GAP * (1 + row)], "labels": f"{name} {speed:.1f} m/s"}


def _finite(v: float) -> float:
    return float(v) if np.isfinite(v) else float("nan")


def _values_text(values) -> str:
    if values is None:
        return ""
    return "; values " + " ".join(f"{MANOEUVRES[i]}={v:.2f}" for i, v in enumerate(values) if np.isfinite(v))


class ScenarioLogger:
    """Logs one continuous episode into ``episode/<k>/``; its :meth:`on_step` is the
    ``on_step(env, obs, reward, info)`` hook of :func:`narrow_road.scenario.evaluate.run_episode`.

    Step ``t`` (sequence timeline ``step``) is the state after ``t`` env steps, ``sim_time`` its
    simulated time.  The ego's decision taken in state ``t`` is logged at step ``t`` (once the env
    has said what it executed), on decision epochs and whenever the manoeuvre was unavailable.
    Rows are buffered (:class:`~narrow_road.recording.columns.ColumnBuffer`) and sent when the
    episode ends or :meth:`flush` is called (the recorder does so in a ``finally`` clause).
    """

    def __init__(self, stream: rr.RecordingStream, episode: int, frames: bool = False):
        self.rec, self.ep, self.frames = stream, f"episode/{int(episode)}", frames
        self.buf = ColumnBuffer(stream)
        self.t = -1
        self.gone: set[str] = set()
        self.last_driver = None
        self.result = None

    def flush(self) -> None:
        self.buf.flush()

    def _at(self, t: int, sim_time: float) -> dict:
        return {"step": int(t), "sim_time": float(sim_time)}

    def _styles(self) -> None:
        rec, ep = self.rec, self.ep
        for name, colour in (("agent", AGENT_BLUE), ("human", HUMAN_RED)):
            log_style(rec, f"{ep}/scene/vehicles/{name}", rr.LineStrips2D, colors=[colour], radii=[0.15],
                      show_labels=False, draw_order=10.0)
            log_style(rec, f"{ep}/scene/labels/{name}", rr.Points2D, colors=[colour], radii=[0.01],
                      show_labels=True, draw_order=12.0)
            log_style(rec, f"{ep}/scene/headings/{name}", rr.Arrows2D, colors=[colour], radii=[0.12],
                      draw_order=11.0)
            log_style(rec, f"{ep}/scene/cells/{name}", rr.Boxes2D, colors=[colour + (70,)], radii=[0.25],
                      show_labels=False, draw_order=4.0)
            rec.log(f"{ep}/series/speed/{name}", rr.SeriesLines(colors=[colour], names=[name]), static=True)
            rec.log(f"{ep}/series/scores/{name}", rr.SeriesLines(colors=[colour], names=[name]), static=True)
        rec.log(f"{ep}/series/gap/gap", rr.SeriesLines(names=["gap [m]"]), static=True)
        rec.log(f"{ep}/series/ttc/ttc", rr.SeriesLines(names=["time to collision [s]"]), static=True)

    def on_step(self, env, obs, reward, info) -> None:
        env = env.unwrapped
        if reward is None:  # after reset
            self.t = 0
            self._styles()
        else:
            self._log_decisions(env, info)
            self.t += 1
        self._log_state(env, info)
        if env.done:
            self._log_outcome(env, info)
            self.flush()

    def _log_decisions(self, env, info) -> None:
        """The decisions taken in the previous state (step t), now that the env executed them."""
        buf, ep = self.buf, self.ep
        d = env.decisions.get(AGENT)
        if d is not None and (d["epoch"] or d["unavailable"]):
            at = self._at(self.t, d["time"])
            vals = d.get("values")
            if vals is not None:  # a tensor per row: logged row by row
                vals = np.asarray(vals, dtype=float).reshape(-1)
                self.rec.set_time("step", sequence=at["step"])
                self.rec.set_time("sim_time", duration=at["sim_time"])
                self.rec.log(f"{ep}/decision/values", rr.BarChart(vals, color=AGENT_BLUE,
                                                                  abscissa=np.arange(len(vals), dtype=float)))
            text = f"t={d['time']:.1f}s agent {MANOEUVRES[d['manoeuvre']]}"
            if d.get("executed") is not None and d["executed"] != d["manoeuvre"]:
                text += f" (executed {MANOEUVRES[d['executed']]}" + (": unavailable)" if d["unavailable"] else ")")
            text += _values_text(vals)
            if d.get("source"):
                text += f" [{d['source']}]"
            buf.add(f"{ep}/log/decisions", rr.TextLog, at, text=text, level="WARN" if d["unavailable"] else "INFO")
        h = env.decisions.get(HUMAN)
        if h is not None:
            key = (h["manoeuvre"], h.get("executed"))
            if key != self.last_driver:
                text = f"t={h['time']:.1f}s human {MANOEUVRES[h['manoeuvre']]}"
                if h.get("executed") is not None and h["executed"] != h["manoeuvre"]:
                    text += f" (executed {MANOEUVRES[h['executed']]})"
                buf.add(f"{ep}/log/driver", rr.TextLog, self._at(self.t, h["time"]),
                        text=text + f" [{h.get('source', '')}]", level="DEBUG")
                self.last_driver = key

    def _log_state(self, env, info) -> None:
        rec, buf, ep = self.rec, self.buf, self.ep
        at = self._at(self.t, info["time"])
        on_road = 0
        for car in env.cars:
            if car.arrived:
                if car.name not in self.gone:  # taken off the road: clear its outline and arrow
                    rec.set_time("step", sequence=at["step"])
                    rec.set_time("sim_time", duration=at["sim_time"])
                    rec.log(f"{ep}/scene/vehicles/{car.name}", rr.Clear(recursive=False))
                    rec.log(f"{ep}/scene/headings/{car.name}", rr.Clear(recursive=False))
                    rec.log(f"{ep}/scene/labels/{car.name}", rr.Clear(recursive=False))
                    self.gone.add(car.name)
                continue
            on_road += 1
            x, y = (float(v) for v in car.position)
            box, arrow = vehicle_rows(x, y, float(car.heading), float(car.speed), float(car.LENGTH),
                                      float(car.WIDTH), car.name)
            buf.add(f"{ep}/scene/vehicles/{car.name}", rr.LineStrips2D, at, **box)
            buf.add(f"{ep}/scene/labels/{car.name}", rr.Points2D, at,
                    **speed_label_row(x, float(car.speed), car.name, float(env.scenario.lane_width)))
            buf.add(f"{ep}/scene/headings/{car.name}", rr.Arrows2D, at, **arrow)
            buf.add(f"{ep}/series/speed/{car.name}", rr.Scalars, at, scalars=float(car.speed))
        grid, geom = env.grid, env.geometry
        st = env.abstraction.state()
        for name, cell in (("agent", st.agent), ("human", st.human)):
            poly = geom.cell_polygon(cell)
            lo, hi = poly.min(axis=0), poly.max(axis=0)
            buf.add(f"{ep}/scene/cells/{name}", rr.Boxes2D, at, centers=(lo + hi) / 2, half_sizes=(hi - lo) / 2,
                    labels=f"{name} {cell_name(grid, cell)}")
        if on_road == 2:
            buf.add(f"{ep}/series/gap/gap", rr.Scalars, at, scalars=_finite(info["gap"]))
            buf.add(f"{ep}/series/ttc/ttc", rr.Scalars, at, scalars=_finite(info["ttc"]))
        buf.add(f"{ep}/series/scores/agent", rr.Scalars, at, scalars=float(info["agent_score"]))
        buf.add(f"{ep}/series/scores/human", rr.Scalars, at, scalars=float(info["human_score"]))
        if self.frames:
            frame = env.render()
            if frame is not None:
                rec.set_time("step", sequence=at["step"])
                rec.set_time("sim_time", duration=at["sim_time"])
                rec.log(f"{ep}/frame", rr.Image(np.ascontiguousarray(frame[..., :3])).compress(jpeg_quality=85))

    def _log_outcome(self, env, info) -> None:
        self.result = info["outcome"]
        level = "INFO" if info["outcome"] == "passed" else "WARN"
        first = f", {info['first']} first" if info.get("first") else ""
        self.buf.add(f"{self.ep}/log/outcome", rr.TextLog, self._at(self.t, info["time"]), level=level,
                     text=f"{info['outcome']} at t={info['time']:.1f}s after {self.t} steps{first}: "
                          f"agent {info['agent_score']:.1f}, human {info['human_score']:.1f}")


@dataclass(frozen=True)
class ScenarioEpisodeSummary:
    """How one recorded continuous episode ended."""

    episode: int
    seed: int
    steps: int
    outcome: str
    first: str
    time: float
    agent_score: float
    human_score: float
    min_gap: float | None


def make_scenario_env(preset_name: str = "passing-place", driver: str = DEFAULT_DRIVER,
                      driver_params: dict | None = None, scenario: dict | None = None, frames: bool = False):
    """The scenario env as :func:`narrow_road.scenario.evaluate.make_env` builds it; ``frames``
    turns on headless ``rgb_array`` rendering."""
    from narrow_road.scenario.env import NarrowRoadEnv  # loads highway-env (heavy): only when used

    config = {"preset": preset_name, "driver": driver, "driver_params": driver_params or {},
              "scenario": scenario or {}}
    if frames:
        config["offscreen_rendering"] = True
    return NarrowRoadEnv(config=config, render_mode="rgb_array" if frames else None)


def record_scenario_episodes(stream: rr.RecordingStream, agent, env, episodes: int, seed: int, *,
                             frames: bool = False,
                             progress: Callable[[int], None] | None = None) -> list[ScenarioEpisodeSummary]:
    """Drive and log ``episodes`` continuous episodes (the static road once, then ``episode/0..K-1``).

    ``agent``: an agent SPEC or grid Policy at the ego's wheel; ``env``: a NarrowRoadEnv (its driver
    is the oncoming car).  Episode ``k`` is :func:`~narrow_road.scenario.evaluate.run_episode` with
    seed ``seed + k``: the same episode ``narrow-road drive --seed S`` plays as its ``k``-th.
    ``frames`` logs the rendered frame (the env must render ``rgb_array``).  ``progress(1)`` is called
    after each episode.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    u = env.unwrapped
    if frames and getattr(u, "render_mode", None) != "rgb_array":
        raise ValueError("frames=True needs an env made with render_mode='rgb_array' (make_scenario_env(frames=True))")
    if getattr(u, "road", None) is None:
        u.reset(seed=int(seed))
    log_road(stream, u.scenario)
    out = []
    for k in range(episodes):
        log = ScenarioLogger(stream, k, frames=frames)
        try:
            row = run_episode(u, agent, int(seed) + k, on_step=log.on_step)
        finally:  # a failing episode: send every row buffered so far
            log.flush()
        out.append(ScenarioEpisodeSummary(k, int(seed) + k, log.t, row["outcome"], row["first"], float(row["time"]),
                                          float(row["agent_score"]), float(row["human_score"]), row["min_gap"]))
        if progress is not None:
            progress(1)
    return out


def cli_runner(agent: str, driver: str, preset_name: str, episodes: int, seed: int, frames: bool,
               description: str | None = None):
    """For ``narrow-road record``: check the SPECs now (clear errors before any file is opened) and
    return ``run(out, progress) -> summaries``."""
    env = make_scenario_env(preset_name, driver, frames=frames)
    env.reset(seed=int(seed))  # builds the road and the driver: bad presets / drivers raise here
    policy = resolve_agent(agent, env.grid)

    def run(out, progress):
        try:
            with open_recording(out, app_id="narrow-road-scenario",
                                blueprint=scenario_blueprint(episodes, env.scenario, frames=frames),
                                description=description) as rec:
                return record_scenario_episodes(rec, policy, env, episodes, seed, frames=frames, progress=progress)
        finally:
            env.close()
    return run


__all__ = ["log_road", "vehicle_rows", "box_corners", "dashes", "ScenarioLogger", "ScenarioEpisodeSummary",
           "record_scenario_episodes", "make_scenario_env", "cli_runner", "MANOEUVRES"]
