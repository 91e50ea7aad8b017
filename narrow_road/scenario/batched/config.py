"""A :class:`~narrow_road.scenario.batched.sim.BatchedScene` from a NarrowRoad-v0 config.

The config is the single env's: a :class:`~narrow_road.scenario.env.NarrowRoadEnv` parses and checks it
(so the batched scene has the single env's presets, defaults and errors) and the scene is built from
what it resolved.  Used by the batched ``drive`` / ``fidelity`` rows (:mod:`.drive`) and by the native
vector envs that wrap the scene for RL (:mod:`narrow_road.rl.narrow_vector`, a floor above).
"""
from __future__ import annotations

from narrow_road.scenario.batched.sim import BatchedScene
from narrow_road.scenario.env import NarrowRoadEnv


def scene_from_config(num_envs: int, config: dict | None):
    """(BatchedScene, the reference NarrowRoadEnv that parsed ``config``)."""
    ref = NarrowRoadEnv(config=config)
    c = ref.config
    scene = BatchedScene(num_envs, ref.scenario, c["driver"], c.get("driver_params") or {},
                         ego_cruise=c.get("ego_cruise"), action=ref._action_kind, frames=ref.frames, dt=ref.dt,
                         step_reward=c["step_reward"], arrival_reward=c["arrival_reward"],
                         collision_reward=c["collision_reward"])
    return scene, ref


__all__ = ["scene_from_config"]
