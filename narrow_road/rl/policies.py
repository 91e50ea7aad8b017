"""Trained stable-baselines3 models as batched :class:`narrow_road.policy.Policy` objects.

A trained artefact is a folder ``policies/NAME/`` with ``model.zip`` (SB3's own format) and
``manifest.json`` (algorithm, env id and config, population, seed, steps, evaluation scores, package
versions; see :mod:`narrow_road.rl.train`).  :func:`load_sb3_policy` accepts the folder, its
``model.zip``, or a bare NAME of a shipped policy (see :func:`narrow_road.policy_folders.resolve_policy_dir`:
finding and verifying a folder is file work a floor below RL).  Loading never unpickles anything from the
archive and checks it against the SHA-256 in its manifest (:mod:`narrow_road.rl.safe_load`).
SPEC forms: ``sb3:policies/NAME`` or ``sb3:NAME`` (agent side, or the human side for models trained
as the human), ``#greedy`` / ``#stochastic`` to choose how it plays (default: the manifest's ``play``,
``greedy`` unless trained otherwise - the human-like ``ppo-human`` samples its moves).  Models trained on
``NarrowRoad-v0`` (:mod:`narrow_road.rl.narrow_env`) see the abstraction's grid cells, so they are grid
policies of the road's grid and drive through the scenario's ``GridPilot`` like SARL
(``narrow-road drive --agent sb3:ppo-narrowroad``).  torch and SB3 are imported only when a model is loaded.
"""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from narrow_road.grid.rules import AGENT, HUMAN, STAY, GridConfig
from narrow_road.grid.states import state_index
from narrow_road.policy import Observation, Policy, sample_legal
from narrow_road.policy_folders import PolicyLoadError, UnsafeFileError, resolve_policy_dir, verify_folder
from narrow_road.rl.algos import algo_class, set_torch_threads
from narrow_road.rl.safe_load import load_model



def observation_batch(obs: Observation, obs_type: str = "cells") -> np.ndarray:
    """The GridRoadEnv / HumanSideEnv observation of a batch, side-relative (me, other, prevs + 1)."""
    if obs_type == "index":
        if obs.side == AGENT:
            return state_index(obs.cfg, obs.me, obs.other, obs.me_prev, obs.other_prev, velocity=True)
        raise ValueError("obs_type 'index' is defined for the agent side only")
    return np.stack([obs.me, obs.other, obs.me_prev + 1, obs.other_prev + 1], axis=1).astype(np.int64)


