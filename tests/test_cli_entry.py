"""The console script's end (narrow_road.cli.entry): after a plain command that ran to its end the process
ends without the interpreter's teardown - its output flushed, its atexit handlers run, exit code 0 - and every
other end (an error, a thread still running) is the ordinary one."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# a module-level object whose __del__ runs only in the interpreter's teardown; an atexit handler and a
# weakref finalizer, which must run either way
PRELUDE = """
import atexit, os, sys, threading, time, weakref
class Marker:
    def __del__(self, write=os.write):     # (bound now: the module's names are wiped in the teardown)
        write(2, b'TEARDOWN\\n')
marker = Marker()
atexit.register(lambda: sys.stderr.write('ATEXIT\\n'))
class Box: pass
box = Box()
weakref.finalize(box, lambda: sys.stderr.write('FINALIZER\\n'))
"""


def _run(body: str, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT), COLUMNS="200")
    code = PRELUDE + body + "\nsys.argv = ['narrow-road', *sys.argv[1:]]\nfrom narrow_road.cli import entry\nentry()\n"
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=120,
                          env=env)


EVALUATE = ["evaluate", "--agent", "careful", "--humans", "mixed", "--episodes", "30", "--json"]


def test_a_plain_command_ends_without_the_teardown_after_its_output_and_atexit_handlers():
    r = _run("", *EVALUATE)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["summaries"][0]["agent"] == "careful"     # all of stdout was written
    assert "ATEXIT" in r.stderr and "FINALIZER" in r.stderr, r.stderr
    assert "TEARDOWN" not in r.stderr, r.stderr                          # the interpreter's teardown skipped


def test_a_running_thread_or_an_error_ends_the_ordinary_way():
    r = _run("import narrow_road.cli.evaluation_run as er\n"
             "run = er.run_evaluate\n"
             "def with_a_thread(**kw):\n"      # the command starts a thread that outlives it
             "    run(**kw)\n"
             "    threading.Thread(target=lambda: (time.sleep(0.2), print('THREAD DONE', flush=True))).start()\n"
             "er.run_evaluate = with_a_thread\n", *EVALUATE)
    assert r.returncode == 0, r.stderr
    assert r.stdout.rstrip().endswith("THREAD DONE")                     # the interpreter waited for the thread
    assert "ATEXIT" in r.stderr and "TEARDOWN" in r.stderr, r.stderr
    r = _run("", "evaluate", "--agent", "careful", "--humans", "no-such-humans", "--json")
    assert r.returncode != 0 and r.stdout == ""
    assert r.stderr.startswith("error: ") and "Traceback" not in r.stderr, r.stderr
    assert "ATEXIT" in r.stderr and "TEARDOWN" in r.stderr, r.stderr
