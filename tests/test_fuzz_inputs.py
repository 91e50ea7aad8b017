"""Bad input never crashes and nothing is lost: crafted files for every reader, bad parameters at the
door, the envs' API, and the command line's one-line errors (a bounded number of hypothesis examples)."""
from __future__ import annotations

import copy
import io
import json
import sys
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from narrow_road.data import safejson
from narrow_road.data.io import DatasetError, read_dataset, write_dataset
from narrow_road.data.study import ExportError, read_export
from narrow_road.grid.rules import AGENT, HUMAN, GameConfigError, GridConfig

FAST = settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))

MOVES = [None, {"red": "from: a1, action: right", "blue": "from: a6, action: left"},
         {"red": "from: a2, action: right", "blue": "from: a5, action: left"}]


def _game(**kw):
    """A short well-formed (unscored-free) entry: 2 moves, both players advancing."""
    return {"behavior": "carefulBehavior", "log": copy.deepcopy(MOVES), "redScore": -2, "blueScore": -2, **kw}


def _export(tmp_path, doc, name="export.json") -> Path:
    p = tmp_path / name
    p.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return p


# ---- the strict JSON reader ----------------------------------------------------------------------

JSON = st.recursive(st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=False, allow_infinity=False)
                    | st.text(max_size=5),
                    lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=4), c, max_size=4),
                    max_leaves=20)


@FAST
@given(JSON)
def test_safejson_reads_what_json_reads(doc):
    assert safejson.loads(json.dumps(doc)) == json.loads(json.dumps(doc))


@pytest.mark.parametrize("text,msg", [("[" * 5000 + "]" * 5000, "nested 5000 levels"),
                                      ('{"a": NaN}', "NaN is not JSON"), ('{"a": 1, "a": 2}', "duplicate key 'a'"),
                                      ("{", "not JSON")])
def test_safejson_refuses_in_one_line(text, msg):
    with pytest.raises(safejson.JSONFileError, match=msg) as e:
        safejson.loads(text, "f.json")
    assert "\n" not in str(e.value) and str(e.value).startswith("f.json")


def test_safejson_huge_integers_become_non_finite_floats():
    d = safejson.loads('{"a": ' + "9" * 500 + ', "b": 12}')
    assert d["a"] == float("inf") and d["b"] == 12 and isinstance(d["b"], int)


# ---- the study export reader ---------------------------------------------------------------------

def test_export_reader_skips_each_bad_entry_with_a_reason_and_keeps_the_good(tmp_path):
    games = {"good": _game(),
             "huge-score": _game(redScore=10**400),
             "huge-log-key": _game(log={"1": MOVES[1], "999999999": MOVES[2]}),
             "arabic-digit": _game(log=[None, {"red": "from: a\u0661, action: right", "blue": "from: a6, action: left"}]),
             "wrong-kind": _game(log=[None, {"red": ["x"], "blue": 3}]),
             "[/]": _game()}
    text = json.dumps({"all-games": games})
    # a duplicate game id inside all-games and a second all-games key (with one new game)
    text = text[:-2] + ', "good": ' + json.dumps(_game(redScore=5)) + '}, "all-games": {"second": ' + \
        json.dumps(_game()) + "}}"
    ex = read_export(_export(tmp_path, text))
    kept = {g.game_id for g in ex.games}
    reasons = {s.game_id: s.reason for s in ex.skipped}
    assert kept == {"good", "[/]", "second"}
    assert next(g for g in ex.games if g.game_id == "good").human_score == -2.0   # the first copy is kept
    assert "duplicate game id" in reasons["good"]
    assert "finite number" in reasons["huge-score"]
    assert "not a move number" in reasons["huge-log-key"]
    assert "malformed cell" in reasons["arabic-digit"]
    assert "unparseable move" in reasons["wrong-kind"]


@pytest.mark.parametrize("doc,msg", [("[" * 3000 + "]" * 3000, "nested"), ("[]", "top level"),
                                     ({"x": 1}, "no 'all-games'"), ("", "not JSON")])
