"""Saved policy folders: their manifests, the digests that seal them, and where a reference points.

A saved policy is a folder ``policies/NAME/`` with ``model.zip`` (SB3's own format) and ``manifest.json``
(algorithm, env id and config, side, how it plays, training settings, and ``sha256``: ``{file name: hex
digest}`` for every file of the folder the toolkit loads, at least ``model.zip``).

* :func:`resolve_policy_dir` turns a reference (a shipped NAME, ``policies/NAME``, a path, a ``.../model.zip``)
  into the folder, :func:`available_policies` lists the shipped ones (:data:`narrow_road.files.SHIPPED_POLICIES`),
  :func:`parse_spec_rest` splits an ``sb3:`` SPEC's ``REF[#greedy|#stochastic]``;
* :func:`read_manifest_file` / :func:`check_manifest` read a manifest and check its kinds (a JSON object,
  bounded, the fields the loader reads of the right types), :func:`verify_folder` checks every file it
  names against its digest (one :class:`UnsafeFileError` line when anything is off), :func:`seal_folder`
  writes the digests (``train`` does it for the models it writes; ``narrow-road policy-seal DIR`` for a
  folder made by hand).

Pure file and JSON work - no numpy, torch or SB3 - on the policy / registry floor, so the report and the
sweeps check a policy folder without importing RL.  Loading the model itself (never unpickling anything,
from the same verified bytes) is :mod:`narrow_road.rl.safe_load`, reached through the ``sb3:`` SPEC
provider (:mod:`narrow_road.rl.specs`).
"""
from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

from narrow_road.files import SHIPPED_POLICIES, write_atomic
from narrow_road.registry import SpecError


class UnsafeFileError(ValueError):
    """A policy file or manifest that does not verify or holds something this loader refuses to rebuild."""


def sha256_bytes(b: bytes) -> str:
    return hashlib.sha256(b).hexdigest()


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# ---- manifests ----------------------------------------------------------------------------------

def check_manifest(man, where: str) -> dict:
    """The manifest's kinds: a JSON object whose fields the loader reads have the right types."""
    if not isinstance(man, dict):
        raise UnsafeFileError(f"{where}: a manifest must be a JSON object, got {type(man).__name__}")
    kinds = {"name": str, "algorithm": str, "env_id": str, "env_config": dict, "side": str, "play": str,
             "sha256": dict, "hyperparameters": dict}
    for k, t in kinds.items():
        if k in man and man[k] is not None and not isinstance(man[k], t):
            raise UnsafeFileError(f"{where}: field {k!r} must be a {t.__name__}, got {man[k]!r:.60}")
    if man.get("side", "agent") not in ("agent", "human"):
        raise UnsafeFileError(f"{where}: side must be 'agent' or 'human', got {man['side']!r}")
    for f, h in (man.get("sha256") or {}).items():
        if not (isinstance(f, str) and isinstance(h, str) and re.fullmatch(r"[0-9a-f]{64}", h)
                and "/" not in f and "\\" not in f and f not in ("", ".", "..")):
            raise UnsafeFileError(f"{where}: sha256 entries must be 'FILE NAME': '<64 hex digits>', got "
                                  f"{f!r}: {h!r:.70}")
    return man


def read_manifest_file(folder: str | Path) -> dict:
    p = Path(folder) / "manifest.json"
    try:
        text = p.read_text(encoding="utf-8")
        if len(text) > 16 * 2**20:
            raise UnsafeFileError(f"{p}: {len(text)} characters is too large for a manifest")
        man = json.loads(text)
    except UnsafeFileError:
        raise
    except RecursionError:
        raise UnsafeFileError(f"{p}: JSON nested too deeply") from None
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise UnsafeFileError(f"{p} is unreadable: {e}") from None
    return check_manifest(man, str(p))


def verify_digest(data: bytes, man: dict, name: str, where: str) -> None:
    want = (man.get("sha256") or {}).get(name)
    if want is None:
        raise UnsafeFileError(
            f"{where}/manifest.json has no sha256 for {name}; refusing to load an unverified file "
            f"(if you made this folder yourself: narrow-road policy-seal {where})")
    got = sha256_bytes(data)
    if got != want:
        raise UnsafeFileError(f"{where}/{name} does not match its manifest (sha256 {got[:12]}... != "
                              f"{want[:12]}...): the file was changed or replaced; refusing to load it")


