"""Populations of human-like participants: a mixture of scripted player types, one participant per game.

A :class:`Population` is a :class:`narrow_road.policy.Policy`.  At :meth:`Population.reset` every game
of the batch draws one participant from the ``rng``: a *component* by its mixture weight, then the
component's parameters from its distributions (see :func:`narrow_road.experiments.players.sample_param`).
``act`` dispatches each player type's vectorised ``act`` on the games it plays (one numpy call per type,
no per-game Python loop); ``action_probs`` gives the drawn participant's exact move probabilities.

A population is serialisable as JSON (:meth:`Population.to_spec` / :meth:`Population.from_spec`)::

    {"name": "mixed", "description": "...",
     "components": [{"type": "yielder", "weight": 0.3,
                     "params": {"reach": {"uniform": [1, 3]}, "hesitation": {"beta": [2, 8]}, "eps": 0.05}},
                    ...],
     "meta": {...}}

Named populations shipped with the package (each a ``humans`` SPEC for ``narrow-road evaluate``;
:func:`describe` prints them):

* ``uniform-random`` - every move uniform over the legal moves (the floor of human-likeness).
* ``cautious``       - mostly yielders with a long reach, some theory-of-mind players with a low prior
  that the other yields, a few quick-to-yield pushers.
* ``assertive``      - mostly pushers with long patience, level-1/2 players whose level 0 goes, mirrors,
  a few hesitant short-reach yielders.
* ``mixed``          - every type in similar shares with broad parameter ranges.
* ``study-fit``      - calibrated by maximum likelihood on the study's human moves
  (:mod:`narrow_road.experiments.calibrate`, ``scripts/calibrate_study_fit.py``); parameters only, stored in
  ``narrow_road/data/study-fit.json`` with the held-out log-likelihoods in its ``meta``.

Other humans SPECs: ``pop:PATH`` loads a population JSON (e.g. written by ``narrow-road calibrate``);
``model:PATH`` is a fitted tabular human model (the planning team's LaplaceModel, itself a Policy for the
human side), so any fitted model is a population too; ``table:PATH#NAME`` plays a study table as the human.
"""
from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np

from narrow_road.experiments.players import TYPES, PlayerSpecError, dist_mean, make_player, sample_param
from narrow_road.grid.rules import GridConfig
from narrow_road.policy import Observation, Policy
from narrow_road.registry import register_humans, register_humans_prefix

STUDY_FIT_PATH = Path(__file__).resolve().parents[1] / "data" / "study-fit.json"


def _sub_obs(obs: Observation, idx: np.ndarray) -> Observation:
    return Observation(obs.cfg, obs.side, obs.me[idx], obs.other[idx], obs.me_prev[idx],
                       obs.other_prev[idx], np.asarray(obs.t)[idx], np.asarray(obs.active)[idx])


