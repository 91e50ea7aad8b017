"""Training stable-baselines3 agents (PPO, DQN, MaskablePPO) on the grid game and writing ``policies/NAME/``.

:func:`train` builds the env (``GridRoad-v0``: the agent's side against a humans population;
``HumanSide-v0``: the human's side against agents, see :mod:`narrow_road.rl.human_env`;
``NarrowRoad-v0``: the continuous scenario, when installed), trains with torch on one thread, saves
checkpoints every ``checkpoint_every`` steps (SB3's ``CheckpointCallback``; ``resume=True`` continues from
the newest checkpoint or the saved model) and writes, atomically,

* ``policies/NAME/model.zip`` - the SB3 model;
* ``policies/NAME/manifest.json`` - algorithm, env id and config, population, beta, seed, steps,
  hyperparameters, evaluation scores (the ENGINE's ``run_episodes`` with CIs), package versions,
  wall time, and the ``narrow-road train`` command that reproduces it.

Checkpoints go to ``policies/NAME/checkpoints/`` and are deleted once training completes (keep them with
``keep_checkpoints=True``).
"""
from __future__ import annotations

import json
import platform
import re
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from narrow_road.grid.rules import GridConfig
from narrow_road.rl.grid_env import check_beta
from narrow_road.rl.policies import ALGOS, SB3Policy, algo_class, set_torch_threads

ENV_IDS = ("GridRoad-v0", "HumanSide-v0", "NarrowRoad-v0")
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")

# small-env defaults (the SB3 defaults are tuned for Atari/MuJoCo-sized problems)
HYPERPARAMS = {
    "ppo": dict(n_steps=512, batch_size=128, n_epochs=4, gamma=0.99, learning_rate=1e-3, ent_coef=0.01,
                policy_kwargs=dict(net_arch=[64, 64])),
    "maskable-ppo": dict(n_steps=512, batch_size=128, n_epochs=4, gamma=0.99, learning_rate=1e-3,
                         ent_coef=0.01, policy_kwargs=dict(net_arch=[64, 64])),
    "dqn": dict(learning_rate=1e-3, buffer_size=50_000, learning_starts=500, batch_size=64, gamma=0.99,
                train_freq=4, target_update_interval=500, exploration_fraction=0.3,
                exploration_final_eps=0.02, policy_kwargs=dict(net_arch=[64, 64])),
}


class TrainError(ValueError):
    """Bad training arguments; the message names the argument and the valid values."""


@dataclass
class TrainConfig:
    algo: str = "ppo"
    env: str = "GridRoad-v0"
    humans: str | None = None          # humans SPEC (GridRoad-v0) ; agents SPEC list for HumanSide-v0
    steps: int = 50_000
    seed: int = 0
    name: str = "ppo-grid"
    beta: float = 1.0
    n: int = 6
    bays: tuple[int, ...] | None = None
    max_steps: int = 50
    obs_type: str = "cells"
    n_envs: int = 4
    eval_episodes: int = 2000
    eval_seed: int = 12345
    checkpoint_every: int = 10_000
    out_dir: str = "policies"
    agents: str | None = None          # HumanSide-v0: comma-separated agent SPECs
    hyperparams: dict = field(default_factory=dict)

    def validate(self) -> "TrainConfig":
        self.algo = self.algo.lower()
        if self.algo not in ALGOS:
            raise TrainError(f"--algo must be one of {', '.join(ALGOS)}, got {self.algo!r}")
        env = self.env.split("/")[-1]
        if env not in ENV_IDS:
            raise TrainError(f"--env must be one of {', '.join(ENV_IDS)} (optionally narrow_road/...), "
                             f"got {self.env!r}")
        self.env = env
        if isinstance(self.steps, bool) or int(self.steps) < 1:
            raise TrainError(f"--steps must be a positive integer, got {self.steps!r}")
        if not NAME_RE.match(self.name or ""):
            raise TrainError(f"--name must be a folder name (letters, digits, '-', '_', '.'), got {self.name!r}")
        self.beta = check_beta(self.beta)
        if self.n_envs < 1:
            raise TrainError(f"n_envs must be >= 1, got {self.n_envs}")
        return self

    @property
    def grid(self) -> GridConfig:
        return GridConfig(n=self.n, bays=tuple(self.bays) if self.bays else None, max_steps=self.max_steps)

    def env_config(self) -> dict:
        return {"n": self.n, "bays": list(self.bays) if self.bays else None, "max_steps": self.max_steps,
                "obs_type": self.obs_type, "beta": self.beta,
                "humans": self.humans, "agents": self.agents}


