"""Loading a stable-baselines3 ``model.zip`` without running any code from it, and verifying manifests.

An SB3 archive stores some attributes pickled (``cloudpickle``, base64 inside the ``data`` JSON): the
policy class, the spaces, schedules, buffers' classes, the last observations.  Unpickling any of them can
run code chosen by whoever made the file, so this module never does:

* the archive is read into memory once, checked against the SHA-256 its manifest records (the same bytes
  are hashed and loaded: no window to swap the file), and its members are checked (only ``data``, SB3's
  version / system text files and ``*.pth`` tensors; sizes bounded);
* every pickled entry of ``data`` is replaced - in a rewritten in-memory copy, so the pickle bytes never
  reach SB3 - by a value rebuilt here from plain data: the policy class from the manifest's algorithm,
  the observation / action spaces from the plain fields SB3 writes beside the pickle (``n``, ``nvec``,
  ``low``/``high``, ``_shape``, ``dtype``), schedules from their plain values, buffers and last
  observations as "none yet" (SB3 rebuilds them); a pickled entry this module does not know is refused;
* ``*.pth`` members are read by SB3 with ``torch.load(weights_only=True)`` (tensors only).

The manifests and their digests (``policies/NAME/manifest.json``: :func:`~narrow_road.policy_folders.
verify_folder`, :func:`~narrow_road.policy_folders.seal_folder`, :class:`~narrow_road.policy_folders.
UnsafeFileError`) are pure file and JSON work, so they live a floor below in :mod:`narrow_road.policy_folders`,
where the report and the sweeps check a policy folder without importing RL; this module is the part that
needs SB3 and torch: turning a verified archive into a model.
"""
from __future__ import annotations

import io
import json
import re
import zipfile
from pathlib import Path

import numpy as np

from narrow_road.policy_folders import UnsafeFileError, verify_digest
from narrow_road.rl.algos import algo_class

MAX_ARCHIVE_BYTES = 512 * 2**20        # a grid-game model is ~0.2 MB; refuse anything absurd
MAX_MEMBER_BYTES = 512 * 2**20
_TEXT_MEMBERS = {"data", "_stable_baselines3_version", "system_info.txt"}
_PTH_RE = re.compile(r"^[A-Za-z0-9_]+(\.[A-Za-z0-9_]+)*\.pth$")
_DTYPES = {"int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64", "float16", "float32",
           "float64", "bool"}
_NUM_RE = re.compile(r"[-+]?(?:inf|nan|\d+\.?\d*(?:e[-+]?\d+)?|\.\d+(?:e[-+]?\d+)?)|True|False", re.I)
_CONST_RE = re.compile(r"ConstantSchedule\(val=([-+0-9.eE]+)\)")

# pickled entries SB3 rebuilds itself in ``_setup_model`` / ``learn`` when they are None
_NONE_OK = {"lr_schedule", "exploration_schedule", "replay_buffer_class", "rollout_buffer_class",
            "_last_obs", "_last_episode_starts", "_last_original_obs", "ep_info_buffer", "ep_success_buffer",
            "action_noise"}


# ---- the archive --------------------------------------------------------------------------------

def read_archive(path: str | Path) -> bytes:
    path = Path(path)
    try:
        size = path.stat().st_size
        if not path.is_file():
            raise UnsafeFileError(f"{path} is not a file")
        if size > MAX_ARCHIVE_BYTES:
            raise UnsafeFileError(f"{path}: {size} bytes is larger than any model this loader accepts "
                                  f"({MAX_ARCHIVE_BYTES} bytes)")
        return path.read_bytes()
    except OSError as e:
        raise UnsafeFileError(f"{path} is unreadable: {e}") from None


def _numbers(s, where: str, what: str) -> np.ndarray:
    if isinstance(s, (int, float)) and not isinstance(s, bool):
        return np.array([s], dtype=float)
    if not isinstance(s, str) or "..." in s or len(s) > 10**6:
        raise UnsafeFileError(f"{where}: {what} is not a plain list of numbers")
    toks = _NUM_RE.findall(s)
    rest = _NUM_RE.sub("", s)
    if rest.strip(" []\n,") or not toks:
        raise UnsafeFileError(f"{where}: {what} {s[:40]!r} is not a plain list of numbers")
    return np.array([1.0 if t == "True" else 0.0 if t == "False" else float(t) for t in toks])