def test_export_reader_bad_files_are_one_clear_error(tmp_path, doc, msg):
    with pytest.raises(ExportError, match=msg):
        read_export(_export(tmp_path, doc))


def test_a_folder_given_as_a_file_is_one_clear_error(tmp_path):
    from narrow_road.humans.laplace import LaplaceModel, ModelError
    with pytest.raises(ExportError, match="is a folder"):
        read_export(tmp_path)
    with pytest.raises(ModelError, match="is a folder"):
        LaplaceModel.load(tmp_path)


WEIRD = st.sampled_from([10**400, -10**30, "[/]", "999999999", True, None, [], {}, "b\u0661", 6.7, -1, "",
                         [[[]]], {"999999999": 1}, float("inf")])


def _mutate(doc, data, k=2):
    doc = copy.deepcopy(doc)
    for _ in range(k):
        paths = []

        def walk(o, path, depth=0):
            if depth > 6:
                return
            items = o.items() if isinstance(o, dict) else enumerate(o) if isinstance(o, list) else ()
            for key, v in items:
                paths.append(path + [key])
                walk(v, path + [key], depth + 1)
        walk(doc, [])
        if not paths:
            return doc
        path = data.draw(st.sampled_from(paths))
        o = doc
        for key in path[:-1]:
            o = o[key]
        val = copy.deepcopy(data.draw(WEIRD))     # WEIRD's lists and dicts are shared: a copy, or a later
        # mutation writes into the constant itself (a circular document, or the next example's strategy changed)
        o[path[-1]] = val if not (isinstance(val, float) and val == float("inf")) else 1e308
    return doc


@FAST
@given(st.data())
def test_export_reader_never_crashes_on_mutated_entries(tmp_path_factory, data):
    doc = {"all-games": {f"g{i}": _game() for i in range(3)}, "carefulBehavior": {"a6 a1,a-9 a-9": "left"}}
    bad = _mutate(doc, data)
    p = _export(tmp_path_factory.mktemp("x"), bad)
    try:
        ex = read_export(p)
    except ExportError:
        return
    games = bad.get("all-games")
    if isinstance(games, dict):        # every entry is kept or skipped with a reason, none lost
        assert len(ex.games) + len(ex.skipped) == len(games)


# ---- the other readers: each raises only its own one-line error --------------------------------

@pytest.fixture(scope="module")
def files(tmp_path_factory):
    from narrow_road.humans.laplace import LaplaceModel
    from narrow_road.registry import make_humans
    t = tmp_path_factory.mktemp("files")
    ex = read_export(_export(t, {"all-games": {f"g{i}": _game() for i in range(3)}}))
    write_dataset(ex.dataset, t / "ds.jsonl")
    out = {"jsonl": (t / "ds.jsonl").read_text().splitlines()}
    m = LaplaceModel.fit(ex.dataset)
    out["model"] = m.to_json()
    out["pop"] = make_humans("mixed").to_spec()
    out["bc"] = json.loads((Path(__file__).resolve().parents[1] / "policies" / "bc-study.json").read_text())
    return out


def _readers():
    from narrow_road.humans.bc import BCError, load_bc
    from narrow_road.humans.laplace import LaplaceModel, ModelError
    from narrow_road.humans.players import PlayerSpecError
    from narrow_road.humans.populations import Population
    return {"model": (lambda p: LaplaceModel.load(p), ModelError),
            "pop": (lambda p: Population.load(p).reset(GridConfig(), HUMAN, 3, np.random.default_rng(0)),
                    PlayerSpecError),
            "bc": (lambda p: load_bc(p, GridConfig()), BCError)}


@pytest.mark.parametrize("kind", ["model", "pop", "bc"])
# no example database: Hypothesis keys it by the test function, so an example saved for one kind's document
# replayed on another kind's draws a different path list and fails as FlakyStrategyDefinition (seen)
@settings(max_examples=15, deadline=None, suppress_health_check=list(HealthCheck), database=None)
@given(data=st.data())
def test_json_readers_raise_only_their_own_error(files, tmp_path_factory, kind, data):
    fn, err = _readers()[kind]
    p = tmp_path_factory.mktemp(kind) / "f.json"
    p.write_text(json.dumps(_mutate(files[kind], data)))
    try:
        fn(p)
    except err as e:
        assert "\n" not in str(e).strip()


