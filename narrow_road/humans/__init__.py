"""Every model of people in one place: the paper's Laplace-rule model of the human's moves
(:mod:`.laplace`), scripted player types (:mod:`.players`) and populations of them (:mod:`.populations`),
their maximum-likelihood calibration on the study's games (:mod:`.calibrate`), behaviour-cloned players
(:mod:`.bc`) and the held-out log-likelihood comparison of all of them (:mod:`.likelihood`); the
feature-based conditional models (:mod:`.features`, :mod:`.conditional`, fitted with the exact outcome
chain of :mod:`.outcomes`), ensembles of models (:mod:`.ensemble`), people who adapt to the agent
within a game (:mod:`.adaptive`), one or two latent traits per game (:mod:`.random_effects`, :mod:`.two_traits`) and the shipped default ``study`` (:mod:`.study_model`, whose docstring records what the leave-one-agent-out validation showed).

Importing this package registers the humans SPECs: the named populations, ``study``, ``pop:PATH``,
``model:PATH`` (a Laplace model JSON, a conditional model, an ensemble or a BC player: the file's
``format`` says which) and ``bc:PATH`` (a behaviour-cloned player).
"""
from narrow_road.data import safejson
from narrow_road.humans import populations  # noqa: F401  (registers the named populations and pop:)
from narrow_road.humans import study_model  # noqa: F401  (registers study)
from narrow_road.humans import random_effects  # noqa: F401  (registers the trait recipe)
from narrow_road.humans import two_traits  # noqa: F401  (registers the recipe trait-2d)
from narrow_road.humans import adaptive  # noqa: F401  (registers the recipe adaptive)
from narrow_road.humans import lapse  # noqa: F401  (registers the recipes trait-lapse, trait-pulled)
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
