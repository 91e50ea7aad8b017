"""stable-baselines3's ``VecEnv`` over a native gymnasium vector env (the batched continuous road).

:class:`SB3VecEnv` drives a gymnasium ``VectorEnv`` built with ``autoreset_mode="same-step"`` (what SB3
expects: a finished env is reset in the same step, its last observation in
``infos[i]["terminal_observation"]``, ``infos[i]["TimeLimit.truncated"]`` on a time limit) and answers
``env_method("action_masks")`` from the vector env's ``action_masks()`` (sb3-contrib's MaskablePPO).  The
results are those of a ``DummyVecEnv`` of the single envs: ``seed(s)`` seeds the next reset with ``s + i``
as DummyVecEnv does.  :func:`sb3_vec_env` builds one for ``NarrowRoad-v0`` / the pilot-epoch env with
``VecMonitor``'s episode records (episode returns and lengths in ``infos[i]["episode"]``, as ``Monitor`` gives
them): on the fast path :class:`SB3DecisionLoop` keeps them itself (``monitor=True``: VecMonitor's values,
types and attributes, without a wrapper's second pass over the step), else a ``VecMonitor`` around the adapter.
"""
from __future__ import annotations

import time

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv


class SB3VecEnv(VecEnv):
    """SB3 VecEnv of a same-step-autoreset gymnasium vector env (see the module doc)."""

    INFO_KEYS = ("outcome", "agent_score", "human_score", "time", "first", "action_mask")

    def __init__(self, venv):
        mode = getattr(venv.metadata.get("autoreset_mode"), "value", venv.metadata.get("autoreset_mode"))
        if mode not in ("SameStep", "same-step"):
            raise ValueError("SB3VecEnv needs a vector env built with autoreset_mode='same-step'")
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._seeds: list | None = None
        self._actions = None

    def reset(self):
        seed = self._seeds
        self._seeds = None
        obs, _ = self.venv.reset(seed=seed)
        return obs

    def step_async(self, actions):
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rew, term, trunc, info = self.venv.step(self._actions)
        dones = term | trunc
        # each key's column as Python values once (what a DummyVecEnv's single envs put in their infos),
        # then one dict per env
        cols = [(k, info[k] if k.endswith("mask") else info[k].tolist()) for k in self.INFO_KEYS if k in info]
        infos = [{k: c[i] for k, c in cols} for i in range(self.num_envs)]
        if dones.any():
            final, src = info["final_obs"], info["final_info"]
            for i in np.flatnonzero(dones).tolist():
                d = infos[i]
                d.update({k: src[k][i] if k.endswith("mask") else src[k][i:i + 1].tolist()[0]
                          for k in self.INFO_KEYS if k in src})
                d["terminal_observation"] = final[i]
                d["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
        return obs, np.asarray(rew, dtype=np.float32), dones, infos

    def seed(self, seed=None):
        self._seeds = None if seed is None else [int(seed) + i for i in range(self.num_envs)]
        return self._seeds

    def close(self):
        self.venv.close()

    def action_masks(self) -> np.ndarray:
        return self.venv.action_masks()

    def get_attr(self, attr_name, indices=None):
        val = getattr(self.venv, attr_name)
        return [val for _ in self._get_indices(indices)]

    def set_attr(self, attr_name, value, indices=None):
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        if method_name == "action_masks":        # (MaskablePPO asks every rollout step: the rows of one copy)
            m = self.venv.action_masks()
            return list(m) if indices is None else [m[i] for i in self._get_indices(indices)]
        idx = list(self._get_indices(indices))
        out = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [out for _ in idx]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._get_indices(indices)]

    def get_images(self):
        return []

    def render(self, mode=None):
        return None


