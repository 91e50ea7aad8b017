"""Human models: the paper's Laplace-rule model of the human's moves (fit, score, save/load,
cross-validation).  Importing this package registers the humans SPEC prefix ``model:PATH``."""
from narrow_road.models.laplace import (CVResult, LaplaceModel, LogLikelihood, ModelError,  # noqa: F401
                                        cross_validate)
from narrow_road.registry import register_humans_prefix


@register_humans_prefix("model", "PATH (a Laplace model JSON written by `narrow-road fit`)")
def _model_humans(rest: str, cfg, **kw):
    m = LaplaceModel.load(rest)
    m._check_cfg(cfg)
    return m


__all__ = ["LaplaceModel", "LogLikelihood", "CVResult", "ModelError", "cross_validate"]
