"""The paper's human model: Laplace's rule of succession over the human's legal actions.

For a state ``s`` (without velocity: the agent's and the human's cell; with velocity: also both
previous cells, ``NONE`` - the study's ``a-9`` - before the first move) the model says

    P(a | s) = (count(a, s) + 1) / (n_s + |A_s|)        for a in A_s, the human's legal actions,

with ``n_s`` the number of human moves seen in ``s``.  A state never seen is uniform over ``A_s``.
Counts come from the *scored* games of a :class:`~narrow_road.data.records.Dataset`, optionally only
those played against some agents (``behaviors``).  Counts are kept in a dense numpy array indexed by
:func:`narrow_road.grid.states.state_index` when the state space is small (the study's 2 x 6 grid:
24,336 velocity states), else as a sorted array of seen state indices looked up with ``searchsorted``
(a 2 x 30 velocity grid has 13 million states).

:class:`LaplaceModel` is also a :class:`~narrow_road.policy.Policy` for the HUMAN side: ``act`` samples
from :meth:`LaplaceModel.action_probs` with the generator it is given.  It saves to / loads from a
sparse JSON file (only seen states, keys in the study's notation).  :func:`cross_validate` measures
held-out quality k-fold *by game*.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from narrow_road.data import safejson
from narrow_road.files import write_atomic
from narrow_road.data.records import Dataset, GameRecord
from narrow_road.grid.rules import (HUMAN, N_ACTIONS, NONE, GridConfig, STUDY_ACTIONS, cell_name,
                                    parse_action, parse_cell)
from narrow_road.grid.states import decode_index, n_states, state_index
from narrow_road.policy import Observation, Policy, sample_legal

FORMAT = "narrow-road/laplace-model"
_DENSE_LIMIT = 2_000_000  # states; above this the counts are stored sparsely


class ModelError(ValueError):
    """A model that cannot be built, loaded or used as asked; the message says what and where."""


def game_states(g: GameRecord) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(agent, human, agent_prev, human_prev) cells before each move of a game (prev NONE at move 0)."""
    a = np.asarray(g.agent_cells, dtype=np.int64)
    h = np.asarray(g.human_cells, dtype=np.int64)
    ap = np.concatenate([[NONE], a[:-1]]) if len(a) else a.copy()
    hp = np.concatenate([[NONE], h[:-1]]) if len(h) else h.copy()
    return a, h, ap, hp


def _dataset_moves(cfg: GridConfig, games: list[GameRecord]):
    """Concatenated states and human actions of the given games, checked against ``cfg``."""
    parts = []
    for g in games:
        if g.n != cfg.n or (tuple(g.bays) if g.bays is not None else None) != cfg.bays:
            raise ModelError(f"game {g.game_id}: grid n={g.n} bays={g.bays} does not match the model's "
                             f"n={cfg.n} bays={cfg.bays}")
        if g.steps == 0:
            continue
        a, h, ap, hp = game_states(g)
        act = np.asarray(g.human_actions, dtype=np.int64)
        if len(act) != len(h):
            raise ModelError(f"game {g.game_id}: {len(h)} human cells but {len(act)} human actions")
        parts.append((a, h, ap, hp, act))
    if not parts:
        e = np.zeros(0, np.int64)
        return e, e, e, e, e
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(5))


@dataclass
class LogLikelihood:
    """Quality of a model on a dataset's human moves: total and mean log-likelihood (natural log),
    accuracy (how often the most likely action - ties to the lowest action code - was the one taken)."""

    total: float
    mean: float
    accuracy: float
    moves: int
    games: int


