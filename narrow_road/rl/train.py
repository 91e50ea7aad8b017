"""Training stable-baselines3 agents (PPO, DQN, MaskablePPO) on the grid game and writing ``policies/NAME/``.

:func:`train` builds the env (``GridRoad-v0``: the agent's side against a humans population;
``HumanSide-v0``: the human's side against agents, optionally with a likelihood bonus towards a model
of human moves, see :mod:`narrow_road.rl.human_env`; ``NarrowRoad-v0``: the continuous scenario at the
grid pilot's decision epochs, see :mod:`narrow_road.rl.narrow_env`, so the model drives through
``narrow-road drive`` like SARL), trains with torch on one thread, saves
checkpoints every ``checkpoint_every`` steps (SB3's ``CheckpointCallback``; ``resume=True`` continues from
the newest checkpoint or the saved model) and writes, atomically,

* ``policies/NAME/model.zip`` - the SB3 model;
* ``policies/NAME/logs/`` - SB3's ``monitor-<env>.monitor.csv`` (every training episode: return, length,
  time) and ``progress.csv`` (the algorithm's training statistics), and ``policies/NAME/learning-curve.png``
  (episode return against training steps);
* ``policies/NAME/manifest.json`` - algorithm, env id and config, population, beta, the training
  objective in words, seed, steps, hyperparameters, evaluation scores (grid: the ENGINE's
  ``run_episodes`` with CIs; NarrowRoad-v0: ``scenario.evaluate.drive`` on seeds ``eval_seed ..``, with
  the same-seed scores of baseline agents such as SARL), package versions, wall time, and the
  ``narrow-road train`` command that reproduces it.

Checkpoints go to ``policies/NAME/checkpoints/`` and are deleted once training completes (keep them with
``keep_checkpoints=True``).
"""
from __future__ import annotations

import copy
import json
import platform
import re
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import narrow_road
from narrow_road.files import atomic_writer, write_atomic
from narrow_road.grid.rules import HUMAN, GridConfig
from narrow_road.grid.states import decode_index, n_states
from narrow_road.policy import Observation
from narrow_road.rl.evaluation import evaluate
from narrow_road.rl.grid_env import GridRoadEnv, check_beta, resolve_humans
from narrow_road.rl.human_env import HumanSideEnv, resolve_agents, resolve_anchor
from narrow_road.rl.narrow_env import PilotDecisionEnv
from narrow_road.policy_folders import UnsafeFileError, read_manifest, read_manifest_file, sha256_file
from narrow_road.rl.algos import ALGO_CLASSES, ALGOS, CONTINUOUS_ONLY, algo_class, set_torch_threads
from narrow_road.rl.policies import SB3Policy, load_sb3_policy, observation_batch
from narrow_road.rl.safe_load import load_model
from narrow_road.scenario import DEFAULT_DRIVER
from narrow_road.scenario.evaluate import drive, summarise
from narrow_road.scenario.road import ScenarioConfigError, preset

ENV_IDS = ("GridRoad-v0", "HumanSide-v0", "NarrowRoad-v0")
# the registered gymnasium id each training env is (NarrowRoad-v0 trains at the pilot's decision epochs)
REGISTERED_IDS = {"GridRoad-v0": "narrow_road/GridRoad-v0", "HumanSide-v0": "narrow_road/HumanSide-v0",
                  "NarrowRoad-v0": "narrow_road/NarrowRoadDecision-v0"}
ENV_ALIASES = {"NarrowRoadDecision-v0": "NarrowRoad-v0"}
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")

