"""A :class:`~narrow_road.scenario.batched.sim.BatchedScene` from a NarrowRoad-v0 config.

The config is the single env's, parsed and checked as the env parses it
(:mod:`narrow_road.scenario.env_config`: the same presets, defaults and errors), and the scene is built
from what it resolved.  ``reference=True`` also builds the reference
:class:`~narrow_road.scenario.env.NarrowRoadEnv` (highway-env) from it, for what only the env has (its
gymnasium spaces: the native vector envs that wrap the scene for RL, :mod:`narrow_road.rl.narrow_vector`, a
floor above); the batched ``drive`` / ``fidelity`` rows (:mod:`.drive`) need no highway-env.
"""
from __future__ import annotations

from narrow_road.scenario.batched.sim import BatchedScene
from narrow_road.scenario.env_config import parse


def scene_from_config(num_envs: int, config: dict | None, *, reference: bool = True):
    """(BatchedScene, the reference NarrowRoadEnv that parsed ``config``); with ``reference=False`` the
    second is the parsed config (:class:`~narrow_road.scenario.env_config.Resolved`: ``config``,
    ``scenario``, ``frames``, ``dt``, ``close()``), and highway-env is not imported."""
    if reference:
        from narrow_road.scenario.env import NarrowRoadEnv   # highway-env (~0.85 s): only for the env's spaces
        ref = NarrowRoadEnv(config=config)
    else:
        ref = parse(config)
    c = ref.config
    scene = BatchedScene(num_envs, ref.scenario, c["driver"], c.get("driver_params") or {},
                         ego_cruise=c.get("ego_cruise"), action=ref._action_kind, frames=ref.frames, dt=ref.dt,
                         step_reward=c["step_reward"], arrival_reward=c["arrival_reward"],
                         collision_reward=c["collision_reward"])
    return scene, ref


__all__ = ["scene_from_config"]
