"""Writing files and JSON, for every layer of the toolkit: the atomic writer (:func:`atomic_writer`,
:func:`write_atomic`), the guard of a command's output (:func:`check_output`) and the JSON encoding of
numpy values, dataclasses and paths (:func:`to_json`).

The writer puts the bytes in a temporary file beside the target and renames it over the target only when
everything was written, so a reader never sees half a file and an error (or Ctrl-C) leaves the old file as
it was.  It writes *through* a symlink to the file it points at (the link stays a link), refuses what is
not a regular file (a folder, a FIFO, a device node, a socket) with a clear error, and creates files with
the user's umask (an existing file keeps its mode).  Temporaries are named
``.NAME.<pid>.<random>.narrow-road-tmp``: one left by a killed run is recognisable, and the next write to
the same path removes it (unless the process that made it still runs).

The lowest floor of the house: it imports nothing of narrow_road, so the library, the study server and
the command line all write their outputs the same way.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import stat
import sys
from contextlib import contextmanager
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent           # narrow_road/ (its data files are shipped)
REPO_ROOT = PACKAGE_DIR.parent
SHIPPED_POLICIES = REPO_ROOT / "policies"                 # the saved policies shipped with the toolkit
SHIPPED = (PACKAGE_DIR, SHIPPED_POLICIES)
TMP_SUFFIX = ".narrow-road-tmp"


class OutputError(OSError):
    """An output path that cannot or must not be written (the message names it and why)."""


def source_fingerprint(sources) -> str:
    """SHA-256 over the source files ``sources`` (paths relative to the package: names and bytes): what a
    shipped precomputed table records of the code that computed it, so a change of that code is seen."""
    h = hashlib.sha256()
    for rel in sources:
        h.update(rel.encode() + b"\0")
        h.update((PACKAGE_DIR / rel).read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def _numpy():
    """numpy if it is loaded (no object can be a numpy one otherwise): writing a file never imports it."""
    return sys.modules.get("numpy")


def _default(o):
    np = _numpy()
    if np is None:
        if hasattr(o, "__dataclass_fields__"):
            return {k: getattr(o, k) for k in o.__dataclass_fields__}
        if isinstance(o, Path):
            return str(o)
        raise TypeError(f"not JSON serialisable: {type(o).__name__}")
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if hasattr(o, "__dataclass_fields__"):
        return {k: getattr(o, k) for k in o.__dataclass_fields__}
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def strict(o, default=None):
    """``o`` with every NaN / infinity replaced by None (JSON has no such numbers; ``NaN`` in a file
    breaks strict readers); numpy scalars and arrays made plain; ``default`` converts other objects."""
    np = _numpy()
    if np is None:
        if isinstance(o, float):
            return o if math.isfinite(o) else None
        if isinstance(o, dict):
            return {k: strict(v, default) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [strict(v, default) for v in o]
        if default is not None and not isinstance(o, (str, int, bool, type(None))):
            return strict(default(o), default)
        return o
    if isinstance(o, (float, np.floating)):
        return float(o) if np.isfinite(o) else None
    if isinstance(o, dict):
        return {k: strict(v, default) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [strict(v, default) for v in o]
    if isinstance(o, np.ndarray):
        return strict(o.tolist(), default)
    if isinstance(o, np.generic):
        return strict(o.item(), default)
    if default is not None and not isinstance(o, (str, int, bool, type(None))):
        return strict(default(o), default)
    return o


def to_json(obj) -> str:
    """``obj`` as indented, strict JSON (NaN and infinities as null); numpy scalars and arrays,
    dataclasses and paths are converted."""
    return json.dumps(strict(obj, _default), default=_default, indent=2, allow_nan=False)


MIN_FREE_BYTES = 64 * 2**20      # refuse to start work whose output sits on a (nearly) full disk


def check_writable(value: str | Path, what: str = "--out") -> str | None:
    """Why ``value`` cannot be written (a read-only or missing-permission folder, a full disk), or None.
    Tried with a real temporary file in the nearest existing folder, so root and read-only mounts are
    judged right; nothing is left behind.  The command line runs it on every --out before any work."""
    import errno
    import shutil
    import tempfile
    p = Path(value).expanduser()
    target = p if p.is_dir() else p.parent
    probe = target
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        return f"{what} {value}: {probe} is not a folder"
    try:
        fd, tmp = tempfile.mkstemp(dir=probe, prefix=".narrow-road-probe.")
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        why = "read-only file system" if e.errno == errno.EROFS else (e.strerror or str(e)).lower()
        return f"{what} {value}: cannot write in {probe} ({why}); nothing was run"
    try:
        free = shutil.disk_usage(probe).free
    except OSError:
        return None
    if free < MIN_FREE_BYTES:
        return (f"{what} {value}: only {free / 2**20:.1f} MB free on the disk of {probe} (at least "
                f"{MIN_FREE_BYTES // 2**20} MB needed); nothing was run")
    return None


_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def output_target(path: str | Path) -> Path:
    """The file a write to ``path`` replaces: ``path`` itself, or the file its symlink (chain) points at.
    Raises :class:`OutputError` for anything but a regular file (or a path that does not exist yet)."""
    path = Path(path)
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    try:
        mode = target.stat().st_mode
    except FileNotFoundError:
        return target
    except OSError as e:
        raise OutputError(f"cannot write {path}: {e.strerror or e}") from None
    for test, kind in _KINDS:
        if test(mode):
            shown = f"{path} (a link to {target})" if target != path else str(path)
            raise OutputError(f"refusing to write {shown}: it is {kind}, not a regular file; give a file path")
    return target


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def leftover_temporaries(path: str | Path) -> list[Path]:
    """Temporaries of earlier writes to ``path`` whose process no longer runs (a killed run's leftovers)."""
    target = output_target(path)
    out = []
    try:
        entries = list(target.parent.iterdir())
    except OSError:
        return []
    head = f".{target.name}."
    for p in entries:
        n = p.name
        if n.startswith(head) and n.endswith(TMP_SUFFIX):
            pid = n[len(head):-len(TMP_SUFFIX)].split(".")[0]
            if pid.isdigit() and (int(pid) == os.getpid() or not _pid_alive(int(pid))):
                out.append(p)
    return out


@contextmanager
def atomic_writer(path: str | Path, mode: str = "w"):
    """Open a file to be written atomically: the writes go to a temporary file in the target's folder,
    which replaces the target only when the ``with`` block ends without an error (else it is removed)."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_writer mode must be 'w' or 'wb', got {mode!r}")
    target = output_target(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    for old in leftover_temporaries(target):
        try:
            old.unlink()
        except OSError:
            pass
    try:
        keep_mode = stat.S_IMODE(target.stat().st_mode)
    except FileNotFoundError:
        keep_mode = None
    tmp = target.parent / f".{target.name}.{os.getpid()}.{os.urandom(4).hex()}{TMP_SUFFIX}"
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)     # 0o666 & ~umask
    except OSError as e:
        raise OutputError(f"cannot write {path}: {e.strerror or e}") from None
    try:
        with os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as f:
            yield f
        if keep_mode is not None:
            os.chmod(tmp, keep_mode)
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_atomic(path: str | Path, data: str | bytes) -> Path:
    """Write a file atomically (see :func:`atomic_writer`); returns ``path``."""
    with atomic_writer(path, "wb" if isinstance(data, bytes) else "w") as f:
        f.write(data)
    return Path(path)


def _inside(p: Path, folder: Path) -> bool:
    try:
        p.relative_to(folder)
        return True
    except ValueError:
        return False


def check_output(out: str | Path, inputs=(), *, force: bool = False, what: str = "--out",
                 folder: bool = False) -> Path:
    """Refuse an output that would overwrite one of the command's own ``inputs`` or something shipped with
    the toolkit (an existing file or folder under the package or ``policies/``; a new name there is fine)
    - unless ``force``.  Symlinks are followed on both sides; a folder output is also refused when an
    input lies inside it.  A file output (``folder`` False) must also be writable as a file (see
    :func:`output_target`), whatever ``force`` says.  Returns ``out``."""
    out = Path(out)
    if not folder:
        output_target(out)
    elif out.exists() and not out.is_dir():
        raise OutputError(f"{what} {out} is not a folder; give a folder path")
    if force:
        return out
    real = Path(os.path.realpath(out))
    for i in inputs:
        if i is None:
            continue
        ri = Path(os.path.realpath(i))
        if ri == real or (real.is_dir() and _inside(ri, real)):
            raise OutputError(f"{what} {out} would overwrite this command's input {i}; write elsewhere "
                              f"(or pass --force)")
    for folder in SHIPPED:
        if real.exists() and _inside(real, folder.resolve()):
            raise OutputError(f"{what} {out} would overwrite {real}, a shipped file (it ships with narrow-road, "
                              f"under {folder}); write elsewhere (or pass --force to replace it)")
    return out


__all__ = ["atomic_writer", "write_atomic", "output_target", "leftover_temporaries", "check_output",
           "check_writable", "OutputError", "to_json", "strict", "MIN_FREE_BYTES", "PACKAGE_DIR", "REPO_ROOT", "SHIPPED_POLICIES", "SHIPPED", "TMP_SUFFIX"]
