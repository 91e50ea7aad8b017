"""Many seeded generators at once: ``np.random.default_rng(seed)`` for a list of seeds, the same generators.

A generator of a seed costs ~45 us, nearly all of it numpy's :class:`~numpy.random.SeedSequence` (the
entropy's hash mixing and ``generate_state``, in Python-level loops); ``drive`` makes three per episode (the
env's ``np_random``, its driver's generator and the pilot's), which was ~1.5 s of 10,000 episodes.  Here the
mixing runs as numpy arithmetic over all the seeds at once - the uint32 operations of SeedSequence, word for
word (its hash constants depend only on how many words were mixed, so every seed of the same entropy length
shares them) - and each PCG64 is seeded from its row through :class:`_Mixed`, a
:class:`~numpy.random.bit_generator.ISeedSequence` that hands PCG64 the state words the real SeedSequence
would (PCG64 then sets itself up in its own C code).  ``tests/test_scenario_batched_drive.py`` checks the
bit generators' states and draws against numpy's for thousands of seeds of every shape used here.
"""
from __future__ import annotations

import numpy as np
from numpy.random.bit_generator import ISeedSequence

_INIT_A, _MULT_A = 0x43B0D7E5, 0x931E8875
_INIT_B, _MULT_B = 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = 0xCA01F9DD, 0x4973F715
_POOL = 4
_U32 = np.uint32
_BULK = 8               # seeds of one entropy length mixed in bulk from this many on


def _words(seed) -> tuple[int, ...]:
    """SeedSequence's entropy words (little-endian uint32) of a non-negative int or a sequence of them."""
    if type(seed) is int and 0 <= seed < 2 ** 64:
        return (seed,) if seed < 2 ** 32 else (seed & 0xFFFFFFFF, seed >> 32)
    if isinstance(seed, (list, tuple)):
        return tuple(w for s in seed for w in _words(s))
    n = int(seed)
    if n < 0:
        raise ValueError("expected non-negative integer")
    if n == 0:
        return (0,)
    out = []
    while n > 0:
        out.append(n & 0xFFFFFFFF)
        n >>= 32
    return tuple(out)


class _Hash:
    """SeedSequence's hashmix with its running constant (the constant's sequence is the same for all rows)."""

    def __init__(self):
        self.c = _INIT_A

    def __call__(self, value: np.ndarray) -> np.ndarray:
        value = value ^ _U32(self.c)
        self.c = (self.c * _MULT_A) & 0xFFFFFFFF
        value = value * _U32(self.c)
        return value ^ (value >> _U32(16))


def _mix(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    r = _U32(_MIX_L) * x - _U32(_MIX_R) * y
    return r ^ (r >> _U32(16))


def _pcg_words(entropy: np.ndarray) -> np.ndarray:
    """(M, 4) uint64: ``SeedSequence(e).generate_state(4, np.uint64)`` of each row ``e`` of (M, E) uint32
    entropy words (no spawn key, pool size 4)."""
    M, E = entropy.shape
    h = _Hash()
    zero = np.zeros(M, _U32)
    pool = [h(entropy[:, i] if i < E else zero) for i in range(_POOL)]
    for src in range(_POOL):
        for dst in range(_POOL):
            if src != dst:
                pool[dst] = _mix(pool[dst], h(pool[src]))
    for src in range(_POOL, E):
        for dst in range(_POOL):
            pool[dst] = _mix(pool[dst], h(entropy[:, src]))
    out = np.empty((M, 8), _U32)
    c = _INIT_B
    for k in range(8):                      # generate_state: 8 uint32 words cycling over the pool
        v = pool[k % _POOL] ^ _U32(c)
        c = (c * _MULT_B) & 0xFFFFFFFF
        v = v * _U32(c)
        out[:, k] = v ^ (v >> _U32(16))
    return out.astype("<u4").view("<u8").astype(np.uint64)


class _Mixed(ISeedSequence):
    """The seed sequence of one seed whose PCG64 state words were mixed in bulk; anything else asked of it
    (other words, ``spawn``) goes to the real SeedSequence of that seed, made when first needed."""

    def __init__(self, seed, words: np.ndarray):
        self.seed, self._words, self._real = seed, words, None

    def _seq(self) -> np.random.SeedSequence:
        if self._real is None:
            self._real = np.random.SeedSequence(self.seed)
        return self._real

    def generate_state(self, n_words, dtype=np.uint32):
        if n_words == 4 and np.dtype(dtype) == np.uint64:
            return self._words.copy()
        return self._seq().generate_state(n_words, dtype)

    def spawn(self, n_children):
        return self._seq().spawn(n_children)

    def __getattr__(self, name):
        if name.startswith("__") or name in ("seed", "_words", "_real"):
            raise AttributeError(name)
        return getattr(self._seq(), name)


def generators(seeds) -> list[np.random.Generator]:
    """``[np.random.default_rng(s) for s in seeds]`` (each ``s`` a non-negative int or a list of them): the
    same generators (same states, same draws), the seed sequences mixed in bulk."""
    seeds = list(seeds)
    words = [_words(s) for s in seeds]
    out: list = [None] * len(seeds)
    by_len: dict[int, list[int]] = {}
    for i, w in enumerate(words):
        by_len.setdefault(len(w), []).append(i)
    for E, rows in by_len.items():
        if len(rows) < _BULK:               # a few: numpy's own SeedSequence is quicker than the bulk mixing
            for i in rows:
                out[i] = np.random.default_rng(seeds[i])
            continue
        state = _pcg_words(np.array([words[i] for i in rows], _U32).reshape(len(rows), E))
        for i, st in zip(rows, state):
            out[i] = np.random.Generator(np.random.PCG64(_Mixed(seeds[i], st)))
    return out


_M64, _M128 = (1 << 64) - 1, (1 << 128) - 1
_PCG_MULT = (0x2360ED051FC65DA4 << 64) | 0x4385DF649FCCF645       # PCG_DEFAULT_MULTIPLIER_128


def first_integers63(seeds) -> list[int]:
    """``int(np.random.default_rng(s).integers(2 ** 63))`` for each seed (a non-negative int or a list of
    them), without making the generators: PCG64's seeding from the bulk-mixed state words
    (``pcg64_set_seed``: state 0, ``inc = 2 * initseq + 1``, a step, ``+= initstate``, a step), one step and
    its XSL-RR output, and ``integers``' bounded draw of [0, 2**63) (Lemire's: the 64-bit draw shifted right
    by one, never redrawn for that range) - in Python ints, ~3 us a seed instead of ~15 us for a generator and
    its draw.  ``tests/test_scenario_batched_drive.py`` checks it against numpy for thousands of seeds."""
    seeds = list(seeds)
    words = [_words(s) for s in seeds]
    by_len: dict[int, list[int]] = {}
    for i, w in enumerate(words):
        by_len.setdefault(len(w), []).append(i)
    out: list = [0] * len(seeds)
    for E, rows in by_len.items():
        state = _pcg_words(np.array([words[i] for i in rows], _U32).reshape(len(rows), E)).tolist()
        for i, (w0, w1, w2, w3) in zip(rows, state):
            inc = ((((w2 << 64) | w3) << 1) | 1) & _M128
            st = (inc + ((w0 << 64) | w1)) & _M128
            st = (st * _PCG_MULT + inc) & _M128
            st = (st * _PCG_MULT + inc) & _M128
            x, r = ((st >> 64) ^ st) & _M64, st >> 122
            out[i] = (((x >> r) | (x << ((64 - r) & 63))) & _M64) >> 1
    return out


__all__ = ["generators", "first_integers63"]
