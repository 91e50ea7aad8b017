"""The MLP policies SB3 trains here, with a ``MultiDiscrete`` observation's one-hot built in one scatter.

SB3 feeds a ``MultiDiscrete`` observation (GridRoad-v0's and the pilot-epoch env's four cells) to its
network as the concatenated one-hots of its entries, built per forward pass from a ``split``, one
``one_hot`` per entry and a ``cat`` (``stable_baselines3.common.preprocessing.preprocess_obs``) - about an
eighth of a small net's forward pass on four envs, paid at every rollout step and every minibatch.  The
policies here build the same one-hot with one ``scatter_`` into zeros: the network, its input and so its
numbers are SB3's ``MlpPolicy``'s exactly (the same parameters after training from the same seed,
``tests/test_rl_onehot.py``); only the time differs.  A trained model is saved with its observation space
and loads as a plain ``MlpPolicy`` (:mod:`narrow_road.rl.safe_load` always rebuilds ``MlpPolicy``), so
nothing that plays or resumes a model depends on this module.

:func:`train_policy` is the policy argument :mod:`narrow_road.rl.train` (and the PPO rows of
``scripts/bench_scenario.py``) hand SB3: one of these classes for PPO, A2C and MaskablePPO on a
``MultiDiscrete`` observation, ``"MlpPolicy"`` otherwise.
"""
from __future__ import annotations

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy, BaseModel
from stable_baselines3.common.preprocessing import preprocess_obs


class _ScatterOneHot(BaseModel):
    """``BaseModel.extract_features`` with a ``MultiDiscrete`` observation one-hot encoded by one scatter
    (the same tensor as SB3's ``preprocess_obs``); any other space is SB3's own path."""

    def extract_features(self, obs, features_extractor):
        space = self.observation_space
        if not isinstance(space, spaces.MultiDiscrete) or space.nvec.ndim != 1:
            return features_extractor(preprocess_obs(obs, space, normalize_images=self.normalize_images))
        cached = self.__dict__.get("_onehot")
        if cached is None or cached[0].device != obs.device:
            nvec = np.asarray(space.nvec, dtype=np.int64)
            # each entry's first column in the concatenated one-hot, each entry's size, the width; a plain
            # attribute (not a buffer): nothing in the state_dict
            cached = self.__dict__["_onehot"] = (th.as_tensor(np.concatenate([[0], np.cumsum(nvec)[:-1]]),
                                                              device=obs.device),
                                                 th.as_tensor(nvec, device=obs.device), int(nvec.sum()))
        offsets, sizes, width = cached
        idx = obs.long()
        if ((idx < 0) | (idx >= sizes)).any():
            raise ValueError(f"observation outside {space}: {obs.tolist()}")   # as F.one_hot refuses it
        out = th.zeros((obs.shape[0], width), dtype=th.float32, device=obs.device)
        out.scatter_(1, idx + offsets, 1.0)
        return features_extractor(out)


class CellsActorCriticPolicy(ActorCriticPolicy, _ScatterOneHot):
    """SB3's ``MlpPolicy`` for PPO / A2C with the one-hot of :class:`_ScatterOneHot`."""


def _maskable_class():
    from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy  # sb3-contrib: only when used

    class CellsMaskableActorCriticPolicy(MaskableActorCriticPolicy, _ScatterOneHot):
        """sb3-contrib's ``MlpPolicy`` for MaskablePPO with the one-hot of :class:`_ScatterOneHot`."""

    CellsMaskableActorCriticPolicy.__module__ = __name__
    CellsMaskableActorCriticPolicy.__qualname__ = "CellsMaskableActorCriticPolicy"
    return CellsMaskableActorCriticPolicy


_MASKABLE = None


def train_policy(algo: str, observation_space):
    """The ``policy`` argument for training ``algo`` on ``observation_space``: a class of this module for
    PPO / A2C / MaskablePPO on a 1-d ``MultiDiscrete`` space (the same network as ``"MlpPolicy"``),
    ``"MlpPolicy"`` otherwise (DQN, Box observations)."""
    global _MASKABLE
    if not (isinstance(observation_space, spaces.MultiDiscrete) and observation_space.nvec.ndim == 1):
        return "MlpPolicy"
    a = algo.lower()
    if a in ("ppo", "a2c"):
        return CellsActorCriticPolicy
    if a in ("maskable-ppo", "maskableppo", "maskable_ppo"):
        if _MASKABLE is None:
            _MASKABLE = _maskable_class()
        return _MASKABLE
    return "MlpPolicy"


def __getattr__(name):          # the maskable class by name (pickled references to it resolve here)
    if name == "CellsMaskableActorCriticPolicy":
        return train_policy("maskable-ppo", spaces.MultiDiscrete([1]))
    raise AttributeError(name)


__all__ = ["CellsActorCriticPolicy", "train_policy"]
