"""RL environments and baselines: GridRoad-v0 (:mod:`.grid_env`), the two-player PettingZoo envs
(grid: :mod:`.pettingzoo_env`, continuous scenario: :mod:`.pettingzoo_scenario`), the human-side env
(:mod:`.human_env`), SB3 training (:mod:`.train`), trained policies (:mod:`.policies`, SPEC ``sb3:``)
and sweeps (:mod:`.sweep`).  Behaviour-cloned players live in :mod:`narrow_road.humans.bc`.
Importing this package is light: torch and SB3 load only when used."""
from narrow_road.rl import specs  # noqa: F401  (registers the sb3: SPECs)
