"""Every model of people in one place: the paper's Laplace-rule model of the human's moves
(:mod:`.laplace`), scripted player types (:mod:`.players`) and populations of them (:mod:`.populations`),
their maximum-likelihood calibration on the study's games (:mod:`.calibrate`), behaviour-cloned players
(:mod:`.bc`) and the held-out log-likelihood comparison of all of them (:mod:`.likelihood`).

Importing this package registers the humans SPECs: the named populations, ``pop:PATH``, ``model:PATH``
(a Laplace model JSON) and ``bc:PATH`` (a behaviour-cloned player).
"""
from narrow_road.humans import populations  # noqa: F401  (registers the named populations and pop:)
from narrow_road.humans.laplace import LaplaceModel
from narrow_road.registry import register_humans_prefix


@register_humans_prefix("model", "PATH (a Laplace model JSON written by `narrow-road fit`)")
def _model_humans(rest: str, cfg, **kw):
    m = LaplaceModel.load(rest)
    m._check_cfg(cfg)
    return m


@register_humans_prefix("bc", "PATH (a behaviour-cloned player written by `narrow-road bc`)")
def _bc_humans(rest, cfg, **kw):
    from narrow_road.humans.bc import load_bc  # bc imports scipy at module level
    return load_bc(rest, cfg)