def rebuild_space(d, where: str):
    """A gymnasium Discrete / MultiDiscrete / MultiBinary / Box from the plain fields SB3 writes beside
    the pickled space."""
    from gymnasium import spaces  # gymnasium is heavy to import: loaded only when used
    if not isinstance(d, dict) or not isinstance(d.get(":type:"), str):
        raise UnsafeFileError(f"{where}: not a serialised space")
    kind = d[":type:"]
    dtype = d.get("dtype", "int64")
    if dtype not in _DTYPES:
        raise UnsafeFileError(f"{where}: dtype {dtype!r} not accepted (valid: {', '.join(sorted(_DTYPES))})")
    shape = d.get("_shape")
    if shape is not None and (not isinstance(shape, list) or not all(isinstance(x, int) and 0 <= x < 10**6
                                                                    for x in shape) or len(shape) > 4):
        raise UnsafeFileError(f"{where}: _shape {shape!r} is not a short list of sizes")
    try:
        if kind == "<class 'gymnasium.spaces.discrete.Discrete'>":
            n = _numbers(d.get("n"), where, "n")
            start = _numbers(d.get("start", "0"), where, "start")
            return spaces.Discrete(int(n[0]), start=int(start[0]))
        if kind == "<class 'gymnasium.spaces.multi_discrete.MultiDiscrete'>":
            nvec = _numbers(d.get("nvec"), where, "nvec").astype(np.int64)
            start = _numbers(d.get("start", "0"), where, "start").astype(np.int64)
            if shape:
                nvec = nvec.reshape(shape)
                start = np.broadcast_to(start, nvec.shape) if start.size == 1 else start.reshape(shape)
            return spaces.MultiDiscrete(nvec, dtype=dtype, start=start)
        if kind == "<class 'gymnasium.spaces.multi_binary.MultiBinary'>":
            return spaces.MultiBinary(shape if len(shape or []) != 1 else shape[0])
        if kind == "<class 'gymnasium.spaces.box.Box'>":
            if not shape and shape != []:
                raise UnsafeFileError(f"{where}: a Box needs its _shape")
            size = int(np.prod(shape)) if shape else 1
            low = _numbers(d.get("low"), where, "low")
            high = _numbers(d.get("high"), where, "high")
            if low.size != size or high.size != size:
                raise UnsafeFileError(f"{where}: Box low/high do not have {size} values")
            return spaces.Box(low.reshape(shape), high.reshape(shape), dtype=dtype)
    except UnsafeFileError:
        raise
    except (ValueError, TypeError, OverflowError) as e:
        raise UnsafeFileError(f"{where}: the space cannot be rebuilt ({e})") from None
    raise UnsafeFileError(f"{where}: space type {kind[:80]} is not one this loader rebuilds "
                          f"(Discrete, MultiDiscrete, MultiBinary, Box)")


def _schedule_value(d, where: str, default):
    if isinstance(d, (int, float)) and not isinstance(d, bool):
        return float(d)
    if isinstance(d, dict):
        for v in d.values():
            if isinstance(v, str):
                m = _CONST_RE.search(v)
                if m:
                    return float(m.group(1))
        if isinstance(d.get("val"), (int, float)):
            return float(d["val"])
    if default is None:
        raise UnsafeFileError(f"{where}: a schedule this loader cannot rebuild from plain values")
    return default


def _member_check(zf: zipfile.ZipFile, where: str) -> None:
    total = 0
    for info in zf.infolist():
        name = info.filename
        if name not in _TEXT_MEMBERS and not _PTH_RE.match(name):
            raise UnsafeFileError(f"{where}: unexpected member {name[:80]!r} in the archive (an SB3 model "
                                  f"holds only data, *.pth, _stable_baselines3_version, system_info.txt)")
        if info.file_size > MAX_MEMBER_BYTES:
            raise UnsafeFileError(f"{where}: member {name} unpacks to {info.file_size} bytes; refused")
        total += info.file_size
    if total > 2 * MAX_MEMBER_BYTES:
        raise UnsafeFileError(f"{where}: the archive unpacks to {total} bytes; refused")
    if "data" not in zf.namelist():
        raise UnsafeFileError(f"{where}: no 'data' member; not an SB3 model archive")