# small-env defaults (the SB3 defaults are tuned for Atari/MuJoCo-sized problems)
HYPERPARAMS = {
    "ppo": dict(n_steps=512, batch_size=128, n_epochs=4, gamma=0.99, learning_rate=1e-3, ent_coef=0.01,
                policy_kwargs=dict(net_arch=[64, 64])),
    "maskable-ppo": dict(n_steps=512, batch_size=128, n_epochs=4, gamma=0.99, learning_rate=1e-3,
                         ent_coef=0.01, policy_kwargs=dict(net_arch=[64, 64])),
    "a2c": dict(n_steps=16, gamma=0.99, learning_rate=1e-3, ent_coef=0.01, policy_kwargs=dict(net_arch=[64, 64])),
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
    anchor: str | None = None          # HumanSide-v0: humans SPEC of the likelihood bonus (e.g. bc:PATH)
    anchor_weight: float = 0.0         # HumanSide-v0: weight of log p_anchor(action | state) in the reward
    preset: str = "passing-place"      # NarrowRoad-v0: road preset
    driver: str = DEFAULT_DRIVER       # NarrowRoad-v0: oncoming driver (grid:study)
    init_anchor: bool = False          # HumanSide-v0: distil the anchor into the policy before RL
    anchor_kl: bool = False            # HumanSide-v0: also subtract weight * log pi(move) -> a per-step KL
    play: str = "greedy"               # how the saved policy plays by default: greedy | stochastic
    eval_baselines: tuple[str, ...] = ()  # NarrowRoad-v0: agents evaluated on the same seeds (e.g. sarl)
    hyperparams: dict = field(default_factory=dict)

    def validate(self) -> "TrainConfig":
        self.algo = self.algo.lower()
        if self.algo in CONTINUOUS_ONLY:
            raise TrainError(f"--algo {self.algo} needs a continuous action space; every trainable env here "
                             f"(GridRoad-v0, HumanSide-v0, NarrowRoad-v0 at decision epochs) acts in Discrete(4) "
                             f"manoeuvres: use one of {', '.join(ALGOS)}")
        if self.algo not in ALGOS:
            raise TrainError(f"--algo must be one of {', '.join(ALGOS)}, got {self.algo!r}")
        env = self.env.split("/")[-1]
        env = ENV_ALIASES.get(env, env)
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
        if self.play not in ("greedy", "stochastic"):
            raise TrainError(f"--play must be greedy or stochastic, got {self.play!r}")
        if self.play == "stochastic" and self.algo == "dqn":
            raise TrainError("--play stochastic needs a policy-gradient model (ppo, maskable-ppo, a2c), not dqn")
        if (self.anchor is not None or self.anchor_weight or self.init_anchor) and self.env != "HumanSide-v0":
            raise TrainError("--anchor / --anchor-weight / --init-anchor apply to --env HumanSide-v0 only")
        if self.anchor_kl and (not self.anchor_weight or self.algo == "dqn"):
            raise TrainError("--anchor-kl needs --anchor with --anchor-weight > 0 and ppo or maskable-ppo")
        if self.init_anchor and (self.anchor is None or self.algo == "dqn"):
            raise TrainError("--init-anchor needs --anchor and a policy-gradient algorithm (ppo, maskable-ppo)")
        self.eval_baselines = tuple(self.eval_baselines or ())
        if self.eval_baselines and self.env != "NarrowRoad-v0":
            raise TrainError("--eval-baseline applies to --env NarrowRoad-v0 (grid agents compare in "
                             "`narrow-road evaluate`)")
        if self.env == "NarrowRoad-v0":
            try:
                g = preset(self.preset).grid_config()
            except ScenarioConfigError as e:
                raise TrainError(f"--preset: {e}") from e
            self.n, self.bays, self.max_steps = g.n, g.bays, g.max_steps
        return self

    @property
    def grid(self) -> GridConfig:
        return GridConfig(n=self.n, bays=tuple(self.bays) if self.bays else None, max_steps=self.max_steps)

    def env_config(self) -> dict:
        d = {"n": self.n, "bays": list(self.bays) if self.bays else None, "max_steps": self.max_steps,
             "obs_type": self.obs_type, "beta": self.beta,
             "humans": self.humans, "agents": self.agents}
        if self.env == "HumanSide-v0":
            d.update(anchor=self.anchor, anchor_weight=self.anchor_weight, init_anchor=self.init_anchor,
                     anchor_kl=self.anchor_kl)
        if self.env == "NarrowRoad-v0":
            d.update(preset=self.preset, driver=self.driver, wrapper="narrow_road.rl.narrow_env.PilotDecisionEnv",
                     decisions="the scenario GridPilot's decision epochs; observation = the abstraction's cells")
        return d

    def env_kwargs(self) -> dict:
        """Keyword arguments of ``gymnasium.make(registered id, **kwargs)`` giving the training env (paths
        relative to the folder the training ran in, the repository root for shipped policies)."""
        if self.env == "GridRoad-v0":
            return {"config": {"n": self.n, "bays": list(self.bays) if self.bays else None,
                               "max_steps": self.max_steps, "obs_type": self.obs_type, "beta": self.beta,
                               "humans": self.humans}}
        if self.env == "HumanSide-v0":
            return {"config": {"n": self.n, "bays": list(self.bays) if self.bays else None,
                               "max_steps": self.max_steps, "beta": self.beta, "agents": self.agents,
                               "anchor": self.anchor, "anchor_weight": self.anchor_weight}}
        return {"config": {"preset": self.preset, "driver": self.driver, "beta": self.beta}}

    def load_fields(self) -> dict:
        """What a manifest says about loading: the registered env id, the gym.make kwargs and the class
        whose ``load`` reads model.zip."""
        return {"env_id": REGISTERED_IDS[self.env], "env_kwargs": self.env_kwargs(),
                "algorithm_class": ALGO_CLASSES[self.algo]}

    def objective(self) -> str:
        """The training reward in words (for the manifest)."""
        if self.env == "HumanSide-v0":
            base = ("the human's own game score (the study's human reward: -1 per step, +30 on arrival, "
                    "-100 collision)" if self.beta == 1.0 else
                    f"{self.beta} * human score + {1 - self.beta:g} * agent score (game units)")
            if self.anchor_weight and self.anchor_kl:
                base += (f" + {self.anchor_weight:g} * (log p_anchor(move | state) - log pi(move | state)) "
                         f"(sampled, i.e. -{self.anchor_weight:g} * KL(pi || anchor) per step: the optimum is "
                         f"pi ~ p_anchor * exp(Q / {self.anchor_weight:g})), anchor = {self.anchor} (a model of "
                         f"the study's human moves; probability floored at 1e-6)")
            elif self.anchor_weight:
                base += (f" + {self.anchor_weight:g} * log p_anchor(move | state), anchor = {self.anchor} "
                         f"(a model of the study's human moves; probability floored at 1e-6)")
            if self.init_anchor:
                base += "; the policy starts as the anchor (distilled over every human-side state)"
            return base + f", against the agents {self.agents or 'of the study'}"
        who = "the ego's" if self.env == "NarrowRoad-v0" else "the agent's"
        base = f"{who} own score" if self.beta == 1.0 else f"{self.beta} * own score + {1 - self.beta:g} * other's score"
        vs = f"the {self.driver} driver on {self.preset}" if self.env == "NarrowRoad-v0" else f"humans {self.humans}"
        return f"{base} (game units), against {vs}"


def _versions() -> dict:
    import gymnasium  # gymnasium is heavy to import: loaded only when used
    import stable_baselines3  # stable-baselines3 is heavy to import: loaded only when used
    import torch  # torch is heavy to import: loaded only when used
    v = {"narrow_road": narrow_road.__version__, "stable_baselines3": stable_baselines3.__version__,
         "torch": torch.__version__, "gymnasium": gymnasium.__version__, "numpy": np.__version__,
         "python": platform.python_version()}
    try:
        import sb3_contrib  # sb3-contrib is heavy to import: loaded only when used
        v["sb3_contrib"] = sb3_contrib.__version__
    except ImportError:  # pragma: no cover
        pass
    return v


def code_version() -> dict:
    """The git commit of the source tree and whether the scenario / rl code differs from it (the
    continuous scenario is edited by others: a manifest says which code trained and evaluated it)."""
    import subprocess
    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                              timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "narrow_road/scenario", "narrow_road/rl"],
                               cwd=root, capture_output=True, text=True, timeout=10).stdout.split("\n")
    except (OSError, subprocess.SubprocessError):
        return {"commit": None}
    return {"commit": head or None, "dirty": sorted(ln[3:] for ln in dirty if ln.strip())}


