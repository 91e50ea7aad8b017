"""Registrations of the RL package: SPECs, saved policies, sweep training (light: torch and SB3 load only
when a SPEC is built).

* agent prefix ``sb3``: ``sb3:policies/NAME``, ``sb3:NAME`` (a manifest name), ``sb3:PATH#stochastic``;
* humans prefix ``sb3``: the same for models trained on the human's side (``HumanSide-v0``);
* the trainer of the sweeps' ``kind = "train"`` cells (:func:`narrow_road.rl.train.sweep_train_cell`);
* the catalogue of ``sb3``: every shipped SB3 policy (``policies/NAME`` with a model) and its manifest.
(``bc:PATH``, a behaviour-cloned player, is registered by :mod:`narrow_road.humans`.)
"""
from __future__ import annotations

from narrow_road.experiments.sweep import register_trainer
from narrow_road.registry import register_agent_prefix, register_catalogue, register_humans_prefix
from narrow_road.files import SHIPPED_POLICIES
from narrow_road.policy_folders import PolicyLoadError, parse_spec_rest, read_manifest
from narrow_road.rl.algos import ALGOS
from narrow_road.rl.policies import load_sb3_policy
from narrow_road.rl.train import sweep_train_cell


def _load(rest, cfg, side_name):
    ref, det = parse_spec_rest(rest)
    pol = load_sb3_policy(ref, cfg, deterministic=det)
    if pol.manifest.get("side", "agent") != side_name:
        raise PolicyLoadError(f"sb3:{rest} was trained as the {pol.manifest.get('side', 'agent')}; "
                              f"it cannot play the {side_name} (valid: policies whose manifest side is "
                              f"{side_name!r})")
    return pol


@register_agent_prefix("sb3", "policies/NAME | NAME | PATH[#stochastic] (a trained SB3 model, see `narrow-road train`)")
def _sb3_agent(rest, cfg, **kw):
    return _load(rest, cfg, "agent")


@register_humans_prefix("sb3", "policies/NAME | NAME (an SB3 model trained on the human side)")
def _sb3_humans(rest, cfg, **kw):
    return _load(rest, cfg, "human")



@register_catalogue("sb3")
def _shipped_sb3() -> list[tuple[str, dict]]:
    out = []
    if SHIPPED_POLICIES.is_dir():
        for p in sorted(SHIPPED_POLICIES.iterdir()):
            if (p / "manifest.json").is_file() and (p / "model.zip").is_file():
                out.append((f"sb3:{p.name}", read_manifest(p)))
    return out


register_trainer(ALGOS, sweep_train_cell)
