"""The continuous road batched: N episodes of :class:`~narrow_road.scenario.env.NarrowRoadEnv` as numpy arrays.

:mod:`.sim` (:class:`BatchedScene`) holds both cars' kinematics (highway-env's kinematic bicycle model and
its lateral controller, computed as highway-env computes them), the manoeuvre controller with its safety
envelope, the grid abstraction, the scripted and grid-lifted drivers, collisions (highway-env's separating
axis test), rewards and termination, for N envs at once; :mod:`.config` builds one from a NarrowRoad-v0 config and :mod:`.drive` runs
``narrow-road drive`` / ``fidelity`` episodes on it.  This package is the simulation kernel only: the
native vector envs that expose it to RL (``narrow_road/NarrowRoad-v0``'s ``vector_entry_point`` and the
pilot-epoch decision env, with autoreset) are :mod:`narrow_road.rl.narrow_vector`, and its SB3 ``VecEnv``
adapter :mod:`narrow_road.rl.vec` - a floor above, so nothing here imports :mod:`narrow_road.rl`.

The highway-env single env stays the reference: ``tests/test_scenario_batched.py`` steps both from the same
seeds and compares states, observations, rewards and outcomes.
"""
