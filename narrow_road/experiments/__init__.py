"""experiments."""
from narrow_road.experiments import players, populations  # noqa: F401,E402  (registers the named populations)