def verify_folder(folder: str | Path) -> dict:
    """Check every file the manifest names (model.zip required) against its digest; returns the manifest."""
    folder = Path(folder)
    man = read_manifest_file(folder)
    digests = man.get("sha256") or {}
    if "model.zip" not in digests:
        verify_digest(b"", man, "model.zip", str(folder))
    for name in digests:
        p = folder / name
        if not p.is_file():
            raise UnsafeFileError(f"{folder}/manifest.json lists {name}, which is missing")
        verify_digest(p.read_bytes(), man, name, str(folder))
    return man


def seal_folder(folder: str | Path, write=None) -> dict:
    """Record the SHA-256 of model.zip and every other regular file beside the manifest; returns the
    manifest written."""
    folder = Path(folder)
    man = read_manifest_file(folder)
    if not (folder / "model.zip").is_file():
        raise UnsafeFileError(f"{folder} has no model.zip")
    man["sha256"] = {p.name: sha256_file(p) for p in sorted(folder.iterdir())
                     if p.is_file() and not p.is_symlink() and p.name != "manifest.json"
                     and not p.name.startswith(".")}
    text = json.dumps(man, indent=2) + "\n"
    (write or write_atomic)(folder / "manifest.json", text)
    return man


# ---- where a reference points ------------------------------------------------------------------

class PolicyLoadError(SpecError):
    """An sb3 SPEC that names no loadable model; the message lists what was tried and what exists."""


def available_policies(dirs=None) -> list[str]:
    """Names of the policy folders in ``dirs`` (default: the shipped ``policies/`` only; a user's own
    trained folders are loaded by path, ``sb3:./policies/NAME``)."""
    out = []
    for d in dirs or (SHIPPED_POLICIES,):
        if Path(d).is_dir():
            out += [p.name for p in sorted(Path(d).iterdir()) if (p / "manifest.json").is_file()]
    return sorted(set(out))


def _is_policy_dir(c: Path) -> bool:
    return (c / "model.zip").is_file() and (c / "manifest.json").is_file()


def resolve_policy_dir(ref: str | Path) -> Path:
    """A policy reference -> the folder holding model.zip + manifest.json.

    * a bare NAME (no path separator) is a shipped policy (``policies/NAME`` of this package) - a folder
      of the same name in the working directory never shadows it; a NAME that is not shipped falls back
      to ``./policies/NAME`` (where ``narrow-road train`` writes by default);
    * ``policies/NAME`` (the README's form) is the shipped NAME when one exists, else that relative path;
    * any other path (``./policies/NAME``, ``results/run1``, ``/abs/dir``, ``.../model.zip``) is that path.
    """
    ref = str(ref).strip()
    p = Path(ref)
    if p.suffix == ".zip":
        p = p.parent
    tried = []
    if isinstance(ref, str) and ref and "/" not in ref and "\\" not in ref and ref not in (".", ".."):
        cands = [SHIPPED_POLICIES / ref, Path("policies") / ref]
    elif len(p.parts) == 2 and p.parts[0] == "policies" and not ref.startswith("."):
        cands = [SHIPPED_POLICIES / p.parts[1], p]
    else:
        cands = [p]
    for c in cands:
        tried.append(str(c))
        if _is_policy_dir(c):
            return c
    names = available_policies()
    raise PolicyLoadError(
        f"no trained policy at {ref!r} (looked for model.zip + manifest.json in: {', '.join(tried)}). "
        f"Valid forms: sb3:NAME with NAME a shipped policy ({', '.join(names) if names else 'none'}), "
        f"sb3:./policies/NAME or sb3:PATH/TO/DIR for your own (see narrow-road train)")


def read_manifest(folder: Path) -> dict:
    """The folder's manifest.json, checked for kinds (not yet against the files' digests)."""
    try:
        return read_manifest_file(folder)
    except UnsafeFileError as e:
        raise PolicyLoadError(str(e)) from None


def parse_spec_rest(rest: str) -> tuple[str, bool | None]:
    """'policies/NAME' or 'policies/NAME#stochastic' -> (ref, deterministic); no mode -> None (the
    manifest's ``play``)."""
    if "#" in rest:
        ref, mode = rest.split("#", 1)
        if mode not in ("greedy", "stochastic"):
            raise PolicyLoadError(f"sb3 SPEC mode {mode!r} unknown; valid: sb3:REF, sb3:REF#greedy, "
                                  f"sb3:REF#stochastic")
        return ref, mode == "greedy"
    return rest, None


__all__ = ["UnsafeFileError", "PolicyLoadError", "sha256_bytes", "sha256_file", "check_manifest", "read_manifest_file",
           "read_manifest", "verify_digest", "verify_folder", "seal_folder", "available_policies", "resolve_policy_dir",
           "parse_spec_rest"]
