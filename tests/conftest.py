"""Shared fixtures: where the study export lives (read from ../shared, never copied here)."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

# CLI output is checked for phrases: a wide console so that rich does not wrap them on narrow terminals
# (read by rich when narrow_road.cli creates its consoles, so set before any test imports it)
os.environ["COLUMNS"] = "200"
# ... and the CLI's consoles are made on first use and keep the width they saw then: make them now, so that a
# test that invokes the CLI with a narrower COLUMNS (CliRunner(env=...)) cannot narrow the tables of every
# later test in the same worker (the fidelity table's headers folded when test_cli_vocabulary ran first)
import narrow_road.cli.common as _cli_common  # noqa: E402

_cli_common.console  # noqa: B018

# BLAS on one thread, as the toolkit runs it (narrow_road/__init__.py: the same setdefault, so an
# OPENBLAS_NUM_THREADS given wins): that only reaches a process that has not loaded numpy yet, and the test
# modules import numpy before narrow_road, so the tests ran OpenBLAS with a worker thread per core, whose
# wake-ups on 2 shared cores cost most of a small L-BFGS fit's time (tests/test_humans_adaptive.py: 3x)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]


def study_export_path() -> Path | None:
    env = os.environ.get("NARROW_ROAD_STUDY_EXPORT")
    candidates = [Path(env)] if env else []
    candidates.append(ROOT.parent / "shared" / "data" / "seed-study" / "road-game-export.json")
    for p in candidates:
        if p.is_file():
            return p
    return None


@pytest.fixture(scope="session")
def study_export() -> Path:
    p = study_export_path()
    if p is None:
        pytest.skip("study export not found (set NARROW_ROAD_STUDY_EXPORT)")
    return p


@pytest.fixture(autouse=True)
def _strict_rerun(request):
    """In the recording tests: rerun logs bad archetype arguments as warnings by default; make them errors."""
    if not request.module.__name__.split(".")[-1].startswith("test_recording"):
        yield
        return
    import rerun as rr
    old = rr.strict_mode()
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(old)


@pytest.fixture(scope="session")
def ray_local():
    """One local Ray cluster (2 CPUs, on 127.0.0.1) for the whole session: starting one costs 5-30 s, so
    tests that need Ray share it (a RayExecutor joins an initialised Ray and leaves it running)."""
    ray = pytest.importorskip("ray", reason="Ray is not installed (optional extra: pip install 'narrow-road[ray]')")
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False,
                 _node_ip_address="127.0.0.1")
    yield ray
    if started:
        ray.shutdown()