class Population(Policy):
    """A mixture of participant types.  ``components``: list of dicts ``{"type", "weight", "params"}``."""

    def __init__(self, components: list[dict], name: str = "population", description: str = "",
                 meta: dict | None = None):
        if not components:
            raise PlayerSpecError(f"population {name!r} has no components")
        self.components = []
        for i, c in enumerate(components):
            if not isinstance(c, dict) or "type" not in c:
                raise PlayerSpecError(f"population {name!r}: component {i} needs a 'type' (got {c!r})")
            w = float(c.get("weight", 1.0))
            if not np.isfinite(w) or w < 0:
                raise PlayerSpecError(f"population {name!r}: component {i} has a bad weight {w!r}")
            params = dict(c.get("params", {}))
            make_player(c["type"], **params)  # validates type and parameter names
            self.components.append({"type": c["type"], "weight": w, "params": params})
        wsum = sum(c["weight"] for c in self.components)
        if wsum <= 0:
            raise PlayerSpecError(f"population {name!r}: weights sum to zero")
        self.weights = np.array([c["weight"] for c in self.components]) / wsum
        self.name, self.description, self.meta = name, description, dict(meta or {})
        self._types = sorted({c["type"] for c in self.components}, key=list(TYPES).index)
        self._players = {t: make_player(t) for t in self._types}

    # ---- serialisation
    def to_spec(self) -> dict:
        return {"name": self.name, "description": self.description,
                "components": copy.deepcopy(self.components), "meta": copy.deepcopy(self.meta)}

    @classmethod
    def from_spec(cls, spec: dict) -> "Population":
        if not isinstance(spec, dict) or "components" not in spec:
            raise PlayerSpecError("a population spec is a JSON object with a 'components' list")
        return cls(spec["components"], spec.get("name", "population"), spec.get("description", ""),
                   spec.get("meta"))

    @classmethod
    def load(cls, path) -> "Population":
        path = Path(path)
        try:
            spec = json.loads(path.read_text())
        except FileNotFoundError:
            raise PlayerSpecError(f"population file {path} not found") from None
        except json.JSONDecodeError as e:
            raise PlayerSpecError(f"population file {path} is not valid JSON: {e}") from None
        return cls.from_spec(spec)

    def save(self, path) -> Path:
        from narrow_road.cli.common import write_atomic
        return write_atomic(path, json.dumps(self.to_spec(), indent=2) + "\n")

    # ---- Policy
    def reset(self, cfg: GridConfig, side: int, batch: int, rng: np.random.Generator) -> None:
        super().reset(cfg, side, batch, rng)
        comp = rng.choice(len(self.components), size=batch, p=self.weights)
        self.component = comp
        types = np.array([self._types.index(c["type"]) for c in self.components])[comp]
        self.type_index = types
        self._idx = {}
        for ti, t in enumerate(self._types):
            idx = np.flatnonzero(types == ti)
            self._idx[t] = idx
            player = self._players[t]
            # draw each game's parameters from its own component's distributions
            params = {p.name: np.empty(len(idx)) for p in player.params()}
            sub = comp[idx]
            for ci, c in enumerate(self.components):
                if c["type"] != t:
                    continue
                m = sub == ci
                if not m.any():
                    continue
                proto = make_player(t, **c["params"])
                for p in player.params():
                    params[p.name][m] = sample_param(proto.dists[p.name], p, int(m.sum()), rng)
            player.reset(cfg, side, len(idx), rng, params=params)

    def participant_params(self) -> list[dict]:
        """The drawn participant of each game: component index, type and parameter values."""
        out = [None] * self.batch
        for t, idx in self._idx.items():
            pl = self._players[t]
            for j, i in enumerate(idx):
                out[i] = {"component": int(self.component[i]), "type": t,
                          **{k: float(v[j]) for k, v in pl.p.items()}}
        return out

    def participant_types(self) -> list[dict]:
        """Per-game participant (for the engine's records): see :meth:`participant_params`."""
        return self.participant_params()

    def compact(self, keep: np.ndarray) -> None:
        """Keep only the games ``keep`` (sorted indices into the current batch)."""
        keep = np.asarray(keep)
        new_pos = np.full(self.batch, -1, dtype=np.int64)
        new_pos[keep] = np.arange(len(keep))
        for t, idx in self._idx.items():
            kept = new_pos[idx] >= 0
            self._players[t].compact(np.flatnonzero(kept))
            self._idx[t] = new_pos[idx[kept]]
        self.component = self.component[keep]
        self.type_index = self.type_index[keep]
        self.batch = len(keep)

    def action_probs(self, obs: Observation) -> np.ndarray:
        p = np.empty((len(obs.me), 4))
        for t, idx in self._idx.items():
            if len(idx):
                p[idx] = self._players[t].action_probs(_sub_obs(obs, idx))
        return p

    def act(self, obs: Observation, rng: np.random.Generator) -> np.ndarray:
        a = np.empty(len(obs.me), dtype=np.int64)
        if len(self._idx) == 1:
            (t,) = self._idx
            return self._players[t].act(obs, rng)
        for t, idx in self._idx.items():
            if len(idx):
                a[idx] = self._players[t].act(_sub_obs(obs, idx), rng)
        return a

    # ---- description
    def describe(self) -> dict:
        comps = []
        for c, w in zip(self.components, self.weights):
            cls = TYPES[c["type"]]
            proto = make_player(c["type"], **c["params"])
            comps.append({"type": c["type"], "weight": float(w),
                          "params": {p.name: proto.dists[p.name] for p in cls.params()},
                          "means": {p.name: round(dist_mean(proto.dists[p.name], p), 3) for p in cls.params()}})
        return {"name": self.name, "description": self.description, "components": comps,
                "meta": self.meta}


# ---- the named populations ---------------------------------------------------------------

