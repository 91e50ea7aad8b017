"""Helpers of the grid vector env tests: a native vector env stepped beside a reference vector env of single
envs, every output compared."""
from __future__ import annotations

import numpy as np


def _same_infos(a: dict, b: dict):
    assert sorted(a) == sorted(b)
    for k in a:
        if isinstance(a[k], dict):          # participant: a dict of arrays, batched by gymnasium's rule
            assert isinstance(b[k], dict), k
            _same_infos(a[k], b[k])
            continue
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        assert (a[k] == b[k]).all(), k


def _step_both(ref, own, steps: int, seed: int = 7, resets: dict | None = None, p_legal: float = 0.8,
               rng_seed: int | None = None, p_advance: float = 0.0) -> int:
    """Step a reference vector env and ours with the same random actions (legal with probability
    ``p_legal``, drawn from ``rng_seed``, default ``seed``; advance, where legal, with probability
    ``p_advance``); every output equal.  ``resets``: step -> the seed
    of a reset there (an int, a list with gaps, None).  Returns the number of episodes that ended."""
    (o1, i1), (o2, i2) = ref.reset(seed=seed), own.reset(seed=seed)
    assert (o1 == o2).all() and o1.dtype == o2.dtype
    _same_infos(i1, i2)
    rng = np.random.default_rng(seed if rng_seed is None else rng_seed)
    n, ends = own.num_envs, 0
    for step in range(steps):
        if resets and step in resets:
            (o1, i1), (o2, i2) = ref.reset(seed=resets[step]), own.reset(seed=resets[step])
            assert (o1 == o2).all()
            _same_infos(i1, i2)
        a = np.where(rng.random(n) < p_legal, [rng.choice(np.flatnonzero(m)) for m in i2["action_mask"]],
                     rng.integers(0, 4, size=n))
        if p_advance:
            a = np.where((rng.random(n) < p_advance) & i2["action_mask"][:, 0].astype(bool), 0, a)
        r1, r2 = ref.step(a), own.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            assert x.dtype == y.dtype and (x == y).all(), step
        i1, i2 = r1[4], r2[4]
        _same_infos(i1, i2)
        if hasattr(own, "action_masks"):
            assert (own.action_masks() == i2["action_mask"].astype(bool)).all()
        ends += int((r1[2] | r1[3]).sum())
    return ends


def gappy_seeds(n: int) -> list:
    """A seed list with gaps (None: that env's generator goes on)."""
    return [None if i % 2 else 100 + i for i in range(n)]