def make_env_fn(tc: TrainConfig, rank: int = 0, log_dir: Path | None = None, append: bool = False):
    """A thunk building one (Monitor-wrapped) env of the training config; with ``log_dir`` the Monitor
    writes its episodes to ``log_dir/monitor-<rank>.monitor.csv``."""
    def thunk():
        from stable_baselines3.common.monitor import Monitor  # stable-baselines3 is heavy to import: loaded only when used
        if tc.env == "GridRoad-v0":
            env = GridRoadEnv(cfg=tc.grid, humans=tc.humans, beta=tc.beta, obs_type=tc.obs_type)
        elif tc.env == "HumanSide-v0":
            env = HumanSideEnv(cfg=tc.grid, agents=tc.agents, beta=tc.beta, anchor=tc.anchor,
                               anchor_weight=tc.anchor_weight)
        else:
            env = PilotDecisionEnv(preset=tc.preset, driver=tc.driver, beta=tc.beta)
        return Monitor(env, filename=None if log_dir is None else str(Path(log_dir) / f"monitor-{rank}"),
                       override_existing=not append)
    return thunk


def make_vec_env(tc: TrainConfig, batched: bool | None = None, log_dir: Path | None = None,
                 append: bool = False):
    """The training VecEnv.  NarrowRoad-v0 (the pilot-epoch decision env) runs as its native vector env
    (:func:`narrow_road.rl.vec.sb3_vec_env`): on the scalar fast path up to
    :func:`~narrow_road.rl.narrow_vector.decision_fast_max_envs` envs (192 with a scripted driver, 768 with
    a grid driver: where each measured faster), on the batched numpy scene above
    (``batched=True`` / ``False`` forces one) - the highway-env env's observations, rewards and episodes
    either way (tests/test_scenario_batched_vector.py, tests/test_scenario_fast.py).
    Other envs: a DummyVecEnv.  With ``log_dir`` every episode goes to SB3 monitor files there (``append``:
    continue them)."""
    from stable_baselines3.common.vec_env import DummyVecEnv  # stable_baselines3 is heavy to import: loaded only when used
    if tc.env == "NarrowRoad-v0":
        from narrow_road.rl.vec import sb3_vec_env  # loads stable-baselines3 (heavy): only when training
        engine = "auto" if batched is None else ("batched" if batched else "fast")
        venv = sb3_vec_env(tc.n_envs, preset=tc.preset, driver=tc.driver, beta=tc.beta, engine=engine,
                           monitor=log_dir is None)
        if log_dir is not None:
            from stable_baselines3.common.vec_env import VecMonitor  # stable_baselines3 is heavy to import: loaded only when used
            mon = Path(log_dir) / "monitor-vec.monitor.csv"
            if append and mon.is_file():        # VecMonitor starts its file anew: keep the earlier episodes
                mon.replace(Path(log_dir) / "monitor-vec-before-resume.monitor.csv")
            venv = VecMonitor(venv, filename=str(Path(log_dir) / "monitor-vec"))
        venv.seed(tc.seed)
        return venv
    venv = DummyVecEnv([make_env_fn(tc, i, log_dir, append) for i in range(tc.n_envs)])
    venv.seed(tc.seed)
    return venv


def _rich_progress_callback(total: int, start: int, label: str):
    from stable_baselines3.common.callbacks import BaseCallback  # stable-baselines3 is heavy to import: loaded only when used

    class RichProgress(BaseCallback):
        def _on_training_start(self):
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,  # ~20 ms: when shown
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


