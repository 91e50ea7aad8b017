"""Bad study exports: one line on stderr and a non-zero exit (never a traceback), or the bad game skipped."""
import json
import subprocess
import sys


def _replay(path):
    return subprocess.run([sys.executable, "-c", "from narrow_road.cli import main; main()", "replay", str(path)],
                          capture_output=True, text=True, timeout=120)


def test_deep_nesting_and_huge_numbers_are_one_line_errors(tmp_path):
    nest = tmp_path / "nest.json"
    nest.write_text("[" * 100000 + "]" * 100000)
    huge = tmp_path / "huge.json"
    huge.write_text(json.dumps({"all-games": {"g1": {"behavior": "randomBehavior", "redScore": 10 ** 400,
                                                     "blueScore": 1, "log": [None, {"red": "from: a1, action: right",
                                                                              "blue": "from: a6, action: left"}]}}}))
    for p in (nest, huge):
        r = _replay(p)
        assert r.returncode != 0
        assert "Traceback" not in r.stderr and r.stderr.strip().count("\n") == 0, r.stderr


def test_a_log_key_far_past_its_moves_is_skipped_not_allocated(tmp_path):
    p = tmp_path / "log.json"
    p.write_text(json.dumps({"all-games": {"g1": {"behavior": "x", "redScore": 1, "blueScore": 1,
                                                  "log": {"999999999": {"red": "from: a1, action: right"}}}}}))
    r = _replay(p)
    assert "Traceback" not in r.stderr