def defuse(blob: bytes, algo_cls, where: str, hyperparameters: dict | None = None) -> tuple[bytes, dict]:
    """(a copy of the archive with no pickle left in ``data``, the custom_objects replacing them)."""
    hp = hyperparameters or {}
    try:
        zf = zipfile.ZipFile(io.BytesIO(blob))
    except (zipfile.BadZipFile, ValueError, OSError) as e:
        raise UnsafeFileError(f"{where}: not a zip archive ({e})") from None
    with zf:
        _member_check(zf, where)
        try:
            data = json.loads(zf.read("data").decode("utf-8"))
        except RecursionError:
            raise UnsafeFileError(f"{where}: its data JSON is nested too deeply") from None
        except (ValueError, UnicodeDecodeError, zipfile.BadZipFile, OSError) as e:
            raise UnsafeFileError(f"{where}: its data member is not JSON ({e})") from None
        if not isinstance(data, dict):
            raise UnsafeFileError(f"{where}: its data member is not a JSON object")
        custom: dict = {}
        clean: dict = {}
        for key, item in data.items():
            if not (isinstance(item, dict) and ":serialized:" in item):
                clean[key] = item
                continue
            spot = f"{where}: data[{key!r}]"
            if key == "policy_class":
                custom[key] = algo_cls.policy_aliases["MlpPolicy"]
            elif key in ("observation_space", "action_space"):
                custom[key] = rebuild_space(item, spot)
            elif key == "learning_rate":
                custom[key] = _schedule_value(data.get("lr_schedule"), spot,
                                              float(hp.get("learning_rate", 3e-4)))
            elif key == "clip_range":
                custom[key] = _schedule_value(item, spot, float(hp.get("clip_range", 0.2)))
            elif key == "clip_range_vf":
                custom[key] = _schedule_value(item, spot, None)
            elif key == "train_freq":
                tf = hp.get("train_freq", 4)
                custom[key] = tf if isinstance(tf, int) and tf > 0 else 4
            elif key in _NONE_OK:
                custom[key] = None
            else:
                raise UnsafeFileError(f"{spot} is a pickled object this loader does not rebuild; refusing "
                                      f"to unpickle it (it could run code)")
            clean[key] = None
        for key in ("policy_class", "observation_space", "action_space"):
            if key not in custom:
                raise UnsafeFileError(f"{where}: data[{key!r}] is missing or not in SB3's form")
        out = io.BytesIO()
        with zipfile.ZipFile(out, "w") as zo:
            for info in zf.infolist():
                body = json.dumps(clean).encode() if info.filename == "data" else zf.read(info.filename)
                zo.writestr(info.filename, body)
    return out.getvalue(), custom


class PlayOnlyOptimizer:
    """The optimiser of a policy loaded to act, never to learn.

    A torch optimiser imports ``torch._dynamo`` when it is built (3-9 s on this project's 2-core machines,
    most of the time a policy takes to load); a policy that only plays needs none. Saved optimiser state
    is ignored; stepping it is an error."""

    def __init__(self, params=None, lr=None, **kwargs):
        self.param_groups: list = []

    def load_state_dict(self, state, strict: bool = True) -> None:
        return None

    def state_dict(self) -> dict:
        return {}

    def zero_grad(self, set_to_none: bool = True) -> None:
        return None

    def step(self, closure=None):
        raise RuntimeError("this policy was loaded to play (PlayOnlyOptimizer); load it with play_only=False "
                           "to train it")


def load_model(path: str | Path, algo: str, manifest: dict, where: str | None = None, env=None,
               verify: bool = True, play_only: bool = False, **kwargs):
    """The SB3 model at ``path`` (a model.zip), verified against ``manifest['sha256']['model.zip']`` (or
    the digest under the file's own name) and loaded without unpickling anything. ``play_only`` builds
    it without a torch optimiser (:class:`PlayOnlyOptimizer`: loads in a fraction of the time; it acts
    exactly the same but cannot be trained further)."""
    path = Path(path)
    where = where or str(path.parent)
    blob = read_archive(path)
    if verify:
        verify_digest(blob, manifest, path.name, where)
    cls = algo_class(algo)
    clean, custom = defuse(blob, cls, f"{where}/{path.name}", manifest.get("hyperparameters"))
    if play_only:
        stored = json.loads(zipfile.ZipFile(io.BytesIO(clean)).read("data")).get("policy_kwargs")
        custom["policy_kwargs"] = {**(stored if isinstance(stored, dict) else {}),
                                   "optimizer_class": PlayOnlyOptimizer}
    try:
        return cls.load(io.BytesIO(clean), env=env, device="cpu", custom_objects=custom, **kwargs)
    except UnsafeFileError:
        raise
    except Exception as e:  # noqa: BLE001 - torch's weights_only refusal, shape mismatches, ...: one line
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise UnsafeFileError(f"{where}/{path.name} cannot be loaded safely: {msg[:300]}") from None


__all__ = ["PlayOnlyOptimizer", "load_model", "read_archive", "defuse", "rebuild_space"]