class SB3DecisionLoop(SB3VecEnv):
    """:class:`SB3VecEnv` of the pilot-epoch vector env on its fast path (a list of scalar
    :class:`~narrow_road.rl.narrow_env.PilotDecisionEnv`): each step plays the single envs one after the
    other and writes SB3's per-env infos straight from them - what :class:`SB3VecEnv` gives (the same
    observations, rewards, dones and info values, ``tests/test_scenario_batched_vector.py``) without the
    vector env's info columns that it would split back into per-env dicts.

    With ``monitor=True`` it is also its own ``VecMonitor`` (no filename, no info keywords): an ended
    episode's info gets ``"episode": {"r": np.float32 return, "l": np.int32 length, "t": seconds since the
    start, rounded to 6 digits}`` - VecMonitor's values and types, summed the same way (float32 returns
    over the float32 rewards) - and it keeps VecMonitor's ``episode_returns``, ``episode_lengths``,
    ``episode_count`` and ``t_start``."""

    def __init__(self, venv, monitor: bool = False):
        if getattr(venv, "singles", None) is None:
            raise ValueError("SB3DecisionLoop needs a PilotDecisionVectorEnv on the fast engine")
        super().__init__(venv)
        self.monitor = bool(monitor)
        if self.monitor:                # VecMonitor's attributes
            self.episode_count = 0
            self.t_start = time.time()
            self.results_writer = None
            self.info_keywords = ()
            self._clear_episodes()

    def _clear_episodes(self):
        """VecMonitor's running sums, zero for every env (at the start and at each reset)."""
        self.episode_returns = np.zeros(self.num_envs, dtype=np.float32)
        self.episode_lengths = np.zeros(self.num_envs, dtype=np.int32)

    def env_is_wrapped(self, wrapper_class, indices=None):
        """With ``monitor=True`` every env counts as wrapped in SB3's ``Monitor`` (its infos carry the episode
        records), so ``evaluate_policy`` reads them as it does behind a ``VecMonitor``, without its warning."""
        from stable_baselines3.common.monitor import Monitor  # (light: gymnasium only)
        wrapped = self.monitor and isinstance(wrapper_class, type) and issubclass(Monitor, wrapper_class)
        return [wrapped for _ in self._get_indices(indices)]

    def reset(self):
        obs = super().reset()
        if self.monitor:
            self._clear_episodes()
        return obs

    def step_wait(self):
        venv = self.venv
        a = self._actions
        if a.shape != (self.num_envs,) or a.dtype.kind not in "iu":
            venv.step(a)                         # (its error names the bad actions)
        al = a.tolist()
        if min(al) < 0 or max(al) >= 4:
            venv.step(a)
        n, envs = self.num_envs, venv.singles
        rew, dones, infos = [0.0] * n, [False] * n, [None] * n
        ended = []
        for i, (e, ai) in enumerate(zip(envs, al)):
            r, term, trunc = e._act(ai, True)           # (checked above: ints 0..3)
            rew[i] = r
            sc = e.env                           # the FastRoadEnv: what its info would say after this step
            scores = sc.scores
            # SB3VecEnv.INFO_KEYS: the env's values after this step (for an ended episode: its last)
            infos[i] = info = {"outcome": sc.outcome, "agent_score": float(scores[0]),
                               "human_score": float(scores[1]), "time": float(sc.time), "first": sc.first,
                               "action_mask": e._legal.astype(np.int8)}
            if term or trunc:
                dones[i] = True
                ended.append(i)
                info["terminal_observation"] = e._obs.copy()
                info["TimeLimit.truncated"] = bool(trunc and not term)
        rew = np.array(rew, dtype=np.float32)
        if self.monitor:                         # VecMonitor.step_wait's sums and episode records
            ret, lens = self.episode_returns, self.episode_lengths
            ret += rew
            lens += 1
            for i in ended:
                infos[i]["episode"] = {"r": ret[i], "l": lens[i], "t": round(time.time() - self.t_start, 6)}
                self.episode_count += 1
                ret[i] = 0
                lens[i] = 0
        for i in ended:                          # same-step autoreset
            envs[i]._begin(None)
        venv._gather()
        return venv._obs.copy(), rew, np.array(dones), infos


def sb3_vec_env(num_envs: int, *, decisions: bool = True, monitor: bool = True, **kwargs):
    """An SB3 VecEnv of the batched continuous road: the pilot-epoch decision env
    (:class:`~narrow_road.rl.narrow_vector.PilotDecisionVectorEnv`, kwargs ``preset``, ``driver``,
    ``beta``...) or, with ``decisions=False``, NarrowRoad-v0 itself (kwarg ``config``); ``monitor``: with
    VecMonitor's episode records (on the fast path :class:`SB3DecisionLoop`'s own, else a ``VecMonitor``)."""
    from stable_baselines3.common.vec_env import VecMonitor  # stable-baselines3 is heavy to import: loaded only when used

    from narrow_road.rl.narrow_vector import NarrowRoadVectorEnv, PilotDecisionVectorEnv  # loads highway-env (heavy): only when used
    cls = PilotDecisionVectorEnv if decisions else NarrowRoadVectorEnv
    venv = cls(num_envs, autoreset_mode="same-step", **kwargs)
    if getattr(venv, "singles", None) is not None:
        return SB3DecisionLoop(venv, monitor=monitor)       # (its own VecMonitor)
    return VecMonitor(SB3VecEnv(venv)) if monitor else SB3VecEnv(venv)


__all__ = ["SB3VecEnv", "SB3DecisionLoop", "sb3_vec_env"]
