"""``drive`` and ``fidelity`` on the batched scene give the rows of the highway-env episodes, seed for seed."""
import pytest

from narrow_road.scenario.evaluate import drive
from narrow_road.scenario.batched.drive import drive_batched
from narrow_road.scenario.fidelity import continuous_outcomes


@pytest.mark.parametrize("agent,driver,preset_name", [
    ("careful", "mixed", "passing-place"),          # a table agent (one call for the batch) vs scripted drivers
    ("sarl", "tom", "shoulder"),
    ("bay-careful", "grid:bay-careful", "passing-places"),   # both draw: env by env with each one's generator
])
def test_batched_drive_rows_equal_the_single_env_rows(agent, driver, preset_name):
    single = drive(agent, driver, preset_name, episodes=3, seed=7, engine="single")
    batched = drive(agent, driver, preset_name, episodes=3, seed=7)
    assert batched == single            # outcomes, scores, times, traces, states, driver descriptions


def test_batched_fidelity_rows_equal_the_single_env_rows():
    kw = dict(agent_spec="careful", driver_spec="yielder", preset_name="passing-place", episodes=3, seed=0,
              scenario={"envelope": False})
    assert continuous_outcomes(**kw) == continuous_outcomes(**kw, engine="single")


def test_unknown_engine_is_refused():
    with pytest.raises(ValueError, match="engine"):
        drive("careful", "pusher", episodes=1, engine="fast")


def test_the_batched_drive_imports_neither_highway_env_nor_gymnasium():
    """``drive`` on the batched scene (the default engine) needs no highway-env (pandas, matplotlib: ~0.85 s
    of start-up) and no gymnasium; its episodes' generators are gymnasium's ``seeding.np_random``."""
    import os
    import subprocess
    import sys
    from pathlib import Path
    code = ("import sys\nfrom narrow_road.scenario.evaluate import drive\n"
            "rows = drive('careful', 'grid:study', 'passing-place', 1, 0)\n"
            "assert len(rows) == 1 and rows[0]['outcome']\n"
            "print('LOADED', sorted(m for m in ('highway_env', 'gymnasium', 'pandas', 'matplotlib') if m in sys.modules))")
    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, PYTHONPATH=str(root)))
    assert r.returncode == 0, r.stderr
    assert "LOADED []" in r.stdout, r.stdout
    from gymnasium.utils import seeding
    from narrow_road.scenario.batched.sim import BatchedScene
    from narrow_road.scenario.road import preset
    sc = BatchedScene(3, preset("passing-place"), "pusher", {})
    sc.seed_envs([0, 1, 2], [0, 7, 123456789])
    for g, s in zip(sc.env_generators([0, 1, 2]), [0, 7, 123456789]):
        want, _ = seeding.np_random(s)
        assert g.bit_generator.state == want.bit_generator.state and g.random() == want.random()


@pytest.mark.parametrize("agent,driver,preset_name,episodes", [
    ("careful", "grid:study", "passing-place", 9),         # the default humans (no copies), deadlocks
    ("sarl", "tom", "shoulder", 8),                         # a scripted driver with perception noise and delay
    ("bay-careful", "grid:bay-careful", "passing-places", 6),    # copies on both sides, both draw
])
def test_streamed_batches_give_the_rows_of_one_batch(agent, driver, preset_name, episodes):
    """A few envs streaming many episodes (an env that finishes starts the next seed, the batch shrinks
    to the last ones) give the rows of one env per episode at once, and of each episode alone (a short
    time limit keeps the episodes short)."""
    from narrow_road.scenario.batched import drive as bd
    seeds = list(range(5, 5 + episodes))
    kw = dict(scenario={"duration": 25.0})
    wide = drive_batched(agent, driver, preset_name, seeds, chunk=len(seeds), **kw)
    if driver == "grid:study":      # episodes of different lengths: envs refill at different steps
        assert len({r["time"] for r in wide}) > 2
    old = bd.MIN_WIDTH
    try:
        bd.MIN_WIDTH = 1
        narrow = drive_batched(agent, driver, preset_name, seeds, chunk=3, **kw)
    finally:
        bd.MIN_WIDTH = old
    assert narrow == wide
    assert [r["seed"] for r in narrow] == seeds
    assert drive_batched(agent, driver, preset_name, seeds[:1], **kw) == wide[:1]
    bare = drive_batched(agent, driver, preset_name, seeds, details=False, **kw)
    assert bare == [{**r, "trace": [], "states": []} for r in wide]


def test_a_compacted_scene_goes_on_as_before():
    """compact(keep): the kept envs' episodes go on bit for bit (every per-env array taken along, in its
    layout), the others gone."""
    import numpy as np
    from narrow_road.scenario.batched.sim import BatchedScene
    from narrow_road.scenario.road import preset
    cfg = preset("passing-place")
    for driver in ("grid:study", "mixed"):
        a, b = BatchedScene(9, cfg, driver), BatchedScene(9, cfg, driver)
        for sc in (a, b):
            sc.reset_envs(np.arange(9), list(range(20, 29)))
        acts = np.random.default_rng(0).choice(4, size=(30, 9), p=[0.6, 0.2, 0.1, 0.1])
        keep = np.array([7, 2, 5])
        for t in range(30):
            if t == 12:
                b.compact(keep)
                assert b.n == 3 and b.x.T.flags.c_contiguous and b.impact.transpose(1, 2, 0).flags.c_contiguous
                big = [k for k, v in vars(b).items() if isinstance(v, np.ndarray) and 9 in v.shape]
                assert not big, big           # no per-env array left at the old size
            a.step(acts[t])
            b.step(acts[t][keep] if t >= 12 else acts[t])
            if t >= 12:
                for name in ("x", "y", "v", "h", "mode", "scores", "time", "min_gap", "outcome", "done"):
                    assert np.array_equal(getattr(a, name)[keep], getattr(b, name)), (driver, name, t)
                assert np.array_equal(a.cur_cells()[keep], b.cur_cells())


