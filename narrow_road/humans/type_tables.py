"""Every participant type's move probabilities of a Markov conditional model, and the shipped model's precomputed.

A conditional model without history features (:class:`narrow_road.humans.conditional.ConditionalHumans`)
moves by a distribution of (its type, the step, the velocity state) alone, so its ``action_probs``, the
ensemble's batch-of-one path and the engine's chain read one table: every type's probabilities at every
reachable velocity state and step (:func:`build`; the features stop changing at step ``T - 1``).  Building
it - the features of 16k (state, step) rows, an einsum and a softmax - costs 0.1-0.25 s, most of a short
``narrow-road evaluate`` against the default ``study`` humans.

``study_tables.npy`` next to this module holds that table for the shipped ``study`` model on its board,
and ``study_tables.json`` what it was computed from.  :func:`tables` uses it only when all of these match
(else it builds the table as before):

* the model's coefficients, byte for byte (their SHA-256), and the board's length and bays;
* the reachable states the table's rows are (their SHA-256, computed now);
* the source of the code that computes it (:data:`SOURCES`: this module, the features, the rules).

The file holds only the entries of legal moves (a (K, T, legal entries) array: an illegal move's
probability is exactly 0, so the full table is those entries scattered back - lossless, and a third smaller);
it is read without pickle (``np.load(allow_pickle=False)``, memory-mapped), checked for its shape and dtype.
``python scripts/ship_study_tables.py`` writes both files; ``tests/test_humans_type_tables.py``
rebuilds the table and checks the shipped one equals it, and fails (naming that command) when the files
are stale, e.g. after a refit of ``study.json``.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from narrow_road.files import atomic_writer, source_fingerprint, write_atomic
from narrow_road.grid.rules import HUMAN, N_ACTIONS, GridConfig
from narrow_road.grid.states import n_states
from narrow_road.humans.features import T_CAP, T_SCALE, human_features
from narrow_road.humans.outcomes import universe

PATH = Path(__file__).with_name("study_tables.npy")
META_PATH = Path(__file__).with_name("study_tables.json")
FORMAT = "narrow-road/type-tables"
# the modules whose code decides the table (besides the model's coefficients and the reachable states,
# which are compared by value): this module's arithmetic, the features, the rules' legal moves and board
SOURCES = ("humans/type_tables.py", "humans/features.py", "grid/rules.py")
_SHIPPED: dict = {}


def masked_softmax(logits: np.ndarray, legal: np.ndarray) -> np.ndarray:
    """Softmax of ``logits`` over the ``legal`` entries of the last axis (0 elsewhere).  A row with no legal
    entry (a state off the board's cells: the continuous road's lifted positions) is all 0: no move of it
    has a probability, and :func:`narrow_road.policy.sample_legal` plays action 0 there."""
    legal = np.broadcast_to(legal, np.broadcast_shapes(np.shape(logits), np.shape(legal)))
    z = np.where(legal, logits, -np.inf)
    m = z.max(axis=-1, keepdims=True)
    m[~np.isfinite(m)] = 0.0           # no legal entry: every exp below is exp(-inf) = 0
    e = np.exp(z - m)
    tot = e.sum(axis=-1, keepdims=True)
    tot[tot == 0] = 1.0
    return e / tot


def type_probs(theta: np.ndarray, X: np.ndarray, legal: np.ndarray) -> np.ndarray:
    """(K, B, 4) every type's action probabilities for features X (B, F) and coefficients theta (K, F, 4)."""
    return masked_softmax(np.einsum("bf,kfa->kba", X, theta), legal[None])


def steps() -> int:
    """The table's steps: the features stop changing at step ``steps() - 1``."""
    return int(T_CAP * T_SCALE) + 1


