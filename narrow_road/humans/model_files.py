"""The humans SPECs that read a file: ``model:PATH`` (a human model JSON: Laplace, conditional, an ensemble
or a BC player; the file's ``format`` says which) and ``bc:PATH`` (a behaviour-cloned player written by
``narrow-road bc``).  A SPEC provider (:data:`narrow_road.SPEC_INDEX`)."""
from __future__ import annotations

from narrow_road.data import safejson
from narrow_road.humans.bc import load_bc
from narrow_road.humans.ensemble import load_humans_file
from narrow_road.humans.laplace import LaplaceModel
from narrow_road.registry import register_humans_prefix


@register_humans_prefix("model", "PATH (a human model JSON: Laplace (`narrow-road fit`), conditional, ensemble)")
def _model_humans(rest: str, cfg, **kw):
    try:
        fmt = safejson.load_file(rest, "human model JSON file").get("format")
    except (ValueError, AttributeError):
        fmt = None   # LaplaceModel.load says what is wrong with the file
    if fmt not in (None, "narrow-road/laplace-model"):
        m = load_humans_file(rest, cfg)
        if hasattr(m, "_check_cfg"):
            m._check_cfg(cfg)
        return m
    m = LaplaceModel.load(rest)
    m._check_cfg(cfg)
    return m


@register_humans_prefix("bc", "PATH (a behaviour-cloned player written by `narrow-road bc`)")
def _bc_humans(rest, cfg, **kw):
    return load_bc(rest, cfg)