def test_generators_in_bulk_are_numpys():
    """seeding.generators(seeds) is [np.random.default_rng(s) for s in seeds]: the same states and draws,
    for every seed shape drive uses (an episode's seed, [seed, 1], a 63-bit draw) and their edge cases."""
    import numpy as np
    from narrow_road.scenario.batched.seeding import generators
    rng = np.random.default_rng(11)
    seeds = ([0, 1, 2 ** 32 - 1, 2 ** 32, 2 ** 63 - 1, 2 ** 64 - 1, 2 ** 70 + 3]
             + rng.integers(0, 2 ** 32, 300).tolist() + rng.integers(0, 2 ** 63, 300).tolist()
             + [[int(s), 1] for s in rng.integers(0, 2 ** 32, 300)] + [[0, 1], [2 ** 32 - 1, 1], [5], [1, 2, 3, 4, 5, 6]])
    got, want = generators(seeds), [np.random.default_rng(s) for s in seeds]
    for s, g, w in zip(seeds, got, want):
        assert g.bit_generator.state == w.bit_generator.state, s
        assert g.random(3).tolist() == w.random(3).tolist() and g.integers(2 ** 63) == w.integers(2 ** 63)
    child, want_child = got[9].bit_generator.seed_seq.spawn(2), want[9].bit_generator.seed_seq.spawn(2)
    assert [c.generate_state(2).tolist() for c in child] == [c.generate_state(2).tolist() for c in want_child]


def test_keep_heap_tunes_glibcs_malloc_once():
    """drive's malloc tuning (large temporaries kept in the heap): taken on glibc, a no-op elsewhere, and
    asked of the C library once per process (a second call returns the first answer)."""
    import ctypes
    import sys
    from narrow_road.scenario.batched import drive as bd
    first = bd.keep_heap()
    assert bd.keep_heap() is first
    glibc = sys.platform.startswith("linux") and hasattr(ctypes.CDLL(None), "gnu_get_libc_version")
    assert first is glibc


def test_pilot_generators_made_when_read_are_numpys():
    """The lazily made pilots' generators are ``default_rng([seed, 1])`` of each env's current episode, made
    (in bulk) only when read, through a restart and a compaction."""
    import numpy as np
    from narrow_road.scenario.batched.drive import _PilotGenerators
    g = _PilotGenerators(4)
    g.start([0, 1, 2, 3], [10, 11, 12, 13])
    assert g.gen == [None] * 4
    first = g[2]
    assert all(h is not None for h in g.gen)          # all the unmade ones at once
    assert first.random(3).tolist() == np.random.default_rng([12, 1]).random(3).tolist()
    g.start([2], [99])                                 # a new episode in env 2: a fresh generator of its seed
    kept = g.keep([3, 2])
    assert len(kept) == 2 and kept[0] is g.gen[3]
    assert kept[1].random(2).tolist() == np.random.default_rng([99, 1]).random(2).tolist()


def test_first_draws_computed_from_the_seeds_are_numpys():
    """A seeded env's first ``integers(2 ** 63)`` (its driver's seed) is computed from its seed without the
    generator: the same numbers as numpy's for thousands of seeds of one and two words; an episode that goes
    on without a new seed draws on from the same generator, as the single env's ``np_random`` does."""
    import numpy as np
    from narrow_road.scenario.batched.seeding import first_integers63
    from narrow_road.scenario.batched.sim import BatchedScene
    from narrow_road.scenario.road import preset
    seeds = list(range(2000)) + [2 ** 32 - 1, 2 ** 32, 2 ** 40 + 3, 2 ** 63 + 5, [4, 1]]
    assert first_integers63(seeds) == [int(np.random.default_rng(s).integers(2 ** 63)) for s in seeds]
    sc = BatchedScene(3, preset("passing-place"), "pusher", {})
    sc.reset_envs([0, 1, 2], [5, 6, 7])
    sc.reset_envs([1, 2], [None, 8])                    # env 1 goes on, env 2 starts seed 8
    ref = BatchedScene(3, preset("passing-place"), "pusher", {})     # the same through made generators
    ref.np_random = [np.random.default_rng(s) for s in (5, 6, 7)]
    ref.reset_envs([0, 1, 2])
    ref.np_random[2] = np.random.default_rng(8)
    ref.reset_envs([1, 2])
    for i in range(3):
        assert sc.env_generators([i])[0].bit_generator.state == ref.np_random[i].bit_generator.state, i
        assert sc.rngs[i].bit_generator.state == ref.rngs[i].bit_generator.state, i
        assert sc.descriptions[i] == ref.descriptions[i]


def test_drive_leaves_the_garbage_collector_as_it_found_it():
    import gc
    assert gc.isenabled()
    try:
        rows = drive_batched("careful", "pusher", "passing-place", [3], details=False)
        assert gc.isenabled() and len(rows) == 1
        gc.disable()
        drive_batched("careful", "pusher", "passing-place", [3], details=False)
        assert not gc.isenabled()
    finally:
        gc.enable()
