"""``python -m narrow_road.cli``: the same entry point as the ``narrow-road`` console script."""
from narrow_road.cli import entry

entry()