@pytest.mark.parametrize("kind", ["model", "pop", "bc"])
def test_json_readers_refuse_deep_nesting_and_nan(tmp_path, kind):
    fn, err = _readers()[kind]
    for text in ("[" * 3000 + "]" * 3000, '{"n": NaN}'):
        (tmp_path / "f.json").write_text(text)
        with pytest.raises(err):
            fn(tmp_path / "f.json")


@FAST
@given(st.data())
def test_jsonl_reader_skips_bad_records_keeps_good(files, tmp_path_factory, data):
    lines = list(files["jsonl"])
    j = data.draw(st.integers(1, len(lines) - 1))
    recs = [json.loads(x) for x in lines[1:]]
    recs[j - 1] = _mutate(recs[j - 1], data, 1)
    p = tmp_path_factory.mktemp("j") / "d.jsonl"
    p.write_text("\n".join([lines[0]] + [json.dumps(r) for r in recs]) + "\n")
    ds = read_dataset(p)
    assert len(ds.games) >= len(recs) - 1       # every untouched record is kept


def test_jsonl_duplicate_ids_and_wrong_kinds(files, tmp_path):
    lines = list(files["jsonl"])
    rec = json.loads(lines[1])
    bad = dict(rec, game_id="other", agent_cells=[{"x": 1}] * len(rec["agent_cells"]))
    big = dict(rec, game_id="big", n=10**6)
    listed = dict(rec, game_id="listed", outcome=[])          # an unhashable outcome (found by hypothesis)
    p = tmp_path / "d.jsonl"
    p.write_text("\n".join([lines[0], lines[1], lines[1], json.dumps(bad), json.dumps(big), json.dumps(listed),
                            "[" * 1000 + "]" * 1000]) + "\n")
    ds = read_dataset(p)
    reasons = " | ".join(s.reason for s in ds.skipped)
    assert [g.game_id for g in ds.games] == [rec["game_id"]]
    for want in ("duplicate game id", "list of strings", "n = 1000000 is larger", "nested", "outcome [] is not"):
        assert want in reasons, (want, reasons)
    (tmp_path / "h.jsonl").write_text('{"format": "narrow-road-dataset", "version": 1, "skipped": -1}\n')
    assert read_dataset(tmp_path / "h.jsonl").games == []
    with pytest.raises(DatasetError, match="nested"):
        (tmp_path / "x.jsonl").write_text("[" * 1000 + "]" * 1000 + "\n")
        read_dataset(tmp_path / "x.jsonl")


# ---- parameters at the door ----------------------------------------------------------------------

@pytest.mark.parametrize("kw", [dict(n=6.7), dict(n=10**6), dict(n=True), dict(bays=("1",)), dict(max_steps=2.5),
                                dict(step="x")])
def test_grid_config_rejects_bad_values(kw):
    with pytest.raises(GameConfigError):
        GridConfig(**kw)


@pytest.mark.parametrize("params,msg", [({"eps": 2.0}, "outside its range"), ({"eps": float("nan")}, "finite"),
                                        ({"eps": "0.1"}, "must be a number"),
                                        ({"eps": {"uniform": [0.5, 0.1]}}, "lo > hi"),
                                        ({"eps": {"beta": [0, 1]}}, "shapes"), ({"eps": {"choice": []}}, "non-empty")])
def test_populations_validate_parameters(params, msg):
    from narrow_road.humans.players import PlayerSpecError
    from narrow_road.humans.populations import Population
    with pytest.raises(PlayerSpecError, match=msg):
        Population([{"type": "yielder", "params": params}])
    with pytest.raises(PlayerSpecError, match="bad weight"):
        Population([{"type": "yielder", "weight": "3"}])