CHECKPOINT_INDEX = "index.json"


def _checkpoint_callback(folder: Path, every: int, algo: str):
    """Every ``every`` calls: ``checkpoints/ckpt_<N>_steps.zip`` (SB3's archive, loaded back without
    unpickling, see :mod:`narrow_road.rl.safe_load`), for DQN the replay buffer as
    ``ckpt_replay_buffer_<N>_steps.npz`` (plain arrays, no pickle), and ``checkpoints/index.json`` with
    the SHA-256 of each file written - ``--resume`` loads only files that match it."""
    from stable_baselines3.common.callbacks import BaseCallback  # stable_baselines3 is heavy to import: loaded only when used

    ck = folder / "checkpoints"

    class SafeCheckpoint(BaseCallback):
        def _on_step(self):
            if self.n_calls % every:
                return True
            ck.mkdir(parents=True, exist_ok=True)
            steps = int(self.model.num_timesteps)
            written = {}
            zp = ck / f"ckpt_{steps}_steps.zip"
            self.model.save(str(zp))
            written[zp.name] = sha256_file(zp)
            if algo == "dqn" and getattr(self.model, "replay_buffer", None) is not None:
                rp = ck / f"ckpt_replay_buffer_{steps}_steps.npz"
                save_replay_buffer(self.model.replay_buffer, rp)
                written[rp.name] = sha256_file(rp)
            index = _read_index(ck)
            index.update(written)
            _write(ck / CHECKPOINT_INDEX, json.dumps({"sha256": index}, indent=2) + "\n")
            return True

    return SafeCheckpoint()


def _write(path: Path, text: str) -> None:
    write_atomic(path, text)


def _read_index(ck: Path) -> dict:
    """{file name: sha256} of the checkpoints this toolkit wrote ({} when absent or unreadable)."""
    try:
        d = json.loads((ck / CHECKPOINT_INDEX).read_text(encoding="utf-8"))
        idx = d.get("sha256") if isinstance(d, dict) else None
        return {k: v for k, v in idx.items() if isinstance(k, str) and isinstance(v, str)} if isinstance(
            idx, dict) else {}
    except (OSError, ValueError, RecursionError):
        return {}


_RB_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def save_replay_buffer(rb, path: Path) -> None:
    """A replay buffer's arrays and position as a plain .npz (no pickle; read back with
    :func:`load_replay_buffer`)."""
    arrays = {k: getattr(rb, k) for k in _RB_FIELDS if isinstance(getattr(rb, k, None), np.ndarray)}
    with atomic_writer(path, "wb") as f:
        np.savez(f, pos=np.int64(rb.pos), full=np.bool_(rb.full), **arrays)


def load_replay_buffer(rb, path: Path) -> None:
    """Fill ``rb`` (a fresh buffer of the same shape) from a .npz written by :func:`save_replay_buffer`;
    ``allow_pickle=False``, every array checked against the buffer's own shape and dtype."""
    with np.load(path, allow_pickle=False) as z:
        for k in _RB_FIELDS:
            cur = getattr(rb, k, None)
            if not isinstance(cur, np.ndarray):
                continue
            if k not in z or z[k].shape != cur.shape or z[k].dtype != cur.dtype:
                raise TrainError(f"{path}: replay buffer field {k} does not match this model's buffer")
            setattr(rb, k, z[k].copy())
        pos, full = int(z["pos"]), bool(z["full"])
    if not 0 <= pos <= rb.buffer_size:
        raise TrainError(f"{path}: replay buffer position {pos} out of range")
    rb.pos, rb.full = pos, full


def latest_checkpoint(folder: Path) -> tuple[Path | None, int]:
    """Newest resumable model under ``folder``: checkpoints/ckpt_<N>_steps.zip listed (with a matching
    digest) in checkpoints/index.json, or model.zip (steps from the manifest).  Returns (path, steps) or
    (None, 0).  Checkpoints this toolkit did not record (older ones, or files put there by hand) are
    never loaded."""
    best, steps = None, 0
    ck = folder / "checkpoints"
    if ck.is_dir():
        index = _read_index(ck)
        for p in ck.glob("ckpt_*_steps.zip"):
            m = re.match(r"ckpt_(\d+)_steps\.zip", p.name)
            if m and int(m.group(1)) > steps and index.get(p.name) == sha256_file(p):
                best, steps = p, int(m.group(1))
    if (folder / "model.zip").is_file() and (folder / "manifest.json").is_file():
        try:
            done = int(json.loads((folder / "manifest.json").read_text()).get("steps", 0))
        except (OSError, ValueError, TypeError, AttributeError, RecursionError) as e:
            raise TrainError(f"{folder}/manifest.json is unreadable ({e}); cannot resume") from None
        if done >= steps:
            best, steps = folder / "model.zip", done
    return best, steps


