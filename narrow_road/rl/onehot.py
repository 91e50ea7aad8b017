"""The MLP policies SB3 trains here: SB3's ``MlpPolicy`` numbers, two of its per-step costs cut.

* SB3 feeds a ``MultiDiscrete`` observation (GridRoad-v0's and the pilot-epoch env's four cells) to its
  network as the concatenated one-hots of its entries, built per forward pass from a ``split``, one
  ``one_hot`` per entry and a ``cat`` (``stable_baselines3.common.preprocessing.preprocess_obs``): about an
  eighth of a small net's forward pass on four envs, paid at every rollout step and every minibatch.  The
  policies here build the same tensor with one assignment into zeros (numpy on the CPU: ~29 us instead of
  torch's ~69 us for four envs' rows, ~51 us instead of ~106 us for a minibatch of 128, timed side by side
  on 2026-12-17; torch's ``scatter_`` on another device).
* sb3-contrib's masked categorical (MaskablePPO) makes three torch ``Categorical`` objects per forward
  pass (its logits normalised three times, each validated); the masked result needs one
  (:class:`LeanMaskableCategoricalDistribution`, built inside :func:`train_policy`).

The network, its input and so its numbers are ``MlpPolicy``'s exactly: the same parameters after
training from the same seed, the same logits, samples, log-probabilities and entropies
(``tests/test_rl_onehot.py``); only the time differs.  A trained model is saved with its observation
space and loads as a plain ``MlpPolicy`` (:mod:`narrow_road.rl.safe_load` always rebuilds ``MlpPolicy``),
so nothing that plays or resumes a model depends on this module.

:func:`train_policy` is the policy argument :mod:`narrow_road.rl.train` (and the PPO rows of
``scripts/bench_scenario.py``) hand SB3: one of these classes for PPO, A2C and MaskablePPO on a
``MultiDiscrete`` observation, ``"MlpPolicy"`` otherwise.
"""
from __future__ import annotations

import numpy as np
import torch as th
from gymnasium import spaces
from torch.distributions import Categorical
from stable_baselines3.common.policies import ActorCriticPolicy, BaseModel
from stable_baselines3.common.preprocessing import preprocess_obs


class _ScatterOneHot(BaseModel):
    """``BaseModel.extract_features`` with a ``MultiDiscrete`` observation one-hot encoded by one scatter
    (the same tensor as SB3's ``preprocess_obs``); any other space is SB3's own path.  On the CPU the
    one-hot is written by numpy (one range test of the entries read as unsigned, one flat assignment into
    zeros: about half the time of torch's five small ops, which every rollout step and minibatch pays);
    on another device by torch's ``scatter_``."""

    def extract_features(self, obs, features_extractor):
        space = self.observation_space
        if not isinstance(space, spaces.MultiDiscrete) or space.nvec.ndim != 1:
            return features_extractor(preprocess_obs(obs, space, normalize_images=self.normalize_images))
        cached = self.__dict__.get("_onehot")
        if cached is None or cached[0].device != obs.device:
            nvec = np.asarray(space.nvec, dtype=np.int64)
            first = np.concatenate([[0], np.cumsum(nvec)[:-1]])
            # each entry's first column in the concatenated one-hot, each entry's size, the width, and for
            # numpy the sizes as unsigned and each row's entries' flat positions (grown on demand); a plain
            # attribute (not a buffer): nothing in the state_dict
            cached = self.__dict__["_onehot"] = [th.as_tensor(first, device=obs.device),
                                                 th.as_tensor(nvec, device=obs.device), int(nvec.sum()),
                                                 nvec.astype(np.uint64), first, np.empty((0, len(nvec)), np.int64)]
        offsets, sizes, width = cached[0], cached[1], cached[2]
        if obs.device.type == "cpu" and not obs.requires_grad:
            a = obs.numpy()
            idx = a if a.dtype == np.int64 else a.astype(np.int64)        # (truncates as obs.long() does)
            if (idx.view(np.uint64) >= cached[3]).any():                   # a negative entry reads as huge
                raise ValueError(f"observation outside {space}: {obs.tolist()}")   # as F.one_hot refuses it
            n = idx.shape[0]
            flat = cached[5]
            if flat.shape[0] < n:
                flat = cached[5] = cached[4] + np.arange(max(n, 256), dtype=np.int64)[:, None] * width
            out = np.zeros(n * width, np.float32)
            out[(idx + flat[:n]).ravel()] = 1.0
            return features_extractor(th.from_numpy(out.reshape(n, width)))
        idx = obs.long()
        if ((idx < 0) | (idx >= sizes)).any():
            raise ValueError(f"observation outside {space}: {obs.tolist()}")   # as F.one_hot refuses it
        out = th.zeros((obs.shape[0], width), dtype=th.float32, device=obs.device)
        out.scatter_(1, idx + offsets, 1.0)
        return features_extractor(out)


