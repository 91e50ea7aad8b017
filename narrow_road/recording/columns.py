"""Buffered columnar logging: many rows of one entity sent in one ``send_columns`` call.

``rr.log`` costs a few hundred microseconds per call (archetype conversion + one message), which
made a recorded grid game ~30x slower than an unrecorded one.  :class:`ColumnBuffer` keeps the rows
of each entity as plain Python values and sends them as columns when asked (the recorders flush an
episode when it ends, and everything in a ``finally`` clause, so a failing run still writes every
row buffered before the failure).

Each row holds exactly one instance (one point, one strip, one scalar, one text) and its explicit
time on each timeline; what does not change between rows (colours, radii, draw order, label
visibility) is logged once, statically, with :func:`log_style`.
"""
from __future__ import annotations

from collections import defaultdict

import numpy as np
import rerun as rr


class ColumnBuffer:
    """Rows per (entity, archetype, timelines); :meth:`flush` sends them as columns."""

    def __init__(self, stream: rr.RecordingStream):
        self.stream = stream
        self._rows: dict[tuple, dict[str, list]] = {}

    def add(self, entity: str, archetype, times: dict[str, float], **fields) -> None:
        """One row of ``archetype`` at ``times`` ({timeline: value}; ``step`` is a sequence,
        any other timeline a duration in seconds), one instance per field."""
        key = (entity, archetype, tuple(times))
        cols = self._rows.get(key)
        if cols is None:
            cols = self._rows[key] = defaultdict(list)
        for tl, v in times.items():
            cols["\0" + tl].append(v)
        for k, v in fields.items():
            cols[k].append(v)

    def pending(self) -> int:
        return sum(len(next(iter(c.values()))) for c in self._rows.values() if c)

    def flush(self, prefix: str | None = None) -> None:
        """Send the buffered rows (of entities under ``prefix`` only, if given) and forget them."""
        keys = [k for k in self._rows if prefix is None or k[0] == prefix or k[0].startswith(prefix + "/")]
        for key in keys:
            entity, archetype, timelines = key
            cols = self._rows.pop(key)
            indexes = [rr.TimeColumn(tl, sequence=np.asarray(cols["\0" + tl], dtype=np.int64)) if tl == "step"
                       else rr.TimeColumn(tl, duration=np.asarray(cols["\0" + tl], dtype=float))
                       for tl in timelines]
            fields = {k: (v if k in ("labels", "text", "level") else np.asarray(v))
                      for k, v in cols.items() if not k.startswith("\0")}
            self.stream.send_columns(entity, indexes=indexes, columns=archetype.columns(**fields))


def log_style(stream: rr.RecordingStream, entity: str, archetype, **fields) -> None:
    """The unchanging components of an entity (colours, radii, draw order, ...), logged statically."""
    stream.log(entity, archetype.from_fields(**fields), static=True)


__all__ = ["ColumnBuffer", "log_style"]