NAMED: dict[str, dict] = {
    "uniform-random": {
        "description": "every move uniform over the legal moves",
        "components": [{"type": "uniform", "weight": 1.0, "params": {}}],
    },
    "cautious": {
        "description": "mostly long-reach yielders; low-prior theory-of-mind players; quick-to-yield pushers",
        "components": [
            {"type": "yielder", "weight": 0.6,
             "params": {"reach": {"uniform": [2.0, 4.0]}, "hesitation": {"beta": [1, 9]}, "eps": 0.03}},
            {"type": "tom", "weight": 0.25,
             "params": {"prior": {"uniform": [0.1, 0.4]}, "temp": {"uniform": [2.0, 8.0]}, "eps": 0.03}},
            {"type": "pusher", "weight": 0.15,
             "params": {"patience": {"uniform": [0.0, 1.5]}, "eps": 0.03}},
        ],
    },
    "assertive": {
        "description": "mostly patient pushers; level-1/2 players whose level 0 goes; mirrors; a few "
                       "hesitant short-reach yielders",
        "components": [
            {"type": "pusher", "weight": 0.5,
             "params": {"patience": {"uniform": [2.0, 8.0]}, "eps": 0.05}},
            {"type": "level-k", "weight": 0.25,
             "params": {"k": {"choice": [1, 2], "p": [0.6, 0.4]}, "temp": {"uniform": [2.0, 10.0]},
                        "l0_go": 0.9, "eps": 0.05}},
            {"type": "reactive", "weight": 0.15,
             "params": {"mirror": {"uniform": [0.6, 1.0]}, "p_go": {"uniform": [0.6, 0.9]}, "eps": 0.05}},
            {"type": "yielder", "weight": 0.1,
             "params": {"reach": {"uniform": [0.5, 1.5]}, "hesitation": {"beta": [3, 3]}, "eps": 0.05}},
        ],
    },
    "mixed": {
        "description": "every type in similar shares with broad parameter ranges",
        "components": [
            {"type": "yielder", "weight": 0.2,
             "params": {"reach": {"uniform": [0.5, 4.0]}, "hesitation": {"beta": [1, 4]},
                        "eps": {"uniform": [0.0, 0.15]}}},
            {"type": "pusher", "weight": 0.2,
             "params": {"patience": {"uniform": [0.0, 8.0]}, "eps": {"uniform": [0.0, 0.15]}}},
            {"type": "reactive", "weight": 0.15,
             "params": {"mirror": {"uniform": [0.3, 1.0]}, "p_go": {"uniform": [0.2, 0.8]},
                        "eps": {"uniform": [0.0, 0.15]}}},
            {"type": "tom", "weight": 0.2,
             "params": {"prior": {"uniform": [0.2, 0.8]}, "temp": {"uniform": [1.0, 20.0]},
                        "eps": {"uniform": [0.0, 0.15]}}},
            {"type": "level-k", "weight": 0.2,
             "params": {"k": {"choice": [0, 1, 2, 3]}, "temp": {"uniform": [1.0, 20.0]},
                        "l0_go": {"uniform": [0.0, 1.0]}, "eps": {"uniform": [0.0, 0.15]}}},
            {"type": "uniform", "weight": 0.05, "params": {}},
        ],
    },
}


def named_spec(name: str) -> dict:
    """The JSON spec of a shipped population (``study-fit`` is read from the package data)."""
    if name == "study-fit":
        if not STUDY_FIT_PATH.is_file():
            raise PlayerSpecError(
                f"{STUDY_FIT_PATH} is missing; regenerate it with scripts/calibrate_study_fit.py")
        spec = json.loads(STUDY_FIT_PATH.read_text())
        spec.setdefault("name", "study-fit")
        return spec
    if name not in NAMED:
        raise PlayerSpecError(f"unknown population {name!r}; shipped: {', '.join(population_names())}")
    return {"name": name, **copy.deepcopy(NAMED[name])}


def population_names() -> list[str]:
    return list(NAMED) + ["study-fit"]


def named(name: str) -> Population:
    return Population.from_spec(named_spec(name))


def describe(name: str | None = None) -> list[dict] | dict:
    """Description (components, weights, parameter distributions and means) of one or every shipped population."""
    if name is not None:
        return named(name).describe()
    out = []
    for n in population_names():
        try:
            out.append(named(n).describe())
        except PlayerSpecError as e:
            out.append({"name": n, "description": f"unavailable: {e}", "components": [], "meta": {}})
    return out


def _factory(name):
    def make(cfg, **kw):
        return named(name)
    return make


for _n in population_names():
    register_humans(_n, (NAMED.get(_n) or {}).get("description", "calibrated on the study export"))(_factory(_n))


@register_humans_prefix("pop", "PATH (a population JSON)")
def _pop_file(rest, cfg, **kw):
    return Population.load(rest)


__all__ = ["Population", "NAMED", "named", "named_spec", "population_names", "describe", "STUDY_FIT_PATH"]
