"""RL environments and baselines: GridRoad-v0 (:mod:`.grid_env`), the two-player PettingZoo envs
(grid: :mod:`.pettingzoo_env`, continuous scenario: :mod:`.pettingzoo_scenario`), the human-side env
(:mod:`.human_env`), the native vector envs (grid: :mod:`.grid_vector`, continuous road on the batched
scene: :mod:`.narrow_vector`, SB3's adapter: :mod:`.vec`), SB3 training (:mod:`.train`) and trained
policies (:mod:`.policies`, SPEC ``sb3:``; loaded by :mod:`.safe_load`, their folders and manifests are
:mod:`narrow_road.policy_folders`).  Sweeps are :mod:`narrow_road.experiments.sweep` (this package registers
their training cells); behaviour-cloned players live in :mod:`narrow_road.humans.bc`.
Importing this package is light: torch and SB3 load only when used."""
from narrow_road.rl import specs  # noqa: F401  (registers the sb3: SPECs)
