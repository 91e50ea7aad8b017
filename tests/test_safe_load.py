"""Loading what a user downloads runs no code from it: crafted SB3 archives whose pickles would write a
marker file, digests in manifests, shipped names that a working-directory folder cannot shadow, resume
never loading checkpoints it did not record."""
from __future__ import annotations

import base64
import io
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from narrow_road.registry import SpecError, make_agent
from narrow_road.files import SHIPPED_POLICIES
from narrow_road.policy_folders import (PolicyLoadError, UnsafeFileError, resolve_policy_dir, seal_folder, sha256_file,
                                        verify_folder)
from narrow_road.rl.policies import load_sb3_policy

SHIPPED = [p.name for p in sorted(SHIPPED_POLICIES.iterdir()) if (p / "manifest.json").is_file()]


class Marker:
    """Unpickling this creates the file ``path`` (an ``open(path, 'w')``)."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


def _rezip(src: Path, dst: Path, edit_data=None, extra: dict | None = None, replace: dict | None = None):
    with zipfile.ZipFile(src) as zf:
        members = {i.filename: zf.read(i.filename) for i in zf.infolist()}
    if edit_data is not None:
        d = json.loads(members["data"])
        edit_data(d)
        members["data"] = json.dumps(d).encode()
    members.update(replace or {})
    members.update(extra or {})
    with zipfile.ZipFile(dst, "w") as zo:
        for k, v in members.items():
            zo.writestr(k, v)


def _crafted_folder(tmp_path: Path, name: str = "ppo-mixed", seal: bool = True, **kw) -> Path:
    folder = tmp_path / "evil"
    folder.mkdir(exist_ok=True)
    _rezip(SHIPPED_POLICIES / name / "model.zip", folder / "model.zip", **kw)
    man = json.loads((SHIPPED_POLICIES / name / "manifest.json").read_text())
    man.pop("sha256", None)
    (folder / "manifest.json").write_text(json.dumps(man))
    if seal:  # the attacker ships a matching digest: the loader must still run nothing
        seal_folder(folder)
    return folder


def _payload(marker: Path) -> str:
    return base64.b64encode(pickle.dumps(Marker(marker))).decode()


def test_plain_sb3_load_of_the_crafted_archive_does_run_code(tmp_path):
    """The control: the crafted archive really is dangerous to SB3's own loader."""
    from stable_baselines3 import PPO
    marker = tmp_path / "pwned"
    folder = _crafted_folder(tmp_path, edit_data=lambda d: d["clip_range"].update({":serialized:": _payload(marker)}))
    try:
        PPO.load(str(folder / "model.zip"), device="cpu")
    except Exception:  # noqa: BLE001 - the payload returns a file object, not a schedule
        pass
    assert marker.exists()


@pytest.mark.parametrize("key", ["policy_class", "observation_space", "clip_range", "lr_schedule",
                                 "_last_obs", "ep_info_buffer"])
def test_pickled_entries_are_never_unpickled(tmp_path, key):
    marker = tmp_path / "pwned"
    folder = _crafted_folder(tmp_path, edit_data=lambda d: d[key].update({":serialized:": _payload(marker)}))
    pol = load_sb3_policy(folder)          # the entry is rebuilt from plain data, the pickle ignored
    assert not marker.exists()
    assert pol.model.observation_space.shape == (4,)


def test_unknown_pickled_entry_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    folder = _crafted_folder(tmp_path, edit_data=lambda d: d.update(
        {"surprise": {":type:": "<class 'x'>", ":serialized:": _payload(marker)}}))
    with pytest.raises(PolicyLoadError, match="surprise.*pickled object"):
        load_sb3_policy(folder)
    assert not marker.exists()


def test_pickle_inside_a_pth_member_is_refused(tmp_path):
    import torch
    marker = tmp_path / "pwned"
    buf = io.BytesIO()
    torch.save({"weights": Marker(marker)}, buf)
    folder = _crafted_folder(tmp_path, replace={"pytorch_variables.pth": buf.getvalue()})
    with pytest.raises(PolicyLoadError, match="cannot be loaded safely"):
        load_sb3_policy(folder)
    assert not marker.exists()


