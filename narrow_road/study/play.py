"""The continuous road at the keyboard: a person drives the oncoming car of NarrowRoad-v0.

The ego is driven by an agent SPEC through the grid pilot and the controller
(:func:`narrow_road.scenario.evaluate.run_episode`, exactly as ``narrow-road drive`` runs it); the
oncoming (red, "human") car is a :class:`KeyboardDriver`, whose manoeuvre is the last key pressed:
Right = drive on, Down = pull over into a bay, Up = return to the road, Space = stop and stay.  The
window is highway-env's pygame viewer (``render_mode="human"``); its events are routed to the driver.
Closing the window or Esc ends the session (the episode under way is kept, marked ``aborted``).

Each episode is written as a rerun recording (``OUT/play-K.rrd``) and, all together, as a dataset of
continuous trajectories with the abstraction's grid log (``OUT/play.jsonl``; the same record as
``narrow-road drive --out`` writes, so ``fit``, ``beta``, ``replay`` ... read it).

No display (no ``$DISPLAY`` / ``$WAYLAND_DISPLAY`` and no ``SDL_VIDEODRIVER``) is a :class:`PlayError`
with what to do, not a crash.  Tests set ``SDL_VIDEODRIVER=offscreen`` and post key events
(:func:`post_keys` or ``key_script``).
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from narrow_road.data.io import write_dataset
from narrow_road.data.records import Dataset
from narrow_road.grid.rules import ADVANCE, DOWN, STAY, UP
from narrow_road.registry import SpecError
from narrow_road.rl.pettingzoo_scenario import ExternalDriver
from narrow_road.scenario.env import NarrowRoadEnv
from narrow_road.scenario.evaluate import episode_record, resolve_agent, run_episode
from narrow_road.scenario.road import ScenarioConfigError


class PlayError(RuntimeError):
    """The game cannot start (no display, bad preset or agent); the message says what to do."""


class PlayAborted(Exception):
    """The player closed the window or pressed Esc."""


def check_display() -> None:
    """Raise PlayError on a machine with no display for the window."""
    drv = os.environ.get("SDL_VIDEODRIVER", "")
    if drv:
        return
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise PlayError("no display for the game window ($DISPLAY is not set): run `narrow-road play` on a "
                        "desktop session (or over `ssh -X`); headless machines can run `narrow-road drive` instead")


class KeyboardDriver(ExternalDriver):
    """The oncoming car's manoeuvre from the keyboard: the last key pressed holds until the next."""

    name = "keyboard"

    def __init__(self, key_script=None):
        super().__init__()
        self.key_script = key_script       # optional callable(step) -> list of pygame key codes to post
        self.step_no = 0
        self.keys_seen = 0
        self.aborted = False

    def reset(self, env, side, rng) -> None:
        super().reset(env, side, rng)
        self.step_no = 0

    def feed(self, events) -> None:
        import pygame  # pygame is heavy to import: loaded only when used

        for e in events:
            if e.type == pygame.QUIT:
                self.aborted = True
            elif e.type == pygame.KEYDOWN:
                self.keys_seen += 1
                k = e.key
                if k == pygame.K_ESCAPE:
                    self.aborted = True
                elif k == pygame.K_RIGHT:
                    self.action = ADVANCE
                elif k == pygame.K_DOWN:
                    self.action = DOWN
                elif k == pygame.K_UP:
                    self.action = UP
                elif k in (pygame.K_SPACE, pygame.K_s, pygame.K_LEFT):
                    self.action = STAY

    def decide(self, env, rng) -> int:
        import pygame  # pygame is heavy to import: loaded only when used

        if self.key_script is not None:
            post_keys(self.key_script(self.step_no))
        self.step_no += 1
        if pygame.display.get_init():
            self.feed(pygame.event.get())
        if self.aborted:
            raise PlayAborted()
        return int(self.action)

    def describe(self) -> dict:
        return {"driver": self.name}


def post_keys(keys) -> None:
    """Post KEYDOWN events (pygame key codes) as if typed."""
    import pygame  # pygame is heavy to import: loaded only when used

    for k in keys or ():
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=k, mod=0, unicode="", scancode=0))


def _route_events(env, driver: KeyboardDriver) -> None:
    """Send the viewer's pygame events to the driver (highway-env's viewer would swallow them)."""
    import pygame  # pygame is heavy to import: loaded only when used

    v = env.viewer
    if v is not None and not getattr(v, "_narrow_road_routed", False):
        v.handle_events = lambda: driver.feed(pygame.event.get())
        v._narrow_road_routed = True


def play(agent: str = "sarl", preset: str = "passing-place", episodes: int = 1, seed: int = 0,
         out: Path | str = "play", *, speed: float = 1.0, key_script=None, progress=None) -> dict:
    """Play ``episodes`` episodes at the keyboard; write ``OUT/play-K.rrd`` and ``OUT/play.jsonl``.
    ``speed``: simulated seconds per wall second (0: as fast as possible, for tests)."""
    check_display()
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    import pygame  # pygame is heavy to import: loaded only when used

    from narrow_road.recording.blueprint import scenario_blueprint  # loads rerun (heavy): only when used
    from narrow_road.recording.scenario import ScenarioLogger, log_road  # loads rerun (heavy): only when used
    from narrow_road.recording.stream import open_recording  # loads rerun (heavy): only when used

    out = Path(out)
    driver = KeyboardDriver(key_script)
    try:
        env = NarrowRoadEnv(config={"preset": preset, "driver": driver, "driver_params": {}}, render_mode="human")
        env.reset(seed=int(seed))
        policy = resolve_agent(agent, env.grid)
    except (SpecError, ScenarioConfigError, ValueError) as e:
        raise PlayError(str(e)) from None
    except pygame.error as e:
        raise PlayError(f"cannot open the game window: {e}") from None
    pygame.display.set_caption(f"narrow-road: you drive the red car (right to left: arrows, space) vs {agent}")
    records, summary = [], []
    try:
        for k in range(int(episodes)):
            wall0 = time.perf_counter()
            path = out / f"play-{k}.rrd"
            with open_recording(path, app_id="narrow-road-play", blueprint=scenario_blueprint(1, env.scenario),
                                description=f"narrow-road play --agent {agent} --preset {preset} episode {k}") as rec:
                log_road(rec, env.scenario)
                logger = ScenarioLogger(rec, 0)

                def on_step(e, obs, reward, info):
                    logger.on_step(e, obs, reward, info)
                    _route_events(e, driver)
                    if speed > 0:
                        lag = e.time / speed - (time.perf_counter() - wall0)
                        if lag > 0:
                            time.sleep(lag)
                aborted = False
                try:
                    row = run_episode(env, policy, int(seed) + k, on_step=on_step)
                except PlayAborted:
                    aborted = True
                finally:
                    logger.flush()
            if aborted:
                summary.append({"episode": k, "recording": str(path), "outcome": "aborted"})
                break
            rec_ = episode_record(row, agent, "keyboard")
            rec_.game_id = f"play-{preset}-{int(seed) + k}"
            records.append(rec_)
            summary.append({"episode": k, "seed": int(seed) + k, "recording": str(path), "outcome": row["outcome"],
                            "agent_score": float(row["agent_score"]), "human_score": float(row["human_score"]),
                            "time": float(row["time"]), "grid_moves": rec_.steps})
            if progress:
                progress(summary[-1])
    finally:
        env.close()
    data = out / "play.jsonl"
    if records:
        write_dataset(Dataset(records, source=f"narrow-road play --agent {agent}"), data)
    return {"episodes": summary, "dataset": str(data) if records else None, "keys": driver.keys_seen}
