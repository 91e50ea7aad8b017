"""Write narrow_road/humans/study_tables.npy (+ .json): the shipped ``study`` model's move tables precomputed.

    python scripts/ship_study_tables.py

Builds the table of every participant type's move probabilities at every reachable state and step of the
default board for the conditional member of ``narrow_road/humans/study.json`` (the normal build,
:func:`narrow_road.humans.type_tables.build`) and stores it with what it was computed from (the model's
coefficients' SHA-256, the reachable states', the code's fingerprint).  Run it after refitting
``study.json`` or changing any of ``narrow_road.humans.type_tables.SOURCES``;
``tests/test_humans_type_tables.py`` says when.
"""
from __future__ import annotations

from narrow_road.grid.rules import GridConfig
from narrow_road.humans import type_tables
from narrow_road.humans.study_model import load_study


def markov_member(cfg: GridConfig):
    """The one conditional member of the shipped ``study`` without history features (what the table is for)."""
    from narrow_road.humans.conditional import ConditionalHumans
    study = load_study(cfg)
    found = [m for m in getattr(study, "members", [study])
             if isinstance(m, ConditionalHumans) and not m.uses_history]
    if len(found) != 1:
        raise SystemExit(f"study has {len(found)} conditional members without history features; the shipped "
                         "table holds exactly one (see narrow_road/humans/type_tables.py)")
    return found[0]


if __name__ == "__main__":
    cfg = GridConfig()
    member = markov_member(cfg)
    path = type_tables.write(cfg, member.theta)
    print(f"wrote {path} and {type_tables.META_PATH.name} ({member.k} types of {member.name})")
