"""``drive`` and ``fidelity`` on the batched scene give the rows of the highway-env episodes, seed for seed."""
import pytest

from narrow_road.scenario.evaluate import drive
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
    for g, s in zip(sc.np_random, [0, 7, 123456789]):
        want, _ = seeding.np_random(s)
        assert g.bit_generator.state == want.bit_generator.state and g.random() == want.random()