class CellsActorCriticPolicy(ActorCriticPolicy, _ScatterOneHot):
    """SB3's ``MlpPolicy`` for PPO / A2C with the one-hot of :class:`_ScatterOneHot`."""


def _maskable_class():
    from sb3_contrib.common.maskable.distributions import (  # sb3-contrib is heavy to import: only when used
        MaskableCategorical, MaskableCategoricalDistribution)
    from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy  # (the same)

    class LeanMaskableCategoricalDistribution(MaskableCategoricalDistribution):
        """sb3-contrib's masked categorical, built once when masks follow: its ``MaskableCategorical`` is
        made from the logits (normalised twice: torch's ``Categorical`` normalises them and the unmasked
        re-init does again) and re-made when masked (normalised a third time) - three ``Categorical``
        inits per forward pass.  Here the distribution waits for the masks: with masks it is made once,
        ``normalise(where(mask, normalise(logits), -1e8))`` - the very tensor sb3-contrib ends with;
        without, sb3-contrib's own object is made when first read.  The same logits, probabilities,
        samples, log-probabilities and entropies (``tests/test_rl_onehot.py``)."""

        def __init__(self, action_dim: int):
            self._dist = self._logits = self._fill = None
            super().__init__(action_dim)

        @property
        def distribution(self):
            if self._dist is None and self._logits is not None:
                self._dist = MaskableCategorical(logits=self._logits)
            return self._dist

        @distribution.setter
        def distribution(self, dist):
            self._dist, self._logits = dist, None

        def proba_distribution(self, action_logits):
            self._dist, self._logits = None, action_logits.view(-1, self.action_dim)
            return self

        def apply_masking(self, masks) -> None:
            if masks is None or self._dist is not None or self._logits is None:
                self.distribution.apply_masking(masks)
                return
            logits, self._logits = self._logits, None
            d = MaskableCategorical.__new__(MaskableCategorical)
            d._original_logits = orig = logits - logits.logsumexp(dim=-1, keepdim=True)   # Categorical's
            d.masks = th.as_tensor(masks, dtype=th.bool, device=orig.device).reshape(orig.shape)
            fill = self._fill                           # sb3-contrib's -1e8, made once per dtype and device
            if fill is None or fill.dtype != orig.dtype or fill.device != orig.device:
                fill = self._fill = th.tensor(-1e8, dtype=orig.dtype, device=orig.device)
            Categorical.__init__(d, logits=th.where(d.masks, orig, fill))
            self._dist = d

    class CellsMaskableActorCriticPolicy(MaskableActorCriticPolicy, _ScatterOneHot):
        """sb3-contrib's ``MlpPolicy`` for MaskablePPO with the one-hot of :class:`_ScatterOneHot` and the
        masked categorical built once (:class:`LeanMaskableCategoricalDistribution`)."""

        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            if type(self.action_dist) is MaskableCategoricalDistribution:   # (its action_net is built: no state)
                self.action_dist = LeanMaskableCategoricalDistribution(self.action_dist.action_dim)

    for c in (CellsMaskableActorCriticPolicy, LeanMaskableCategoricalDistribution):
        c.__module__, c.__qualname__ = __name__, c.__name__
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
