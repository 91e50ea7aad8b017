"""One strict, bounded JSON reader for every file the toolkit loads (models, tables, populations,
policies' JSON, datasets, exports, configs).

JSON cannot run code, but Python's reader can still be made to fail badly by a crafted file: nesting a
few thousand levels deep (``RecursionError``), integers of thousands of digits (``OverflowError`` when a
score becomes a float), ``NaN`` / ``Infinity`` (not JSON, but Python accepts them), duplicate keys (the
last one silently wins: games dropped).  :func:`loads` / :func:`load_file` refuse nesting deeper than
:data:`MAX_DEPTH`, files larger than ``max_bytes``, the non-JSON constants, and read an integer too large
for an int64 as a float (``inf`` when out of range, which every reader's "finite number" check rejects).
Duplicate keys either raise (``duplicates="error"``, the default) or are kept aside in
:attr:`Obj.duplicates` (``duplicates="keep"``) for a reader that reports them per record (the study export).
Every failure is one :class:`JSONFileError` line naming the file.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from narrow_road.files import strict  # one rule for NaN / infinities in every JSON written
from narrow_road.grid.rules import MAX_N

MAX_DEPTH = 64
MAX_BYTES = 1 << 30
_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"', re.S)


class JSONFileError(ValueError):
    """A file that is not acceptable JSON; the message names the file and the problem."""


class Obj(dict):
    """A JSON object; ``duplicates`` lists the (key, value) pairs that repeated an earlier key."""

    __slots__ = ("duplicates",)

    def __init__(self, pairs=()):
        super().__init__()
        self.duplicates: list = []
        for k, v in pairs:
            if k in self:
                self.duplicates.append((k, v))
            else:
                self[k] = v


def nesting_depth(text: str | bytes) -> int:
    """The deepest nesting of [ / { outside strings (vectorised: fast on a multi-MB export)."""
    b = text.encode("utf-8", "surrogatepass") if isinstance(text, str) else text
    if b.count(b"[") + b.count(b"{") < MAX_DEPTH:
        return 0
    s = np.frombuffer(_STRING.sub(b'""', b), dtype=np.uint8)
    step = (s == ord("[")).astype(np.int32) + (s == ord("{")) - (s == ord("]")) - (s == ord("}"))
    return int(np.cumsum(step).max(initial=0))


def _int(s: str):
    if len(s.lstrip("-")) <= 18:
        return int(s)
    return float(s) if len(s) < 400 else (float("-inf") if s.startswith("-") else float("inf"))


def _constant(name: str):
    raise ValueError(f"{name} is not JSON (write null for a missing number)")


def loads(text: str | bytes, where: str = "<json>", *, duplicates: str = "error",
          max_depth: int = MAX_DEPTH, max_bytes: int = MAX_BYTES):
    """Parse ``text`` strictly (see the module docstring); raises :class:`JSONFileError`."""
    if len(text) > max_bytes:
        raise JSONFileError(f"{where}: {len(text)} bytes is larger than this reader accepts ({max_bytes})")
    depth = nesting_depth(text)
    if depth > max_depth:
        raise JSONFileError(f"{where}: JSON nested {depth} levels deep (at most {max_depth} accepted)")

    def hook(pairs):
        o = Obj(pairs)
        if o.duplicates and duplicates == "error":
            raise JSONFileError(f"{where}: duplicate key {o.duplicates[0][0]!r} in one object")
        return o

    try:
        return json.loads(text, object_pairs_hook=hook, parse_int=_int, parse_constant=_constant)
    except JSONFileError:
        raise
    except json.JSONDecodeError as e:
        raise JSONFileError(f"{where}: not JSON ({e.msg} at line {e.lineno} column {e.colno})") from None
    except (ValueError, RecursionError, UnicodeDecodeError) as e:
        raise JSONFileError(f"{where}: not acceptable JSON ({str(e)[:200]})") from None


def load_file(path, what: str = "JSON file", **kw):
    """Read and parse a file; a missing file, a folder, unreadable or non-UTF-8 bytes: one line."""
    path = Path(path)
    if not path.exists():
        raise JSONFileError(f"{path}: no such file")
    if path.is_dir():
        raise JSONFileError(f"{path}: is a folder, expected a {what}")
    try:
        size = path.stat().st_size
        if size > kw.get("max_bytes", MAX_BYTES):
            raise JSONFileError(f"{path}: {size} bytes is larger than this reader accepts")
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise JSONFileError(f"{path}: not a text file ({e.reason} at byte {e.start})") from None
    except OSError as e:
        raise JSONFileError(f"{path}: cannot read ({e.strerror or e})") from None
    return loads(text, str(path), **kw)


_MISSING = object()


def int_field(d: dict, key: str, where: str, lo: int | None = None, hi: int | None = None, default=_MISSING) -> int:
    """``d[key]`` as an int: a JSON integer (not 6.7, not true, not "6"), within [lo, hi]."""
    if key not in d or d[key] is None:
        if default is _MISSING:
            raise JSONFileError(f"{where}: field {key!r} is missing")
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int):
        raise JSONFileError(f"{where}: {key} must be an integer, got {v!r:.40}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise JSONFileError(f"{where}: {key} must be in {lo if lo is not None else ''}..{hi if hi is not None else ''}"
                            f", got {v}")
    return v


def board_fields(d: dict, where: str, default_n=_MISSING) -> tuple[int, tuple[int, ...] | None]:
    """(n, bays) of a file's board: n an integer 3..MAX_N, bays null or a list of integer columns."""
    n = int_field(d, "n", where, 3, MAX_N, default_n)
    bays = d.get("bays")
    if bays is not None:
        if not isinstance(bays, list) or len(bays) > n or not all(
                isinstance(b, int) and not isinstance(b, bool) and 1 <= b <= n for b in bays):
            raise JSONFileError(f"{where}: field 'bays' must be null or a list of column numbers 1..{n}, got "
                                f"{bays!r:.60}")
        bays = tuple(bays)
    return n, bays


def dumps(o, **kw) -> str:
    """Strict JSON text of ``o`` (NaN and infinities as null)."""
    return json.dumps(strict(o), allow_nan=False, **kw)


def plain(o):
    """An :class:`Obj` tree as plain dicts (for equality with dicts and for writing back)."""
    if isinstance(o, dict):
        return {k: plain(v) for k, v in o.items()}
    if isinstance(o, list):
        return [plain(v) for v in o]
    return o


__all__ = ["JSONFileError", "loads", "load_file", "Obj", "nesting_depth", "plain", "MAX_DEPTH", "int_field",
           "board_fields", "strict", "dumps"]
