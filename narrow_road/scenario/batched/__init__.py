"""The continuous road batched: N episodes of :class:`~narrow_road.scenario.env.NarrowRoadEnv` as numpy arrays.

:mod:`.sim` (:class:`BatchedScene`) holds both cars' kinematics (highway-env's kinematic bicycle model and
its lateral controller, computed as highway-env computes them), the manoeuvre controller with its safety
envelope, the grid abstraction, the scripted and grid-lifted drivers, collisions (highway-env's separating
axis test), rewards and termination, for N envs at once.  :mod:`.vector` exposes it as the native vector env
of ``narrow_road/NarrowRoad-v0`` (``gymnasium.make_vec(id, num_envs=N, vectorization_mode=
"vector_entry_point")``) and of the pilot-epoch decision env, with autoreset and an SB3 ``VecEnv`` adapter;
:mod:`.drive` runs ``narrow-road drive`` / ``fidelity`` episodes on it.

The highway-env single env stays the reference: ``tests/test_scenario_batched.py`` steps both from the same
seeds and compares states, observations, rewards and outcomes.
"""
