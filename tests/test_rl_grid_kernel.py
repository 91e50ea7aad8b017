"""GridRoad-v0's native vector env with its compiled step (rl/grid_kernel.py, numba; skipped without it): the
same episodes as single envs and as the numpy step, from the same seeds."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from narrow_road.grid.rules import GridConfig
from _vector_env_play import _step_both, gappy_seeds
from narrow_road.rl.grid_vector import GridRoadVectorEnv

pytest.importorskip("numba")


def _laplace():
    from narrow_road.planning.agents import default_model
    return default_model(GridConfig(), velocity=True)


@pytest.mark.parametrize("humans, beta", [("laplace", 1.0), ("laplace", 0.3), ("study", 0.5)])
def test_the_compiled_step_plays_single_envs_episodes(humans, beta):
    """A stochastic table human or the default ensemble (each game's member and type drawn at its reset):
    many parked waits (the agent mostly advances), some reaching a short cap, a reset with a gappy seed list,
    whole-number (beta 1) and fractional rewards: every output of every step as the single envs'."""
    n, kw = 16, dict(max_steps=11, beta=beta)
    h = _laplace if humans == "laplace" else (lambda: None)
    ref = gym.vector.SyncVectorEnv([lambda: gym.make("narrow_road/GridRoad-v0", humans=h(), **kw)
                                    for _ in range(n)])
    own = GridRoadVectorEnv(n, humans=h(), **kw)
    assert own._kernel is not None
    calls = []
    step = own._step_kernel
    own._step_kernel = lambda a: (calls.append(1), step(a))[1]
    assert _step_both(ref, own, 60, resets={30: gappy_seeds(n)}, p_advance=0.7) > 40
    assert len(calls) == 60


class _NumpyStep(GridRoadVectorEnv):
    KERNEL = False


def _outputs(x):
    obs, rew, term, trunc, info = x
    flat = {"obs": obs, "rew": rew, "term": term, "trunc": trunc}
    flat.update({k: v for k, v in info.items() if not isinstance(v, dict)})
    flat.update({"participant." + k: v for k, v in info["participant"].items()})
    return flat


@pytest.mark.parametrize("humans", ["laplace", "study"])
def test_the_compiled_step_equals_the_numpy_step(humans):
    """64 games for 300 steps (a cap of 9, so many waits end at it): the same arrays (dtype, values, sign
    bits), the same error for an out-of-range action with nothing changed by it, the action of a restarting
    game ignored, and every game's generator where the numpy step leaves it."""
    n, kw = 64, dict(max_steps=9, beta=1.0)
    h = _laplace if humans == "laplace" else (lambda: None)
    a_env, b_env = _NumpyStep(n, humans=h(), **kw), GridRoadVectorEnv(n, humans=h(), **kw)
    assert a_env._kernel is None and b_env._kernel is not None
    a_env.reset(seed=4)
    b_env.reset(seed=4)
    rng = np.random.default_rng(4)
    for step in range(300):
        acts = rng.integers(0, 4, n)
        if step == 150:
            bad = acts.copy()
            bad[np.flatnonzero(~np.isin(np.arange(n), b_env._pending if b_env._pending is not None else []))[0]] = 7
            with pytest.raises(ValueError) as ea:
                a_env.step(bad)
            with pytest.raises(ValueError) as eb:
                b_env.step(bad)
            assert str(ea.value) == str(eb.value)
        if step % 7 == 0 and b_env._pending is not None:
            acts[b_env._pending] = 9                     # a restarting game's action is ignored
        xa, xb = _outputs(a_env.step(acts)), _outputs(b_env.step(acts))
        assert xa.keys() == xb.keys()
        for k, v in xa.items():
            w = xb[k]
            assert v.dtype == w.dtype and v.shape == w.shape and np.array_equal(v, w), (step, k)
            if v.dtype.kind == "f":
                assert np.array_equal(np.signbit(v), np.signbit(w)), (step, k)
    for i in range(n):
        assert a_env.streams.generator(i).bit_generator.state == b_env.streams.generator(i).bit_generator.state