def _versions() -> dict:
    import gymnasium
    import stable_baselines3
    import torch
    import narrow_road
    v = {"narrow_road": narrow_road.__version__, "stable_baselines3": stable_baselines3.__version__,
         "torch": torch.__version__, "gymnasium": gymnasium.__version__, "numpy": np.__version__,
         "python": platform.python_version()}
    try:
        import sb3_contrib
        v["sb3_contrib"] = sb3_contrib.__version__
    except ImportError:  # pragma: no cover
        pass
    return v


def make_env_fn(tc: TrainConfig, rank: int = 0):
    """A thunk building one (Monitor-wrapped) env of the training config."""
    def thunk():
        from stable_baselines3.common.monitor import Monitor
        if tc.env == "GridRoad-v0":
            from narrow_road.rl.grid_env import GridRoadEnv
            env = GridRoadEnv(cfg=tc.grid, humans=tc.humans, beta=tc.beta, obs_type=tc.obs_type)
        elif tc.env == "HumanSide-v0":
            from narrow_road.rl.human_env import HumanSideEnv
            env = HumanSideEnv(cfg=tc.grid, agents=tc.agents, beta=tc.beta)
        else:
            import gymnasium as gym
            import narrow_road  # noqa: F401
            try:
                env = gym.make("narrow_road/NarrowRoad-v0")
            except Exception as e:  # noqa: BLE001
                raise TrainError(f"NarrowRoad-v0 is not available here ({e}); the scenario package "
                                 f"(narrow_road.scenario.env) must be installed") from e
        return Monitor(env)
    return thunk


def make_vec_env(tc: TrainConfig):
    from stable_baselines3.common.vec_env import DummyVecEnv
    venv = DummyVecEnv([make_env_fn(tc, i) for i in range(tc.n_envs)])
    venv.seed(tc.seed)
    return venv


def _rich_progress_callback(total: int, start: int, label: str):
    from stable_baselines3.common.callbacks import BaseCallback

    class RichProgress(BaseCallback):
        def _on_training_start(self):
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                       TimeElapsedColumn, TimeRemainingColumn)
            self.bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                                TimeElapsedColumn(), TimeRemainingColumn(), transient=False)
            self.bar.start()
            self.task = self.bar.add_task(label, total=total, completed=start)

        def _on_step(self):
            self.bar.update(self.task, completed=min(self.model.num_timesteps, total))
            return True

        def _on_training_end(self):
            self.bar.update(self.task, completed=min(self.model.num_timesteps, total))
            self.bar.stop()

    return RichProgress()


def latest_checkpoint(folder: Path) -> tuple[Path | None, int]:
    """Newest resumable model under ``folder``: checkpoints/ckpt_<N>_steps.zip or model.zip (steps from
    the manifest).  Returns (path, steps) or (None, 0)."""
    best, steps = None, 0
    ck = folder / "checkpoints"
    if ck.is_dir():
        for p in ck.glob("ckpt_*_steps.zip"):
            m = re.match(r"ckpt_(\d+)_steps\.zip", p.name)
            if m and int(m.group(1)) > steps:
                best, steps = p, int(m.group(1))
    if (folder / "model.zip").is_file() and (folder / "manifest.json").is_file():
        done = int(json.loads((folder / "manifest.json").read_text()).get("steps", 0))
        if done >= steps:
            best, steps = folder / "model.zip", done
    return best, steps


def evaluate_model(policy: SB3Policy, tc: TrainConfig) -> dict | None:
    """Evaluation scores for the manifest: the policy against the training population (agent side) or
    against the training agents (human side), with the engine's CIs."""
    if tc.env == "NarrowRoad-v0":
        return None
    from narrow_road.rl.evaluation import evaluate
    if tc.env == "GridRoad-v0":
        from narrow_road.rl.grid_env import resolve_humans
        humans, hname = resolve_humans(tc.humans, tc.grid)
        return evaluate(tc.grid, policy, humans, tc.eval_episodes, tc.eval_seed,
                        agent_name=policy.name, humans_name=hname)
    from narrow_road.rl.human_env import resolve_agents
    agents, aname = resolve_agents(tc.agents, tc.grid)
    return evaluate(tc.grid, agents, policy, tc.eval_episodes, tc.eval_seed,
                    agent_name=aname, humans_name=policy.name)


def reproduce_command(tc: TrainConfig) -> str:
    parts = ["narrow-road", "train", "--algo", tc.algo, "--env", tc.env, "--steps", str(tc.steps),
             "--seed", str(tc.seed), "--name", tc.name]
    if tc.humans:
        parts += ["--humans", tc.humans]
    if tc.agents:
        parts += ["--agents", tc.agents]
    if tc.beta != 1.0:
        parts += ["--beta", repr(tc.beta)]
    if tc.n != 6:
        parts += ["--n", str(tc.n)]
    if tc.n_envs != 4:
        parts += ["--n-envs", str(tc.n_envs)]
    return " ".join(parts)