class LaplaceModel(Policy):
    """Laplace-rule human model (see module doc).  Build with :meth:`fit`, :meth:`uniform` or :meth:`load`."""

    def __init__(self, cfg: GridConfig, velocity: bool = True, keys=None, counts=None, *,
                 behaviors: list[str] | None = None, games: int = 0, name: str | None = None):
        self.model_cfg = cfg
        self.velocity = bool(velocity)
        keys = np.zeros(0, np.int64) if keys is None else np.asarray(keys, dtype=np.int64)
        counts = np.zeros((0, N_ACTIONS), np.int64) if counts is None else np.asarray(counts, dtype=np.int64)
        order = np.argsort(keys, kind="stable")
        self._keys, self._counts = keys[order], counts[order]
        if len(np.unique(self._keys)) != len(self._keys):
            raise ModelError("LaplaceModel: repeated state keys")
        self.behaviors = list(behaviors) if behaviors else None
        self.games = int(games)
        self.name = name or ("laplace-vel" if self.velocity else "laplace")
        self._n_states = n_states(cfg, self.velocity)
        self._dense = None
        if self._n_states <= _DENSE_LIMIT:
            self._dense = np.zeros((self._n_states, N_ACTIONS), np.int64)
            self._dense[self._keys] = self._counts
        # human legal mask per cell, as float, for the formula
        self._legal = cfg.legal[HUMAN].astype(np.float64)

    # ---- construction --------------------------------------------------------------------
    @classmethod
    def uniform(cls, cfg: GridConfig, velocity: bool = True) -> "LaplaceModel":
        """A model fitted on no data: uniform over the human's legal actions everywhere."""
        return cls(cfg, velocity, name="uniform")

    @classmethod
    def fit(cls, dataset: Dataset, velocity: bool = True, behaviors=None,
            cfg: GridConfig | None = None) -> "LaplaceModel":
        """Count the human's moves in the scored games of ``dataset`` (only those against ``behaviors``
        if given).  ``cfg`` defaults to the grid of the first game (the study's 2 x 6 if empty)."""
        games = [g for g in dataset.games if g.scored]
        if behaviors:
            behaviors = [behaviors] if isinstance(behaviors, str) else list(behaviors)
            known = {g.behavior for g in games}
            unknown = [b for b in behaviors if b not in known]
            if unknown:
                raise ModelError(f"no scored games against {unknown} (behaviors in the data: {sorted(k for k in known if k)})")
            games = [g for g in games if g.behavior in set(behaviors)]
        if cfg is None:
            cfg = games[0].cfg if games else GridConfig()
        a, h, ap, hp, act = _dataset_moves(cfg, games)
        if len(act):
            bad = ~cfg.legal[HUMAN, h, np.clip(act, 0, N_ACTIONS - 1)] | (act < 0) | (act >= N_ACTIONS)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise ModelError(f"illegal human action code {int(act[i])} from {cell_name(cfg, int(h[i]))} in the data")
        idx = state_index(cfg, a, h, ap, hp, velocity=velocity)
        keys, inv = np.unique(idx, return_inverse=True)
        counts = np.zeros((len(keys), N_ACTIONS), np.int64)
        np.add.at(counts, (inv, act), 1)
        return cls(cfg, velocity, keys, counts, behaviors=behaviors, games=len(games))

    # ---- the formula ---------------------------------------------------------------------
    def counts_at(self, idx) -> np.ndarray:
        """(B, 4) counts of the human's actions in the states with dense indices ``idx``."""
        idx = np.asarray(idx, dtype=np.int64)
        if self._dense is not None:
            return self._dense[idx]
        pos = np.searchsorted(self._keys, idx)
        pos = np.minimum(pos, max(len(self._keys) - 1, 0))
        out = np.zeros((len(idx), N_ACTIONS), np.int64)
        if len(self._keys):
            hit = self._keys[pos] == idx
            out[hit] = self._counts[pos[hit]]
        return out

    def action_probs(self, agent, human=None, agent_prev=None, human_prev=None) -> np.ndarray:
        """(B, 4) P(action | state) of the human.  Call with cell arrays, or with an
        :class:`~narrow_road.policy.Observation` (the Policy interface)."""
        if isinstance(agent, Observation):
            obs = agent
            agent, human, agent_prev, human_prev = obs.agent, obs.human, obs.agent_prev, obs.human_prev
        agent = np.atleast_1d(np.asarray(agent, dtype=np.int64))
        human = np.atleast_1d(np.asarray(human, dtype=np.int64))
        if self.velocity:
            if agent_prev is None or human_prev is None:
                raise ModelError("this model uses velocity: pass agent_prev and human_prev (NONE before the first move)")
            agent_prev = np.broadcast_to(np.asarray(agent_prev, dtype=np.int64), agent.shape)
            human_prev = np.broadcast_to(np.asarray(human_prev, dtype=np.int64), agent.shape)
        idx = state_index(self.model_cfg, agent, human, agent_prev, human_prev, velocity=self.velocity)
        legal = self._legal[human]
        num = (self.counts_at(idx) + 1.0) * legal
        return num / num.sum(axis=1, keepdims=True)

    # ---- Policy interface (human side) -----------------------------------------------------
    def reset(self, cfg: GridConfig, side: int, batch: int, rng: np.random.Generator) -> None:
        if side != HUMAN:
            raise ModelError("a LaplaceModel plays the human side only")
        self._check_cfg(cfg)
        super().reset(cfg, side, batch, rng)

    def act(self, obs: Observation, rng: np.random.Generator) -> np.ndarray:
        if obs.side != HUMAN:
            raise ModelError("a LaplaceModel plays the human side only")
        return sample_legal(obs.legal, self.action_probs(obs), rng)

    def _check_cfg(self, cfg: GridConfig) -> None:
        m = self.model_cfg
        if cfg.n != m.n or cfg.bays != m.bays:
            raise ModelError(f"model fitted on a grid n={m.n} bays={m.bays}, asked about n={cfg.n} bays={cfg.bays}")

    # ---- quality ---------------------------------------------------------------------------
    def log_likelihood(self, dataset: Dataset, behaviors=None) -> LogLikelihood:
        """Log-likelihood and accuracy of the human moves of ``dataset``'s scored games."""
        games = [g for g in dataset.games if g.scored and (not behaviors or g.behavior in set(behaviors))]
        a, h, ap, hp, act = _dataset_moves(self.model_cfg, games)
        if len(act) == 0:
            return LogLikelihood(0.0, float("nan"), float("nan"), 0, len(games))
        p = self.action_probs(a, h, ap, hp)
        pa = p[np.arange(len(act)), act]
        if (pa <= 0).any():
            i = int(np.flatnonzero(pa <= 0)[0])
            raise ModelError(f"move {i}: action {act[i]} is illegal from {cell_name(self.model_cfg, int(h[i]))}")
        total = float(np.log(pa).sum())
        acc = float((p.argmax(axis=1) == act).mean())
        return LogLikelihood(total, total / len(act), acc, int(len(act)), len(games))

    @property
    def seen_states(self) -> int:
        return int((self._counts.sum(axis=1) > 0).sum())

    @property
    def moves(self) -> int:
        return int(self._counts.sum())

    # ---- persistence -----------------------------------------------------------------------
    def _key_name(self, idx: int) -> str:
        cells = [int(x) for x in decode_index(self.model_cfg, idx, velocity=self.velocity)]
        names = [cell_name(self.model_cfg, c) for c in cells]
        return f"{names[0]} {names[1]},{names[2]} {names[3]}" if self.velocity else f"{names[0]} {names[1]}"

    def to_json(self) -> dict:
        counts = {}
        for k, c in zip(self._keys.tolist(), self._counts.tolist()):
            if sum(c):
                counts[self._key_name(k)] = {STUDY_ACTIONS[HUMAN][a]: int(v) for a, v in enumerate(c) if v}
        return {"format": FORMAT, "n": self.model_cfg.n,
                "bays": list(self.model_cfg.bays) if self.model_cfg.bays is not None else None,
                "velocity": self.velocity, "behaviors": self.behaviors, "games": self.games,
                "moves": self.moves, "counts": counts}

    def save(self, path) -> Path:
        return write_atomic(path, json.dumps(self.to_json(), indent=1) + "\n")

    @classmethod
    def from_json(cls, d, where: str = "model") -> "LaplaceModel":
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise ModelError(f"{where}: not a narrow-road Laplace model file (missing \"format\": \"{FORMAT}\")")
        try:
            n, bays = safejson.board_fields(d, where)
            cfg = GridConfig(n=n, bays=bays)
            velocity = d["velocity"]
            counts = d["counts"]
            games = safejson.int_field(d, "games", where, 0, None, 0)
            behaviors = d.get("behaviors")
            if behaviors is not None and not isinstance(behaviors, (list, dict)):
                raise ValueError(f"'behaviors' must be a list or an object, got {behaviors!r:.40}")
        except (KeyError, TypeError, ValueError) as e:
            raise ModelError(f"{where}: bad or missing field ({str(e).removeprefix(where + ': ')})") from None
        if not isinstance(velocity, bool) or not isinstance(counts, dict):
            raise ModelError(f"{where}: 'velocity' must be true/false and 'counts' an object")
        keys, rows = [], []
        for key, acts in counts.items():
            try:
                if not isinstance(key, str) or len(key) > 64:
                    raise ValueError("not a state name")
                cur, _, prev = key.partition(",")
                cells = [parse_cell(cfg, c) for c in cur.split()]
                if velocity:
                    cells += [parse_cell(cfg, c) for c in prev.split()]
                if len(cells) != (4 if velocity else 2) or (not velocity and prev):
                    raise ValueError("wrong number of cells")
                row = [0] * N_ACTIONS
                if not isinstance(acts, dict):
                    raise ValueError("counts must be an object action -> count")
                for label, v in acts.items():
                    if not isinstance(label, str):
                        raise ValueError(f"action {label!r} is not a name")
                    a = parse_action(HUMAN, label)
                    if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v < 2**53:
                        raise ValueError(f"count {v!r} is not a non-negative integer")
                    if not cfg.legal[HUMAN, cells[1], a]:
                        raise ValueError(f"action {label!r} is illegal for the human in {cell_name(cfg, cells[1])}")
                    row[a] = v
            except ValueError as e:
                raise ModelError(f"{where}: state {key!r}: {e}") from None
            keys.append(int(state_index(cfg, *cells, velocity=velocity)))
            rows.append(row)
        if len(set(keys)) != len(keys):
            raise ModelError(f"{where}: a state appears twice")
        return cls(cfg, velocity, np.array(keys, np.int64), np.array(rows, np.int64).reshape(-1, N_ACTIONS),
                   behaviors=behaviors, games=games)

    @classmethod
    def load(cls, path) -> "LaplaceModel":
        path = Path(path)
        if not path.exists():
            raise ModelError(f"model file {path} does not exist")
        try:
            d = safejson.load_file(path, "Laplace model JSON file")
        except safejson.JSONFileError as e:
            raise ModelError(f"model file {e}") from None
        return cls.from_json(d, where=str(path))