def test_horizon_and_episode_limits():
    from narrow_road.equilibria.best_response import check_horizon
    from narrow_road.experiments.engine import EngineError, check_memory
    cfg = GridConfig()
    assert check_horizon(cfg, None) == 200
    for bad in (0, 10**9, 2.5, True):
        with pytest.raises(ValueError, match="horizon"):
            check_horizon(cfg, bad)
    with pytest.raises(EngineError, match="GB of memory"):
        check_memory(10**12, 50, True)
    assert check_memory(1000, 50, True) < 10**6


# ---- the envs' API -------------------------------------------------------------------------------

@pytest.mark.parametrize("action", [2.5, "0", True, np.array([0.0]), np.array([1, 2]), 4, -1])
def test_grid_env_rejects_non_actions(action):
    import gymnasium as gym
    env = gym.make("narrow_road/GridRoad-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)
    env.step(np.array([1]))          # SB3's form: a one-element integer array
    env.step(np.int64(1))


def test_grid_env_refuses_a_huge_board():
    import gymnasium as gym
    with pytest.raises(GameConfigError, match="larger than"):
        gym.make("narrow_road/GridRoad-v0", n=1000)


def test_pettingzoo_grid_env_rejects_a_missing_agent_action():
    from narrow_road.rl.pettingzoo_env import GridRoadParallelEnv
    env = GridRoadParallelEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="no action for live agent"):
        env.step({env.agents[0]: 0})
    with pytest.raises(ValueError, match="action"):
        env.step({a: "0" for a in env.agents})


def test_narrow_road_env_refuses_steps_before_reset_after_the_end_and_bad_actions():
    import gymnasium as gym
    env = gym.make("narrow_road/NarrowRoad-v0", config={"scenario": {"duration": 2.0}}).unwrapped
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(0)
    env.reset(seed=0)
    for bad in (2.5, "0", True):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    done, k = False, 0
    while not done and k < 50:
        _, _, term, trunc, _ = env.step(0)
        done, k = term or trunc, k + 1
    assert done
    with pytest.raises(RuntimeError, match="after the episode ended"):
        env.step(0)
    env.close()


# ---- the command line: one line, non-zero exit, no traceback -------------------------------------

def run_main(args, monkeypatch=None, env=None):
    from narrow_road.cli import main
    out, err = io.StringIO(), io.StringIO()
    code = 0
    with redirect_stdout(out), redirect_stderr(err):
        try:
            main(list(args))
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    return code, out.getvalue(), err.getvalue()


def _one_line_error(code, err):
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert code != 0 and len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in err, err


@pytest.mark.parametrize("args", [
    ["evaluate", "--agent", "careful", "--humans", "mixed", "--episodes", str(10**12)],
    ["equilibrium", "--horizon", "0"], ["equilibrium", "--horizon", str(10**9)],
    ["evaluate", "--agent", "careful", "--humans", "mixed", "--episodes", "5", "--out", "/proc/nr-test/x.jsonl"],
    ["evaluate", "--agent", "sb3:./no/such/dir", "--humans", "mixed", "--episodes", "5"],
    ["policy-seal", "policies/ppo-mixed"],
])
def test_cli_errors_are_one_line(args, monkeypatch):
    monkeypatch.chdir(Path(__file__).resolve().parents[1])
    _one_line_error(*run_main(args)[::2])