def _load_checkpoint(ckpt: Path, tc: "TrainConfig", venv):
    """Load a checkpoint or the saved model.zip without unpickling, verified against the digest recorded
    for it (index.json / the manifest); DQN's replay buffer from its .npz when one was recorded."""
    try:
        if ckpt.name == "model.zip":
            man = read_manifest_file(ckpt.parent)
        else:
            man = {"sha256": _read_index(ckpt.parent)}
        man = {**man, "hyperparameters": {**HYPERPARAMS[tc.algo], **tc.hyperparams}}
        model = load_model(ckpt, tc.algo, man, where=str(ckpt.parent), env=venv)
    except UnsafeFileError as e:
        raise TrainError(f"cannot resume: {e}") from None
    rb = ckpt.parent / ckpt.name.replace("ckpt_", "ckpt_replay_buffer_").replace(".zip", ".npz")
    if tc.algo == "dqn" and ckpt.name != "model.zip" and rb.is_file():
        if _read_index(ckpt.parent).get(rb.name) != sha256_file(rb):
            raise TrainError(f"cannot resume: {rb} does not match checkpoints/index.json")
        load_replay_buffer(model.replay_buffer, rb)
    return model


def evaluate_model(policy: SB3Policy, tc: TrainConfig) -> dict | None:
    """Evaluation scores for the manifest: the policy against the training population (agent side) or
    against the training agents (human side), with the engine's CIs."""
    if tc.env == "NarrowRoad-v0":
        return evaluate_drive(policy, tc.driver, tc.preset, tc.eval_episodes, tc.eval_seed)
    if tc.env == "GridRoad-v0":
        humans, hname = resolve_humans(tc.humans, tc.grid)
        return evaluate(tc.grid, policy, humans, tc.eval_episodes, tc.eval_seed,
                        agent_name=policy.name, humans_name=hname)
    agents, aname = resolve_agents(tc.agents, tc.grid)
    return evaluate(tc.grid, agents, policy, tc.eval_episodes, tc.eval_seed,
                    agent_name=aname, humans_name=policy.name)


def _kl_callback(weight: float):
    """Subtract ``weight * log pi(a_t | s_t)`` (the rollout's own log-probabilities) from the rewards and
    recompute returns and advantages: with the env's ``weight * log p_anchor`` bonus, the per-step reward
    becomes ``r - weight * log(pi / p_anchor)`` (KL-regularised RL towards the anchor)."""
    from stable_baselines3.common.callbacks import BaseCallback  # stable-baselines3 is heavy to import: loaded only when used

    class KLToAnchor(BaseCallback):
        def _on_step(self):
            return True

        def _on_rollout_end(self):
            import torch  # torch is heavy to import: loaded only when used
            from stable_baselines3.common.utils import obs_as_tensor  # stable-baselines3 is heavy to import: loaded only when used
            m = self.model
            buf = m.rollout_buffer
            buf.rewards -= weight * buf.log_probs
            with torch.no_grad():
                v = m.policy.predict_values(obs_as_tensor(m._last_obs, m.device))
            buf.compute_returns_and_advantage(last_values=v, dones=m._last_episode_starts)

    return KLToAnchor()


def distil_anchor(model, algo: str, anchor, cfg: GridConfig, epochs: int = 400, lr: float = 3e-3) -> dict:
    """Fit the policy head of a fresh SB3 model to ``anchor``'s move probabilities on every human-side
    state with both players on distinct existing cells (cross-entropy, Adam, full batch): an RL start
    that already moves like the anchor.  Returns {"states", "epochs", "cross_entropy", "anchor_entropy"}."""
    import torch  # torch is heavy to import: loaded only when used
    a, h, ap, hp = decode_index(cfg, np.arange(n_states(cfg, velocity=True)), velocity=True)
    ok = cfg.exists[a] & cfg.exists[h] & (a != h)
    a, h, ap, hp = a[ok], h[ok], ap[ok], hp[ok]
    obs = Observation(cfg, HUMAN, h, a, hp, ap, np.zeros(len(a), np.int64), np.ones(len(a), bool))
    anchor.reset(cfg, HUMAN, len(a), np.random.default_rng(0))
    target = np.asarray(anchor.action_probs(obs), float)
    legal = obs.legal
    x, _ = model.policy.obs_to_tensor(observation_batch(obs))
    tt = torch.tensor(target, dtype=torch.float32)
    mask = torch.tensor(legal)
    params = [p for n, p in model.policy.named_parameters() if not n.startswith(("value_net", "mlp_extractor.value_net"))]
    opt = torch.optim.Adam(params, lr=lr)
    for _ in range(int(epochs)):
        opt.zero_grad()
        kw = {"action_masks": legal} if algo == "maskable-ppo" else {}
        logits = model.policy.get_distribution(x, **kw).distribution.logits
        logp = torch.log_softmax(logits.masked_fill(~mask, -1e9), dim=1) if algo != "maskable-ppo" else logits
        # also push the illegal moves' mass to zero for the unmasked policy
        loss = -(tt * logp.masked_fill(~mask, 0.0)).sum(1).mean()
        if algo != "maskable-ppo":
            loss = loss - torch.log(torch.softmax(logits, 1).masked_fill(~mask, 0.0).sum(1)).mean()
        loss.backward()
        opt.step()
    ent = float(-(target * np.log(np.where(target > 0, target, 1.0))).sum(1).mean())
    return {"states": int(len(a)), "epochs": int(epochs), "cross_entropy": float(loss.item()), "anchor_entropy": ent}


