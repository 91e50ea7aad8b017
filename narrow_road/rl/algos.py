"""The stable-baselines3 algorithms the toolkit trains and loads, and torch's thread count for small nets.

:func:`algo_class` maps a manifest's ``algorithm`` (``ppo``, ``dqn``, ``maskable-ppo``, ``a2c``) to its SB3
class, imported only when asked (SB3 and torch are heavy); :mod:`.safe_load` loads a model with it and
:mod:`.train` trains one, :mod:`.policies` plays one.
"""
from __future__ import annotations

ALGOS = ("ppo", "dqn", "maskable-ppo", "a2c")
# the class that loads each algorithm's model.zip (written into every manifest as ``algorithm_class``)
ALGO_CLASSES = {"ppo": "stable_baselines3.PPO", "dqn": "stable_baselines3.DQN", "a2c": "stable_baselines3.A2C",
                "maskable-ppo": "sb3_contrib.MaskablePPO"}
# SB3 algorithms that need a continuous (Box) action space; every trainable env here acts in Discrete(4)
CONTINUOUS_ONLY = ("sac", "td3", "ddpg")


def set_torch_threads(n: int = 1) -> None:
    import torch  # torch is heavy to import: loaded only when used
    if torch.get_num_threads() != n:
        torch.set_num_threads(n)


def algo_class(algo: str):
    """'ppo' | 'dqn' | 'maskable-ppo' | 'a2c' -> the SB3 class (imported lazily)."""
    algo = algo.lower()
    if algo == "ppo":
        from stable_baselines3 import PPO  # stable-baselines3 is heavy to import: loaded only when used
        return PPO
    if algo == "dqn":
        from stable_baselines3 import DQN  # stable-baselines3 is heavy to import: loaded only when used
        return DQN
    if algo == "a2c":
        from stable_baselines3 import A2C  # stable_baselines3 is heavy to import: loaded only when used
        return A2C
    if algo in ("maskable-ppo", "maskableppo", "maskable_ppo"):
        from sb3_contrib import MaskablePPO  # sb3-contrib is heavy to import: loaded only when used
        return MaskablePPO
    if algo in CONTINUOUS_ONLY:
        raise ValueError(f"algorithm {algo!r} needs a continuous action space; the trainable envs act in "
                         f"Discrete(4) manoeuvres: use one of {', '.join(ALGOS)}")
    raise ValueError(f"unknown algorithm {algo!r}; valid: {', '.join(ALGOS)}")


__all__ = ["ALGOS", "ALGO_CLASSES", "CONTINUOUS_ONLY", "algo_class", "set_torch_threads"]