def train(tc: TrainConfig, *, resume: bool = False, progress: bool = True, keep_checkpoints: bool = False,
          log=print, return_model: bool = False):
    """Train per ``tc`` and write ``<out_dir>/<name>/{model.zip,manifest.json}``; returns the manifest
    (and the in-memory SB3 model with ``return_model=True``)."""
    tc.validate()
    if tc.env == "GridRoad-v0":
        from narrow_road.rl.grid_env import resolve_humans
        tc.humans = resolve_humans(tc.humans, tc.grid)[1]  # record the population actually used
    set_torch_threads(1)
    from narrow_road.cli.common import write_atomic
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.utils import set_random_seed

    folder = Path(tc.out_dir) / tc.name
    if folder.exists() and not resume and (folder / "model.zip").exists():
        raise TrainError(f"{folder} already holds a trained model; pass --resume to continue it or pick "
                         f"another --name")
    folder.mkdir(parents=True, exist_ok=True)
    cls = algo_class(tc.algo)
    venv = make_vec_env(tc)
    set_random_seed(tc.seed)
    start_steps = 0
    ckpt, ck_steps = latest_checkpoint(folder) if resume else (None, 0)
    if ckpt is not None:
        model = cls.load(str(ckpt), env=venv, device="cpu")
        start_steps = model.num_timesteps
        rb = ckpt.parent / ckpt.name.replace("ckpt_", "ckpt_replay_buffer_").replace(".zip", ".pkl")
        if tc.algo == "dqn" and rb.is_file():
            model.load_replay_buffer(str(rb))
        log(f"resuming {tc.name} from {ckpt} at {start_steps} steps")
    else:
        hp = {**HYPERPARAMS[tc.algo], **tc.hyperparams}
        model = cls("MlpPolicy", venv, seed=tc.seed, device="cpu", verbose=0, **hp)
    remaining = tc.steps - start_steps
    t0 = time.perf_counter()
    if remaining > 0:
        every = max(tc.checkpoint_every // tc.n_envs, 1)
        cbs = [CheckpointCallback(save_freq=every, save_path=str(folder / "checkpoints"), name_prefix="ckpt",
                                  save_replay_buffer=(tc.algo == "dqn"))]
        if progress:
            cbs.append(_rich_progress_callback(tc.steps, start_steps, f"{tc.algo} {tc.name}"))
        model.learn(total_timesteps=remaining, callback=CallbackList(cbs), reset_num_timesteps=(ckpt is None),
                    progress_bar=False)
    wall = time.perf_counter() - t0
    tmp = folder / ".model.tmp.zip"
    model.save(str(tmp))
    tmp.replace(folder / "model.zip")
    side = 1 if tc.env == "HumanSide-v0" else 0
    policy = SB3Policy(model, tc.algo, side=side, obs_type=tc.obs_type, name=f"sb3:{tc.name}", cfg=tc.grid)
    evaluation = evaluate_model(policy, tc)
    prev = {}
    if resume and (folder / "manifest.json").is_file():
        prev = json.loads((folder / "manifest.json").read_text())
    from narrow_road.rl.grid_env import resolve_humans
    population = None
    if tc.env == "GridRoad-v0":
        population = resolve_humans(tc.humans, tc.grid)[1]
    manifest = {
        "kind": "sb3-policy", "name": tc.name, "algorithm": tc.algo,
        "env_id": f"narrow_road/{tc.env}", "env_config": tc.env_config(),
        "side": "human" if side == 1 else "agent",
        "population": population, "beta": tc.beta, "seed": tc.seed,
        "steps": int(model.num_timesteps), "n_envs": tc.n_envs,
        "hyperparameters": json.loads(json.dumps({**HYPERPARAMS[tc.algo], **tc.hyperparams})),
        "evaluation": evaluation,
        "train_seconds": round(wall + float(prev.get("train_seconds", 0.0)) * (ckpt is not None), 2),
        "versions": _versions(), "reproduce": reproduce_command(tc),
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    write_atomic(folder / "manifest.json", json.dumps(manifest, indent=2) + "\n")
    if not keep_checkpoints and (folder / "checkpoints").is_dir():
        shutil.rmtree(folder / "checkpoints")
    venv.close()
    return (manifest, model) if return_model else manifest


__all__ = ["TrainConfig", "TrainError", "train", "HYPERPARAMS", "ENV_IDS", "latest_checkpoint", "make_vec_env"]
