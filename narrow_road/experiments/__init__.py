"""Experiments: the batched evaluation engine (:mod:`.engine`, its chain fast path :mod:`.chain` and
the plain loop :mod:`.plain`), parallel runs, statistics (:mod:`.stats`), tables and the reproduction
report (:mod:`.report`).  Models of people live in :mod:`narrow_road.humans`."""
