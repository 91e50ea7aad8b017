"""Write narrow_road/planning/planned_agents.npz: the default planning agents solved ahead of time.

    python scripts/ship_planned.py

Solves every name of ``narrow_road.planning.agents.PLANNED`` the normal way (the default model fitted on
the study export found now, sarl's beta from it) and stores the solutions with the export's SHA-256 and
the fingerprint of the code that computed them (see :mod:`narrow_road.planning.shipped`).  Run it after
changing any of ``narrow_road.planning.shipped.SOURCES``; ``tests/test_planning_shipped.py`` says when.
"""
from __future__ import annotations

from narrow_road.data.study import default_export_path
from narrow_road.planning import agents, shipped

if __name__ == "__main__":
    export = default_export_path()
    if export is None:
        raise SystemExit("no study export found (set NARROW_ROAD_STUDY_EXPORT)")
    path = shipped.write(agents.solve_defaults(), export)
    print(f"wrote {path} (from {export})")