class SB3Policy(Policy):
    """A trained SB3 model acting through the Policy interface, batched over games.

    ``deterministic=True`` (default) plays the model's greedy action; ``False`` samples from the
    model's action distribution (PPO / MaskablePPO) with the ``rng`` passed to :meth:`act`.  The legal
    mask is always applied: MaskablePPO gets it as ``action_masks``; other models' illegal picks become
    stay, exactly as the training env executed them.
    """

    batch_independent = True

    def __init__(self, model, algo: str, side: int = AGENT, obs_type: str = "cells", name: str = "sb3",
                 cfg: GridConfig | None = None, deterministic: bool = True, manifest: dict | None = None):
        self.model, self.algo, self.play_side, self.obs_type = model, algo, side, obs_type
        self.name, self.spec = name, name
        self.trained_cfg, self.deterministic = cfg, deterministic
        self.manifest = manifest or {}

    def __deepcopy__(self, memo):
        """A copy that shares the SB3 model (playing never changes it; a model fresh from training holds
        its training env, optimiser and buffers, which need not - and cannot all - be copied: the batched
        road's policy runner copies a policy to probe it, and ``train`` evaluates its model that way)."""
        new = copy.copy(self)
        memo[id(self)] = new
        new.__dict__.update({k: copy.deepcopy(v, memo) for k, v in self.__dict__.items() if k != "model"})
        return new

    def reset(self, cfg, side, batch, rng):
        if side != self.play_side:
            raise ValueError(f"{self.name} was trained as the {('agent', 'human')[self.play_side]}, "
                             f"not the {('agent', 'human')[side]}")
        if self.trained_cfg is not None and (cfg.n, cfg.bays) != (self.trained_cfg.n, self.trained_cfg.bays):
            raise ValueError(f"{self.name} was trained on n={self.trained_cfg.n}, bays={self.trained_cfg.bays}; "
                             f"cannot play n={cfg.n}, bays={cfg.bays}")
        super().reset(cfg, side, batch, rng)

    def _torch_obs(self, obs: Observation):
        x = observation_batch(obs, self.obs_type)
        t, _ = self.model.policy.obs_to_tensor(x)
        return t

    def _probs(self, obs: Observation) -> np.ndarray | None:
        if self.algo == "dqn":
            return None
        import torch  # torch is heavy to import: loaded only when used
        set_torch_threads(1)
        with torch.no_grad():
            t = self._torch_obs(obs)
            if self.algo == "maskable-ppo":
                dist = self.model.policy.get_distribution(t, action_masks=obs.legal)
            else:
                dist = self.model.policy.get_distribution(t)
            return dist.distribution.probs.cpu().numpy().astype(float)

    def action_probs(self, obs: Observation) -> np.ndarray | None:
        if self.deterministic:
            return None
        p = self._probs(obs)
        if p is None:
            return None
        p = np.where(obs.legal, p, 0.0)
        s = p.sum(axis=1, keepdims=True)
        return np.where(s > 0, p / np.where(s > 0, s, 1), obs.legal / obs.legal.sum(axis=1, keepdims=True))

    def action_values(self, obs: Observation) -> np.ndarray | None:
        if self.algo != "dqn":
            return None
        import torch  # torch is heavy to import: loaded only when used
        set_torch_threads(1)
        with torch.no_grad():
            return self.model.q_net(self._torch_obs(obs)).cpu().numpy().astype(float)

    def act(self, obs: Observation, rng: np.random.Generator) -> np.ndarray:
        set_torch_threads(1)
        legal = obs.legal
        if not self.deterministic and self.algo != "dqn":
            return sample_legal(legal, self.action_probs(obs), rng)
        x = observation_batch(obs, self.obs_type)
        if self.algo == "maskable-ppo":
            a, _ = self.model.predict(x, deterministic=True, action_masks=legal)
        else:
            a, _ = self.model.predict(x, deterministic=True)
        a = np.asarray(a, dtype=np.int64).reshape(-1)
        return np.where(legal[np.arange(len(a)), a], a, STAY)


def load_sb3_policy(ref: str | Path, cfg: GridConfig | None = None, deterministic: bool | None = None) -> SB3Policy:
    """Load ``policies/NAME`` (or a model.zip path, or a manifest NAME) as an :class:`SB3Policy`.
    ``deterministic=None`` plays as the manifest's ``play`` says (``greedy`` unless trained otherwise,
    e.g. a human-like player that samples its moves)."""
    folder = resolve_policy_dir(ref)
    try:
        man = verify_folder(folder)
    except UnsafeFileError as e:
        raise PolicyLoadError(str(e)) from None
    algo = man.get("algorithm", "ppo")
    if deterministic is None:
        deterministic = man.get("play", "greedy") != "stochastic" or algo == "dqn"
    set_torch_threads(1)
    try:
        algo_class(algo)
        model = load_model(folder / "model.zip", algo, man, where=str(folder), play_only=True)
    except (UnsafeFileError, ValueError) as e:
        raise PolicyLoadError(str(e)) from None
    env_cfg = man.get("env_config") or {}
    trained = GridConfig(n=int(env_cfg.get("n", 6)),
                         bays=tuple(env_cfg["bays"]) if env_cfg.get("bays") is not None else None,
                         max_steps=int(env_cfg.get("max_steps", 50)))
    side = HUMAN if man.get("side", "agent") == "human" else AGENT
    if cfg is not None and (cfg.n, cfg.bays) != (trained.n, trained.bays):
        raise PolicyLoadError(f"policy {folder.name} was trained on n={trained.n}, bays={trained.bays}; "
                              f"the game here has n={cfg.n}, bays={cfg.bays}")
    return SB3Policy(model, algo, side=side, obs_type=env_cfg.get("obs_type", "cells"),
                     name=f"sb3:{man.get('name', folder.name)}", cfg=trained,
                     deterministic=deterministic, manifest=man)


__all__ = ["SB3Policy", "load_sb3_policy", "observation_batch"]
