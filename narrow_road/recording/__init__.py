"""Rerun recordings of grid and continuous rollouts.

:func:`~narrow_road.recording.stream.open_recording` opens one finalised-on-exit ``.rrd`` file;
:func:`~narrow_road.recording.grid.record_grid_episodes` logs grid games,
:mod:`narrow_road.recording.scenario` continuous ones; :mod:`narrow_road.recording.blueprint` holds
the default layout.  The CLI command is ``narrow-road record``.
"""
from narrow_road.recording.stream import open_recording, read_recording  # noqa: F401