# ---- held-out quality --------------------------------------------------------------------------

@dataclass
class CVResult:
    """k-fold cross-validation by game: per fold and pooled held-out log-likelihood and accuracy."""

    k: int
    velocity: bool
    folds: list[LogLikelihood] = field(default_factory=list)

    @property
    def moves(self) -> int:
        return sum(f.moves for f in self.folds)

    @property
    def mean_log_likelihood(self) -> float:
        """Held-out log-likelihood per move, pooled over folds."""
        return sum(f.total for f in self.folds) / self.moves if self.moves else math.nan

    @property
    def accuracy(self) -> float:
        return sum(f.accuracy * f.moves for f in self.folds) / self.moves if self.moves else math.nan


def fold_assignment(n_games: int, k: int, rng: np.random.Generator) -> np.ndarray:
    """(n_games,) fold number of each game: a random permutation cut into k near-equal folds."""
    if not isinstance(k, (int, np.integer)) or k < 2:
        raise ModelError(f"cross-validation needs k >= 2 folds, got {k!r}")
    if n_games < k:
        raise ModelError(f"cross-validation with k={k} needs at least {k} scored games, got {n_games}")
    fold = np.empty(n_games, np.int64)
    fold[rng.permutation(n_games)] = np.arange(n_games) % k
    return fold


def cross_validate(dataset: Dataset, k: int = 5, rng: np.random.Generator | None = None,
                   velocity: bool = True, behaviors=None, cfg: GridConfig | None = None) -> CVResult:
    """k-fold cross-validation BY GAME: each scored game is in exactly one test fold and the model
    scoring it never saw any of its moves."""
    rng = np.random.default_rng(0) if rng is None else rng
    games = [g for g in dataset.games if g.scored and (not behaviors or g.behavior in set(behaviors))]
    fold = fold_assignment(len(games), k, rng)
    cfg = cfg or (games[0].cfg if games else GridConfig())
    res = CVResult(k, velocity)
    for f in range(k):
        train = Dataset([g for g, i in zip(games, fold) if i != f])
        test = Dataset([g for g, i in zip(games, fold) if i == f])
        m = LaplaceModel.fit(train, velocity=velocity, cfg=cfg)
        res.folds.append(m.log_likelihood(test))
    return res