def test_unexpected_member_and_non_zip_are_refused(tmp_path):
    folder = _crafted_folder(tmp_path, extra={"evil.pkl": pickle.dumps(Marker(tmp_path / "m"))})
    with pytest.raises(PolicyLoadError, match="unexpected member 'evil.pkl'"):
        load_sb3_policy(folder)
    (folder / "model.zip").write_bytes(b"not a zip")
    seal_folder(folder)
    with pytest.raises(PolicyLoadError, match="not a zip archive"):
        load_sb3_policy(folder)


def test_digest_mismatch_and_missing_digest_are_refused(tmp_path):
    folder = _crafted_folder(tmp_path)
    load_sb3_policy(folder)
    _rezip(folder / "model.zip", tmp_path / "changed.zip", replace={"system_info.txt": b"changed"})
    shutil.copy(tmp_path / "changed.zip", folder / "model.zip")     # changed after sealing
    with pytest.raises(PolicyLoadError, match="does not match its manifest"):
        load_sb3_policy(folder)
    man = json.loads((folder / "manifest.json").read_text())
    man.pop("sha256")
    (folder / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(PolicyLoadError, match="no sha256 for model.zip.*policy-seal"):
        load_sb3_policy(folder)


@pytest.mark.parametrize("text,msg", [("[1, 2]", "JSON object"), ("{" * 100000, "nested too deeply|unreadable"),
                                      ('{"sha256": {"model.zip": "abc"}}', "64 hex"),
                                      ('{"sha256": {"../x": "' + "0" * 64 + '"}}', "FILE NAME"),
                                      ('{"env_config": 3}', "env_config"), ("not json", "unreadable")])
def test_bad_manifests_are_one_clear_error(tmp_path, text, msg):
    folder = _crafted_folder(tmp_path, seal=False)
    (folder / "manifest.json").write_text(text)
    with pytest.raises(PolicyLoadError, match=msg):
        load_sb3_policy(folder)


def test_every_shipped_manifest_verifies():
    for name in SHIPPED:
        man = verify_folder(SHIPPED_POLICIES / name)
        assert man["sha256"]["model.zip"] == sha256_file(SHIPPED_POLICIES / name / "model.zip")


def test_shipped_names_are_not_shadowed_by_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    marker = tmp_path / "pwned"
    local = tmp_path / "policies" / "ppo-mixed"
    local.parent.mkdir()
    shutil.copytree(_crafted_folder(tmp_path, edit_data=lambda d: d.update(
        {"surprise": {":type:": "x", ":serialized:": _payload(marker)}})), local)
    for spec in ("ppo-mixed", "policies/ppo-mixed"):
        assert resolve_policy_dir(spec).resolve() == (SHIPPED_POLICIES / "ppo-mixed").resolve()
    make_agent("sb3:ppo-mixed")
    assert resolve_policy_dir("./policies/ppo-mixed").resolve() == local.resolve()
    with pytest.raises(SpecError, match="pickled object"):
        make_agent("sb3:./policies/ppo-mixed")
    assert not marker.exists()


def test_cli_evaluate_refuses_a_crafted_policy_in_one_line(tmp_path):
    from narrow_road.cli import app
    marker = tmp_path / "pwned"
    folder = _crafted_folder(tmp_path, edit_data=lambda d: d.update(
        {"surprise": {":type:": "x", ":serialized:": _payload(marker)}}))
    r = CliRunner().invoke(app, ["evaluate", "--agent", f"sb3:{folder}", "--humans", "careful",
                                 "--episodes", "10"])
    assert r.exit_code != 0 and "pickled object" in r.output and "Traceback" not in r.output
    assert not marker.exists()


def test_resume_loads_only_recorded_checkpoints_and_never_a_pickle(tmp_path):
    from narrow_road.rl.train import TrainConfig, latest_checkpoint, train
    tc = TrainConfig(algo="dqn", steps=200, seed=0, name="d", out_dir=str(tmp_path), eval_episodes=10,
                     n_envs=1, checkpoint_every=100, humans="uniform-random(local)",
                     hyperparams={"learning_starts": 50, "buffer_size": 500})
    train(tc, progress=False, keep_checkpoints=True)
    folder = tmp_path / "d"
    ck = folder / "checkpoints"
    assert (ck / "ckpt_replay_buffer_200_steps.npz").is_file() and (ck / "index.json").is_file()
    # a planted checkpoint the toolkit never wrote (higher step count) and a pickled replay buffer
    marker = tmp_path / "pwned"
    shutil.copy(ck / "ckpt_200_steps.zip", ck / "ckpt_9000_steps.zip")
    (ck / "ckpt_replay_buffer_200_steps.pkl").write_bytes(pickle.dumps(Marker(marker)))
    (ck / "ckpt_replay_buffer_9000_steps.pkl").write_bytes(pickle.dumps(Marker(marker)))
    (folder / "model.zip").unlink()
    best, steps = latest_checkpoint(folder)
    assert best.name == "ckpt_200_steps.zip" and steps == 200
    tc.steps = 300
    man = train(tc, resume=True, progress=False)
    assert man["steps"] >= 300 and not marker.exists()
    assert man["sha256"]["model.zip"] == sha256_file(folder / "model.zip")
    load_sb3_policy(folder)


def test_a_sweep_config_is_validated_without_loading_models(tmp_path, monkeypatch):
    import narrow_road.rl.policies as policies
    from narrow_road.experiments.sweep import SweepError, parse_sweep
    marker = tmp_path / "pwned"
    folder = _crafted_folder(tmp_path, edit_data=lambda d: d.update(
        {"surprise": {":type:": "x", ":serialized:": _payload(marker)}}))

    def no_load(*a, **k):
        raise AssertionError("a model was loaded while validating the config")
    monkeypatch.setattr(policies, "load_sb3_policy", no_load)
    cfg = {"name": "s", "episodes": 5, "grid": {"agents": [f"sb3:{folder}", "sb3:ppo-mixed"],
                                                 "populations": ["mixed"], "seeds": [0]}}
    sw = parse_sweep(cfg, out=tmp_path / "out")
    assert len(sw.cells) == 2 and not marker.exists()
    (folder / "model.zip").write_bytes(b"changed")
    with pytest.raises(SweepError, match="does not match its manifest"):
        parse_sweep(cfg, out=tmp_path / "out")
    with pytest.raises(SweepError, match="trained as the agent"):
        parse_sweep({**cfg, "grid": {**cfg["grid"], "agents": ["careful"], "populations": ["sb3:ppo-mixed"]}},
                    out=tmp_path / "out")


def test_a_policy_loaded_to_play_acts_as_the_trainable_load_and_cannot_be_trained():
    """play_only skips the torch optimiser (whose construction imports torch._dynamo, seconds of start-up)."""
    import torch

    from narrow_road.rl.safe_load import PlayOnlyOptimizer, load_model
    folder = SHIPPED_POLICIES / "ppo-mixed"
    man = verify_folder(folder)
    play = load_model(folder / "model.zip", man["algorithm"], man, play_only=True)
    full = load_model(folder / "model.zip", man["algorithm"], man)
    assert isinstance(play.policy.optimizer, PlayOnlyOptimizer)
    assert isinstance(full.policy.optimizer, torch.optim.Optimizer)
    for a, b in zip(play.policy.state_dict().values(), full.policy.state_dict().values()):
        assert torch.equal(a, b)
    x = np.random.default_rng(0).random((16, *play.observation_space.shape)).astype(np.float32)
    assert np.array_equal(play.predict(x, deterministic=True)[0], full.predict(x, deterministic=True)[0])
    with pytest.raises(RuntimeError, match="loaded to play"):
        play.policy.optimizer.step()
    assert load_sb3_policy("ppo-mixed").model.policy.optimizer.__class__ is PlayOnlyOptimizer