def evaluate_drive(agent, driver: str, preset: str, episodes: int, seed: int) -> dict:
    """``scenario.evaluate.drive`` of one agent (Policy or SPEC) on seeds ``seed .. seed + episodes - 1``,
    summarised (rates with Wilson CIs, means with Student-t CIs)."""
    rows = drive(agent, driver, preset, episodes, seed)
    out = summarise(rows)
    out.update(agent=agent if isinstance(agent, str) else getattr(agent, "name", "agent"), driver=driver,
               preset=preset, seed=int(seed), engine="narrow_road.scenario.evaluate.drive")
    return out


def reproduce_command(tc: TrainConfig) -> str:
    parts = ["narrow-road", "train", "--algo", tc.algo, "--env", tc.env, "--steps", str(tc.steps),
             "--seed", str(tc.seed), "--name", tc.name]
    if tc.humans:
        parts += ["--humans", tc.humans]
    for a in (tc.agents or "").split(","):
        if a.strip():
            parts += ["--agent", a.strip()]
    if tc.beta != 1.0:
        parts += ["--beta", repr(tc.beta)]
    if tc.n != 6:
        parts += ["--n", str(tc.n)]
    if tc.n_envs != 4:
        parts += ["--n-envs", str(tc.n_envs)]
    if tc.anchor:
        parts += ["--anchor", tc.anchor, "--anchor-weight", f"{tc.anchor_weight:g}"]
    if tc.init_anchor:
        parts += ["--init-anchor"]
    if tc.anchor_kl:
        parts += ["--anchor-kl"]
    if tc.env == "NarrowRoad-v0":
        parts += ["--preset", tc.preset, "--humans", tc.driver]
    if tc.play != "greedy":
        parts += ["--play", tc.play]
    if tc.eval_episodes != 2000:
        parts += ["--eval-episodes", str(tc.eval_episodes)]
    if tc.eval_seed != 12345:
        parts += ["--eval-seed", str(tc.eval_seed)]
    for b in tc.eval_baselines:
        parts += ["--eval-baseline", b]
    for k, v in sorted(tc.hyperparams.items()):
        parts += ["--hp", f"{k}={json.dumps(v, separators=(',', ':'))}"]
    return " ".join(parts)


