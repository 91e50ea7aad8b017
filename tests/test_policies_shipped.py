"""Every shipped policy loads the way its manifest says and plays an episode of the env it names.

The manifest's ``algorithm_class`` is imported and its ``load`` reads ``model.zip``; ``env_id`` with
``env_kwargs`` is made with ``gymnasium.make`` (ids registered by importing narrow_road).  A model that
loads under another class, or an env id whose spaces differ from the model's, fails here.
"""
from __future__ import annotations

import importlib
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import narrow_road  # noqa: F401 - registers the env ids
from narrow_road.rl.algos import ALGO_CLASSES

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted(p.parent.name for p in (ROOT / "policies").glob("*/manifest.json"))


def _manifest(name: str) -> dict:
    return json.loads((ROOT / "policies" / name / "manifest.json").read_text())


def test_there_are_shipped_policies():
    assert {"ppo-mixed", "ppo-narrowroad", "ppo-human"} <= set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_manifest_names_a_registered_env_and_the_loading_class(name):
    man = _manifest(name)
    assert man["name"] == name
    assert man["env_id"] in gym.registry, f"{name}: env_id {man['env_id']} is not registered"
    assert man["algorithm_class"] == ALGO_CLASSES[man["algorithm"]]
    assert isinstance(man["env_kwargs"], dict)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_policy_loads_as_its_manifest_says_and_plays_an_episode(name, monkeypatch):
    import torch
    torch.set_num_threads(1)
    monkeypatch.chdir(ROOT)                     # env_kwargs paths are relative to the repository root
    man = _manifest(name)
    module, cls_name = man["algorithm_class"].rsplit(".", 1)
    cls = getattr(importlib.import_module(module), cls_name)
    model = cls.load(str(ROOT / "policies" / name / "model.zip"), device="cpu")
    env = gym.make(man["env_id"], **man["env_kwargs"])
    assert model.observation_space == env.observation_space, name
    assert model.action_space == env.action_space, name
    obs, info = env.reset(seed=0)
    masked = man["algorithm_class"].endswith("MaskablePPO")
    ret, done, steps = 0.0, False, 0
    while not done:
        kw = {"action_masks": env.unwrapped.action_masks()} if masked else {}
        a, _ = model.predict(obs, deterministic=True, **kw)
        obs, r, term, trunc, info = env.step(int(np.asarray(a).reshape(-1)[0]))
        ret += r
        done = term or trunc
        steps += 1
        assert steps < 500, f"{name}: no episode end after 500 steps"
    assert info["outcome"] in ("arrived", "collision", "timeout", "passed", "deadlock")
    assert np.isfinite(ret)
    env.close()
