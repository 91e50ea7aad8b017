"""Read a recording's blueprint back: the views' classes, origins and content queries."""
from __future__ import annotations

from rerun.chunk import RrdReader


def blueprint_views(path) -> list[dict]:
    """One dict per view of the file's blueprint: class, origin, queries."""
    r = RrdReader(path)
    (bp,) = r.blueprints()
    views: dict[str, dict] = {}
    for chunk in r.store(store=bp).stream():
        parts = chunk.entity_path.strip("/").split("/")
        if parts[0] != "view":
            continue
        v = views.setdefault(parts[1], {"class": None, "origin": None, "queries": []})
        rb = chunk.to_record_batch()
        names = rb.schema.names
        if "ViewBlueprint:class_identifier" in names:
            v["class"] = rb.column("ViewBlueprint:class_identifier").to_pylist()[-1][0]
        if "ViewBlueprint:space_origin" in names:
            v["origin"] = rb.column("ViewBlueprint:space_origin").to_pylist()[-1][0]
        if "ViewContents:query" in names:
            v["queries"] = rb.column("ViewContents:query").to_pylist()[-1]
    return list(views.values())


def matches(query: str, origin: str, entities) -> bool:
    """Whether a content query (``/a/**``, ``$origin/**``, exact path) matches any entity."""
    q = query.replace("$origin", origin.rstrip("/"))
    if q.endswith("/**"):
        base = q[:-3] or "/"
        return any(e == base or e.startswith(base.rstrip("/") + "/") for e in entities)
    return q in entities


def check_blueprint_points_at_data(path, entities) -> list[dict]:
    """Every view's queries match recorded entities; returns the views."""
    views = blueprint_views(path)
    assert views, "no views in the blueprint"
    for v in views:
        for q in v["queries"]:
            assert matches(q, v["origin"], entities), (v, q)
    return views
