"""The continuous scenario: the grid game lifted into highway-env kinematics.

:mod:`.road` (ScenarioConfig, presets, the highway-env road), :mod:`.controller` (manoeuvre -> lane and
speed targets), :mod:`.abstraction` (continuous state -> grid cells, decision epochs, fidelity check),
:mod:`.drivers` (human-like oncoming drivers), :mod:`.policies` (small bay-aware grid policies),
:mod:`.env` (``NarrowRoadEnv``, gym id ``narrow_road/NarrowRoad-v0``) and :mod:`.evaluate` (headless
episodes, summaries, records).  Submodules import highway-env; this package file does not.
"""

# the oncoming driver wherever one is optional (NarrowRoad-v0 and its batched twins, drive, record, train on
# the road): the study's people as the validated humans SPEC ``study`` models them, through the grid pilot
DEFAULT_DRIVER = "grid:study"
