"""A recording rendered by the rerun viewer itself to a PNG, under Xvfb (``xvfb-run rerun FILE --renderer
vulkan --screenshot-to out.png``; ``make test`` installs xvfb and mesa-vulkan-drivers).  Skipped, saying why,
where the machine cannot render."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

RERUN = Path(sys.executable).with_name("rerun")


def _screenshot(rrd: Path, png: Path, home: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, HOME=str(home), XDG_DATA_HOME=str(home / "data"), XDG_CONFIG_HOME=str(home / "cfg"),
               XDG_CACHE_HOME=str(home / "cache"))     # a fresh viewer state: its window size is the screen's
    return subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1600x1000x24", str(RERUN), str(rrd), "--renderer",
                           "vulkan", "--screenshot-to", str(png)], env=env, capture_output=True, text=True,
                          timeout=240)


def test_scenario_recording_renders_to_a_png_with_the_road_framed(tmp_path):
    if shutil.which("xvfb-run") is None:
        pytest.skip("xvfb-run is not installed (apt-get install xvfb mesa-vulkan-drivers; make test does)")
    if not RERUN.is_file():
        pytest.skip(f"the rerun viewer is not installed beside {sys.executable}")
    pytest.importorskip("narrow_road.recording.scenario")
    from typer.testing import CliRunner

    from narrow_road.cli import app
    rrd, png = tmp_path / "s.rrd", tmp_path / "s.png"
    r = CliRunner().invoke(app, ["record", "--agent", "bay-careful", "--driver", "yielder", "--episodes", "1",
                                 "--out", str(rrd), "--json"])
    assert r.exit_code == 0, r.output
    done = _screenshot(rrd, png, tmp_path / "home")
    if done.returncode != 0 or not png.is_file():
        if "vulkan" in (done.stderr + done.stdout).lower() or "adapter" in (done.stderr + done.stdout).lower():
            pytest.skip(f"no Vulkan adapter for the viewer here: {done.stderr.strip().splitlines()[-1:]}")
        pytest.fail(f"rerun --screenshot-to failed ({done.returncode}): {done.stderr[-2000:]}")
    import matplotlib.image as mpimg
    img = mpimg.imread(png)[..., :3]
    assert img.shape[:2] == (1000, 1600)
    # the road is drawn as a full-width strip at the top: its grey surface spans most of the width there
    grey = np.all(np.abs(img - 90 / 255) < 0.06, axis=2)
    top = grey[: img.shape[0] // 3]
    cols = np.flatnonzero(top.any(axis=0))
    assert len(cols) and cols.max() - cols.min() > 0.7 * img.shape[1], "the road does not fill the scene's width"