def build(cfg: GridConfig, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(map velocity index -> universe position (-1 outside), (K, T, U, 4) probabilities) of the model
    with coefficients ``theta`` on ``cfg``'s board, computed."""
    ua, uh, uap, uhp, idx, _ = universe(GridConfig(n=cfg.n, bays=cfg.bays))
    T, U = steps(), len(ua)
    X = human_features(cfg, np.tile(ua, T), np.tile(uh, T), np.tile(uap, T), np.tile(uhp, T),
                       np.repeat(np.arange(T), U))
    P = type_probs(theta, X, np.tile(cfg.legal[HUMAN, uh], (T, 1))).reshape(len(theta), T, U, N_ACTIONS)
    return _pos(cfg, idx), P


def _pos(cfg: GridConfig, idx: np.ndarray) -> np.ndarray:
    pos = np.full(n_states(cfg, True), -1, np.int64)
    pos[idx] = np.arange(len(idx))
    return pos


def tables(cfg: GridConfig, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`build`'s result: the shipped table when it was computed from exactly these inputs (module
    doc), else built now."""
    got = shipped(cfg, theta)
    return got if got is not None else build(cfg, theta)


# ---- the shipped table ----------------------------------------------------------------------------
def code_fingerprint() -> str:
    """SHA-256 over the source of :data:`SOURCES` (:func:`narrow_road.files.source_fingerprint`)."""
    return source_fingerprint(SOURCES)


def array_sha256(a: np.ndarray) -> str:
    """SHA-256 of an array's dtype, shape and bytes (C order)."""
    a = np.ascontiguousarray(a)
    return hashlib.sha256(f"{a.dtype.str}{a.shape}".encode() + a.tobytes()).hexdigest()


def _bays(cfg: GridConfig):
    return None if cfg.bays is None else [int(b) for b in cfg.bays]


def meta_for(cfg: GridConfig, theta: np.ndarray, idx: np.ndarray | None = None) -> dict:
    """What a table of ``theta`` on ``cfg``'s board is computed from (the fingerprint :func:`shipped` checks);
    ``idx`` the board's reachable states (:func:`narrow_road.humans.outcomes.universe`) if known."""
    if idx is None:
        idx = universe(GridConfig(n=cfg.n, bays=cfg.bays))[4]
    theta = np.asarray(theta, float)
    return {"format": FORMAT, "n": int(cfg.n), "bays": _bays(cfg),
            "theta_sha256": array_sha256(theta), "states_sha256": array_sha256(np.asarray(idx, np.int64)),
            "code": code_fingerprint(),
            "shape": [int(theta.shape[0]), steps(), int(len(idx)), N_ACTIONS], "dtype": "<f8", "packed": "legal"}


def _legal(cfg: GridConfig) -> np.ndarray:
    """(U, 4) the human's legal moves at each reachable state (the table's rows): the entries the file keeps."""
    uh = universe(GridConfig(n=cfg.n, bays=cfg.bays))[1]
    return cfg.legal[HUMAN, uh].astype(bool)


def _read() -> tuple[dict, np.ndarray] | None:
    """(fingerprint, packed entries) of the shipped files, or None.  The entries are mapped read-only, not
    read (``mmap_mode="r"``; still no pickle): :func:`shipped` scatters them into a new table once per board,
    and the mapping is dropped then - 4.4 MB read into memory and copied again cost a short
    ``narrow-road evaluate`` 3-4 ms."""
    try:
        meta = json.loads(META_PATH.read_text())
        P = np.load(PATH, allow_pickle=False, mmap_mode="r")
    except (OSError, ValueError):
        return None
    return (meta, P) if isinstance(meta, dict) and meta.get("format") == FORMAT else None


def shipped(cfg: GridConfig, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The shipped (pos, P) when it was computed from exactly ``theta`` on ``cfg``'s board with this code,
    else None."""
    theta = np.asarray(theta, float)
    key = (cfg.n, cfg.bays, array_sha256(theta))
    if key in _SHIPPED:
        return _SHIPPED[key]
    out = None
    got = _read()
    if got is not None:
        meta, P = got
        if meta.get("n") == cfg.n and meta.get("bays") == _bays(cfg) and meta.get("theta_sha256") == key[2]:
            idx = universe(GridConfig(n=cfg.n, bays=cfg.bays))[4]
            now = meta_for(cfg, theta, idx)
            legal = _legal(cfg)
            K, T = now["shape"][:2]
            if (all(meta.get(k) == now[k] for k in ("states_sha256", "code", "shape", "dtype", "packed"))
                    and P.dtype == np.dtype("<f8") and list(P.shape) == [K, T, int(legal.sum())]):
                full = np.zeros(now["shape"])
                full[:, :, legal] = P
                full.flags.writeable = False       # shared by every model with these coefficients
                out = (_pos(cfg, idx), full)
    _SHIPPED[key] = out
    return out


def clear_cache() -> None:
    _SHIPPED.clear()


def write(cfg: GridConfig, theta: np.ndarray, path: Path = PATH, meta_path: Path = META_PATH) -> Path:
    """Build the table of ``theta`` on ``cfg``'s board and write it (and its fingerprint) atomically."""
    theta = np.asarray(theta, float)
    _, P = build(cfg, theta)
    meta = meta_for(cfg, theta)
    with atomic_writer(path, "wb") as f:
        np.save(f, np.ascontiguousarray(P[:, :, _legal(cfg)]), allow_pickle=False)
    write_atomic(meta_path, json.dumps(meta, indent=1) + "\n")
    clear_cache()
    return Path(path)


__all__ = ["masked_softmax", "type_probs", "steps", "build", "tables", "shipped", "code_fingerprint",
           "array_sha256", "meta_for", "write", "clear_cache", "PATH", "META_PATH", "SOURCES"]
