"""The paper's agents and SARL, each a batched Policy available by name (see narrow_road.registry)."""
from narrow_road.agents import table  # noqa: F401  (registers table: SPECs)