def test_cli_replay_of_a_markup_game_id_and_a_full_disk(tmp_path, monkeypatch):
    import shutil
    from collections import namedtuple
    p = _export(tmp_path, {"all-games": {"[/]": _game(), "[bold]x": _game(log=None)}})
    code, out, err = run_main(["replay", str(p)])
    assert code == 0 and "[/]" in out, err
    Usage = namedtuple("Usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda _: Usage(10**9, 10**9, 1000))
    code, out, err = run_main(["evaluate", "--agent", "careful", "--humans", "mixed", "--episodes", "5",
                               "--out", str(tmp_path / "x.jsonl")])
    _one_line_error(code, err)
    assert "free" in err and not (tmp_path / "x.jsonl").exists()


def test_cli_unexpected_errors_are_one_line_with_a_hint_and_debug_shows_them(monkeypatch):
    import narrow_road.cli.evaluation_run as cli_evaluation   # the command's work (plain and Typer paths)

    def boom(*a, **k):
        raise KeyError("surprise")
    monkeypatch.setattr(cli_evaluation, "evaluate_agents", boom)
    code, _, err = run_main(["evaluate", "--agent", "careful", "--humans", "mixed", "--episodes", "5"])
    _one_line_error(code, err)
    assert "NARROW_ROAD_DEBUG=1" in err
    monkeypatch.setenv("NARROW_ROAD_DEBUG", "1")
    with pytest.raises(KeyError):
        from narrow_road.cli import main
        main(["evaluate", "--agent", "careful", "--humans", "mixed", "--episodes", "5"])


def test_cli_json_is_strict_and_model_score_fails_without_moves(tmp_path):
    from narrow_road.cli.common import to_json
    assert json.loads(to_json({"x": float("nan"), "y": [np.float64("inf"), 1.5]})) == {"x": None, "y": [None, 1.5]}
    p = _export(tmp_path, {"all-games": {f"g{i}": _game() for i in range(3)}})
    code, _, err = run_main(["fit", str(p), "--out", str(tmp_path / "m.json")])
    assert code == 0, err
    code, _, err = run_main(["model-score", str(tmp_path / "m.json"), str(p), "--behaviors", "nobody"])
    _one_line_error(code, err)
    assert "no human moves" in err


def test_local_ray_requires_a_private_token(monkeypatch):
    import types
    from narrow_road.experiments.parallel import RayExecutor
    calls = []
    fake = types.SimpleNamespace(is_initialized=lambda: False, init=lambda **kw: calls.append(kw),
                                 shutdown=lambda: None)
    monkeypatch.setitem(sys.modules, "ray", fake)
    monkeypatch.delenv("RAY_AUTH_MODE", raising=False)
    monkeypatch.delenv("RAY_AUTH_TOKEN", raising=False)
    RayExecutor("local", 2)
    import os
    assert os.environ["RAY_AUTH_MODE"] == "token" and len(os.environ["RAY_AUTH_TOKEN"]) == 64
    assert calls and calls[0]["num_cpus"] == 2 and "address" not in calls[0]


def _fake_ray(monkeypatch):
    import types
    calls = []
    fake = types.SimpleNamespace(is_initialized=lambda: False, init=lambda **kw: calls.append(kw),
                                 shutdown=lambda: None)
    monkeypatch.setitem(sys.modules, "ray", fake)
    return calls


def _closed_port() -> int:
    import socket
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_unreachable_ray_address_fails_fast_in_one_line(monkeypatch):
    import time
    from narrow_road.experiments.parallel import ExecutorError, RayExecutor
    calls = _fake_ray(monkeypatch)
    port = _closed_port()
    t0 = time.perf_counter()
    with pytest.raises(ExecutorError, match=f"no Ray cluster answers at 127.0.0.1:{port}"):
        RayExecutor(f"127.0.0.1:{port}", 1)
    assert time.perf_counter() - t0 < 30 and calls == []   # ray.init (minutes of retries) never reached
    for bad in ("nonsense", "host:", ":6379", "host:99999", "ray://"):
        with pytest.raises(ExecutorError, match="is not HOST:PORT"):
            RayExecutor(bad, 1)
    assert calls == []
    code, _, err = run_main(["evaluate", "--agent", "careful", "--humans", "mixed", "--episodes", "10",
                             "--ray-address", f"127.0.0.1:{port}"])
    _one_line_error(code, err)
    assert "no Ray cluster answers" in err


def test_listening_ray_address_goes_on_to_ray_init(monkeypatch):
    import socket
    from narrow_road.experiments.parallel import RayExecutor
    calls = _fake_ray(monkeypatch)
    with socket.socket() as srv:
        srv.bind(("127.0.0.1", 0))
        srv.listen(1)
        port = srv.getsockname()[1]
        RayExecutor(f"ray://127.0.0.1:{port}", 1)
    assert calls and calls[0]["address"] == f"ray://127.0.0.1:{port}"