def train(tc: TrainConfig, *, resume: bool = False, progress: bool = True, keep_checkpoints: bool = False,
          log=print, return_model: bool = False):
    """Train per ``tc`` and write ``<out_dir>/<name>/{model.zip,manifest.json}``; returns the manifest
    (and the in-memory SB3 model with ``return_model=True``)."""
    tc.validate()
    if tc.env == "GridRoad-v0":
        tc.humans = resolve_humans(tc.humans, tc.grid)[1]  # record the population actually used
    set_torch_threads(1)
    from stable_baselines3.common.callbacks import CallbackList  # stable_baselines3 is heavy to import: loaded only when used
    from stable_baselines3.common.utils import set_random_seed  # stable_baselines3 is heavy to import: loaded only when used

    code = code_version()          # the code this process imports (others may edit it meanwhile)
    folder = Path(tc.out_dir) / tc.name
    if folder.exists() and not resume and (folder / "model.zip").exists():
        raise TrainError(f"{folder} already holds a trained model; pass --resume to continue it or pick "
                         f"another --name")
    folder.mkdir(parents=True, exist_ok=True)
    cls = algo_class(tc.algo)
    logs = folder / "logs"
    logs.mkdir(exist_ok=True)
    venv = make_vec_env(tc, log_dir=logs, append=resume)
    set_random_seed(tc.seed)
    start_steps = 0
    init_info = None
    ckpt, ck_steps = latest_checkpoint(folder) if resume else (None, 0)
    if ckpt is not None:
        model = _load_checkpoint(ckpt, tc, venv)
        start_steps = model.num_timesteps
        log(f"resuming {tc.name} from {ckpt} at {start_steps} steps")
    else:
        hp = copy.deepcopy({**HYPERPARAMS[tc.algo], **tc.hyperparams})   # SB3 (A2C) edits policy_kwargs in place
        from narrow_road.rl.onehot import train_policy  # loads stable-baselines3 (heavy): only when training
        # MlpPolicy's network and numbers; a MultiDiscrete observation's one-hot built by one scatter
        model = cls(train_policy(tc.algo, venv.observation_space), venv, seed=tc.seed, device="cpu", verbose=0, **hp)
        if tc.init_anchor:
            init_info = distil_anchor(model, tc.algo, resolve_anchor(tc.anchor, tc.grid)[0], tc.grid)
            log(f"policy initialised from the anchor: {init_info}")
    from stable_baselines3.common.logger import configure as configure_logger  # stable_baselines3 is heavy to import: loaded only when used
    model.set_logger(configure_logger(str(logs), ["csv"]))     # logs/progress.csv (SB3's training stats)
    remaining = tc.steps - start_steps
    t0 = time.perf_counter()
    if remaining > 0:
        every = max(tc.checkpoint_every // tc.n_envs, 1)
        cbs = [_checkpoint_callback(folder, every, tc.algo)]
        if tc.anchor_kl:
            cbs.append(_kl_callback(tc.anchor_weight))
        if progress:
            cbs.append(_rich_progress_callback(tc.steps, start_steps, f"{tc.algo} {tc.name}"))
        model.learn(total_timesteps=remaining, callback=CallbackList(cbs), reset_num_timesteps=(ckpt is None),
                    progress_bar=False)
    wall = time.perf_counter() - t0
    tmp = folder / ".model.tmp.zip"
    model.save(str(tmp))
    tmp.replace(folder / "model.zip")
    side = 1 if tc.env == "HumanSide-v0" else 0
    policy = SB3Policy(model, tc.algo, side=side, obs_type=tc.obs_type, name=f"sb3:{tc.name}", cfg=tc.grid,
                       deterministic=(tc.play == "greedy"))
    evaluation = evaluate_model(policy, tc)
    anchor_meta = None
    if tc.anchor:
        anchor_meta = getattr(resolve_anchor(tc.anchor, tc.grid)[0], "meta", {}).get("held_out")
    baselines = {}
    for b in tc.eval_baselines:
        baselines[b] = evaluate_drive(b, tc.driver, tc.preset, tc.eval_episodes, tc.eval_seed)
    prev = {}
    if resume and (folder / "manifest.json").is_file():
        prev = json.loads((folder / "manifest.json").read_text())
    population = None
    if tc.env == "GridRoad-v0":
        population = resolve_humans(tc.humans, tc.grid)[1]
    elif tc.env == "HumanSide-v0":
        population = "agents " + resolve_agents(tc.agents, tc.grid)[1]
    elif tc.env == "NarrowRoad-v0":
        population = f"driver {tc.driver} ({tc.preset})"
    load = tc.load_fields()
    manifest = {
        "kind": "sb3-policy", "name": tc.name, "algorithm": tc.algo, "algorithm_class": load["algorithm_class"],
        "env_id": load["env_id"], "env_kwargs": load["env_kwargs"], "env_config": tc.env_config(),
        "side": "human" if side == 1 else "agent",
        "population": population,
        "beta": tc.beta, "objective": tc.objective(), "play": tc.play, "seed": tc.seed,
        "steps": int(model.num_timesteps), "requested_steps": int(tc.steps), "n_envs": tc.n_envs,
        "hyperparameters": json.loads(json.dumps({**HYPERPARAMS[tc.algo], **tc.hyperparams})),
        "evaluation": evaluation,
        **({"baselines_same_seeds": baselines} if baselines else {}),
        **({"anchor_held_out": anchor_meta,
            "anchor_reproduce": (f"narrow-road bc --exclude-fold {anchor_meta['fold']} --folds {anchor_meta['k']} "
                                 f"--seed {anchor_meta['seed']} --out {tc.anchor[3:]} --force")
            if tc.anchor.startswith("bc:") else None} if anchor_meta else {}),
        **({"init_from_anchor": init_info or prev.get("init_from_anchor")}
           if (init_info or prev.get("init_from_anchor")) else {}),
        "train_seconds": round(wall + float(prev.get("train_seconds", 0.0)) * (ckpt is not None), 2),
        "versions": _versions(), "code": code, "reproduce": reproduce_command(tc),
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        # what the loader verifies before loading (model.zip, and any other file an earlier manifest listed)
        "sha256": {name: sha256_file(folder / name)
                   for name in ["model.zip"] + sorted(set(prev.get("sha256") or {}) - {"model.zip"})
                   if (folder / name).is_file()},
    }
    curve = learning_curve(logs, folder / "learning-curve.png", title=f"{tc.algo} {tc.name}")
    manifest["logs"] = {"monitor": sorted(p.name for p in logs.glob("monitor-*.monitor.csv")),
                        "progress": "progress.csv" if (logs / "progress.csv").is_file() else None,
                        "learning_curve": curve.name if curve else None}
    write_atomic(folder / "manifest.json", json.dumps(manifest, indent=2) + "\n")
    if not keep_checkpoints and (folder / "checkpoints").is_dir():
        shutil.rmtree(folder / "checkpoints")
    venv.close()
    return (manifest, model) if return_model else manifest


def read_monitor(logs: Path) -> tuple[np.ndarray, np.ndarray]:
    """(timesteps at each finished episode, episode returns) from SB3's monitor files in ``logs``, the
    episodes of all envs ordered by wall time; timesteps count every env's steps."""
    rows = []
    for f in sorted(Path(logs).glob("monitor-*.monitor.csv")):
        lines = f.read_text().splitlines()
        for ln in lines[2:]:                      # a JSON header line, then "r,l,t"
            parts = ln.split(",")
            if len(parts) >= 3:
                try:
                    rows.append((float(parts[2]), float(parts[0]), int(float(parts[1]))))
                except ValueError:
                    continue
    rows.sort()
    if not rows:
        return np.zeros(0), np.zeros(0)
    t = np.cumsum([r[2] for r in rows])
    return t.astype(float), np.array([r[1] for r in rows])


def learning_curve(logs: Path, out: Path, title: str = "", window: int = 100) -> Path | None:
    """Plot the episode return against training steps (each episode, and a rolling mean of ``window``)
    into ``out``; None when no episode finished."""
    steps, ret = read_monitor(logs)
    if len(ret) == 0:
        return None
    import matplotlib  # matplotlib is heavy to import: loaded only when used
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # matplotlib is heavy to import: loaded only when used
    w = max(1, min(window, len(ret) // 5 or 1))
    mean = np.convolve(ret, np.ones(w) / w, mode="valid")
    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=110)
    ax.plot(steps, ret, ".", ms=2, alpha=0.25, color="tab:blue", label="episode return")
    ax.plot(steps[w - 1:], mean, color="tab:red", lw=1.8, label=f"rolling mean ({w} episodes)")
    ax.set_xlabel("training steps (all envs)")
    ax.set_ylabel("episode return [game units]")
    ax.set_title(title or "learning curve")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    tmp = out.with_name(f".{out.name}.tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(out)
    return out


def config_from_manifest(man: dict, out_dir: str = "policies") -> TrainConfig:
    """The TrainConfig a manifest was written from (enough to re-evaluate it)."""
    e = man.get("env_config") or {}
    steps = man.get("requested_steps")
    if steps is None:  # older manifests: the --steps of the reproduce command, else the steps done
        m = re.search(r"--steps (\d+)", man.get("reproduce", ""))
        steps = int(m.group(1)) if m else int(man["steps"])
    return TrainConfig(algo=man["algorithm"], env=man["env_id"].split("/")[-1], humans=e.get("humans"),
                       agents=e.get("agents"), steps=int(steps), seed=int(man["seed"]), name=man["name"],
                       beta=float(man.get("beta", 1.0)), n=int(e.get("n", 6)),
                       bays=tuple(e["bays"]) if e.get("bays") else None, max_steps=int(e.get("max_steps", 50)),
                       obs_type=e.get("obs_type", "cells"), n_envs=int(man.get("n_envs", 4)),
                       eval_episodes=int(man["evaluation"]["episodes"]),
                       eval_seed=int(man["evaluation"]["seed"]), out_dir=out_dir, anchor=e.get("anchor"),
                       anchor_weight=float(e.get("anchor_weight", 0.0)), init_anchor=bool(e.get("init_anchor")),
                       anchor_kl=bool(e.get("anchor_kl")), preset=e.get("preset", "passing-place"),
                       driver=e.get("driver", "mixed"), play=man.get("play", "greedy"),
                       eval_baselines=tuple(man.get("baselines_same_seeds", {}) or ()),
                       hyperparams={k: v for k, v in (man.get("hyperparameters") or {}).items()
                                    if json.loads(json.dumps(HYPERPARAMS[man["algorithm"]].get(k))) != v})


def reevaluate(folder, log=print) -> dict:
    """Re-run a trained policy's manifest evaluation (and same-seed baselines) with the code as it is now
    - for policies whose environment (the continuous scenario) changed after training - and rewrite the
    manifest; the training fields stay, ``evaluated_code`` records the code of the new numbers and
    ``evaluation_at_training`` keeps the old ones."""
    folder = Path(folder)
    man = read_manifest(folder)
    tc = config_from_manifest(man, str(folder.parent)).validate()
    set_torch_threads(1)
    pol = load_sb3_policy(folder, tc.grid)
    ev = evaluate_model(pol, tc)
    base = {b: evaluate_drive(b, tc.driver, tc.preset, tc.eval_episodes, tc.eval_seed) for b in tc.eval_baselines}
    if "evaluation_at_training" not in man:
        man["evaluation_at_training"] = {"evaluation": man["evaluation"],
                                         "baselines_same_seeds": man.get("baselines_same_seeds"),
                                         "code": man.get("code")}
    man["evaluation"] = ev
    if base:
        man["baselines_same_seeds"] = base
    man["evaluated_code"] = code_version()
    man["evaluated"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    write_atomic(folder / "manifest.json", json.dumps(man, indent=2) + "\n")
    log(f"re-evaluated {folder}")
    return man


def sweep_train_cell(cell: dict, cfg: GridConfig):
    """A ``kind = "train"`` sweep cell (:mod:`narrow_road.experiments.sweep`): train (resumably) and return
    (the trained Policy on the agent's side, its manifest)."""
    tc = TrainConfig(algo=cell["algo"], env=cell["env"], humans=cell["population"], steps=cell["steps"],
                     seed=cell["seed"], name=cell["id"], beta=cell["beta"], n=cfg.n, bays=cfg.bays,
                     max_steps=cfg.max_steps, n_envs=cell["n_envs"], eval_episodes=cell["episodes"],
                     eval_seed=cell["eval_seed"], out_dir=cell["policies_dir"],
                     hyperparams=dict(cell["hyperparams"]))
    manifest, model = train(tc, resume=True, progress=False, log=lambda *a: None, return_model=True)
    return SB3Policy(model, tc.algo, side=0, obs_type=tc.obs_type, name=f"sb3:{tc.name}", cfg=tc.grid), manifest


__all__ = ["TrainConfig", "TrainError", "train", "sweep_train_cell", "HYPERPARAMS", "ENV_IDS", "REGISTERED_IDS",
           "latest_checkpoint", "make_vec_env", "evaluate_drive", "reevaluate", "learning_curve", "read_monitor",
           "config_from_manifest", "code_version", "distil_anchor"]
