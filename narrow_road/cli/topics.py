"""The command line's topic modules, one static import each: what the lazy group runs to build a command.

:data:`narrow_road.cli.app.COMMANDS` names each command's topic module; :func:`load_topic` imports it
(each registers its commands on :data:`narrow_road.cli.app.app`).  The imports are written out, not made
from the name, so the import graph ``tests/test_layers.py`` checks sees every edge; they sit inside the
function because every topic module loads numpy and more (``narrow-road --help`` imports none of them),
and in this module - which no topic imports - so the group and its topics form no import cycle.
``narrow_road/cli/__init__.py`` hands :func:`load_topic` to the group (:func:`narrow_road.cli.app.set_topic_loader`).
"""
from __future__ import annotations


def load_topic(module: str) -> None:
    """Import the topic module ``narrow_road.cli.<module>`` (a name of :data:`~narrow_road.cli.app.COMMANDS`)."""
    if module == "agents":
        import narrow_road.cli.agents  # noqa: F401 - loads numpy (heavy): only when one of its commands runs
    elif module == "data":
        import narrow_road.cli.data  # noqa: F401 - loads numpy (heavy): only when one of its commands runs
    elif module == "demo":
        import narrow_road.cli.demo  # noqa: F401 - loads numpy (heavy): only when one of its commands runs
    elif module == "evaluation":
        import narrow_road.cli.evaluation  # noqa: F401 - loads numpy (heavy): only when its command runs
    elif module == "experiments":
        import narrow_road.cli.experiments  # noqa: F401 - loads numpy (heavy): only when one of its commands runs
    elif module == "experiments_pop":
        import narrow_road.cli.experiments_pop  # noqa: F401 - loads numpy (heavy): only when its commands run
    elif module == "models":
        import narrow_road.cli.models  # noqa: F401 - loads numpy (heavy): only when one of its commands runs
    elif module == "planning":
        import narrow_road.cli.planning  # noqa: F401 - loads numpy (heavy): only when one of its commands runs
    elif module == "recording":
        import narrow_road.cli.recording  # noqa: F401 - loads numpy (heavy): only when one of its commands runs
    elif module == "rl":
        import narrow_road.cli.rl  # noqa: F401 - loads numpy, gymnasium (heavy): only when its commands run
    elif module == "scenario":
        import narrow_road.cli.scenario  # noqa: F401 - loads numpy (heavy): only when one of its commands runs
    elif module == "study":
        import narrow_road.cli.study  # noqa: F401 - loads numpy (heavy): only when one of its commands runs
    elif module == "validation":
        import narrow_road.cli.validation  # noqa: F401 - loads numpy (heavy): only when one of its commands runs
    else:
        raise KeyError(f"no topic module {module!r} in narrow_road.cli (add its import to {__name__})")


__all__ = ["load_topic"]
