"""``narrow-road play``: the oncoming car at the keyboard, under SDL's offscreen driver with scripted keys;
a clear error on a machine with no display."""
from __future__ import annotations

import pytest
from typer.testing import CliRunner

from narrow_road.cli import app as cli


def test_no_display_is_a_clear_error(monkeypatch, tmp_path):
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"):
        monkeypatch.delenv(var, raising=False)
    res = CliRunner().invoke(cli, ["play", "--agent", "careful", "--out", str(tmp_path / "p")])
    assert res.exit_code != 0 and res.output.startswith("error: no display"), res.output
    assert "Traceback" not in res.output and not (tmp_path / "p").exists()


def test_keyboard_drives_the_oncoming_car(monkeypatch, tmp_path):
    pygame = pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "offscreen")
    from narrow_road.data.io import read_dataset
    from narrow_road.data.replay import replay
    from narrow_road.recording.stream import read_recording
    from narrow_road.study.play import play

    # drive on, stop at the 3rd step, drive on again at the 12th; then Esc in the second episode
    keys = {0: [pygame.K_RIGHT], 3: [pygame.K_SPACE], 12: [pygame.K_RIGHT]}
    episode = {"k": 0}

    def script(step):
        if step == 0:
            episode["k"] += 1
        if episode["k"] == 2 and step == 2:
            return [pygame.K_ESCAPE]
        return keys.get(step, [])
    res = play("careful", "passing-place", 2, 3, tmp_path, speed=0, key_script=script)
    first, second = res["episodes"]
    assert first["outcome"] in ("passed", "collision", "deadlock", "timeout") and second["outcome"] == "aborted"
    assert res["keys"] == 5                      # 3 in the first episode, Right and Esc in the second
    ds = read_dataset(tmp_path / "play.jsonl")
    (g,) = ds.games
    assert g.extra["continuous"] and g.extra["driver_spec"] == "keyboard" and g.behavior == "careful"
    assert g.game_id == "play-passing-place-3"
    # the human's grid log: it drove on from a1, then stopped (stay) for a while, then drove on
    from narrow_road.grid.rules import ADVANCE, STAY
    ha = list(g.human_actions)
    assert ha[0] == ADVANCE and STAY in ha[1:] and ha.count(ADVANCE) >= 3
    assert replay(ds).n == 1                      # a valid grid game the toolkit's readers replay
    rows = read_recording(tmp_path / "play-0.rrd")
    assert any("episode/0" in k for k in rows)
    assert (tmp_path / "play-1.rrd").exists()     # the aborted episode's recording is kept
