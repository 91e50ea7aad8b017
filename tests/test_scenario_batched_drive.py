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
