"""One rerun recording file, always finalised: :func:`open_recording`.

Every ``.rrd`` written by the toolkit goes through :func:`open_recording`, a context manager that

* creates ONE :class:`rerun.RecordingStream` for the file (never the process-global recording, so
  several files can be written from one process, one after another or at once);
* saves it to a temporary name beside the target (``.NAME.rrd.<random>.tmp``) and renames it to
  ``path`` when the block exits without an error.  When the block raises (Ctrl-C included) the stream
  is still flushed and disconnected in a ``finally`` clause, which makes rerun write the file's footer
  (its chunk manifest), and the complete, readable recording of everything logged up to the failure,
  with an ``ERROR`` entry at :data:`RUN_ERROR` naming the exception, goes to ``NAME.partial.rrd``
  beside ``path`` (:func:`partial_path`) - an earlier recording at ``path`` is left as it was;
* sends the default blueprint (if given) into the file;
* gives the recording an id derived from the application id, the description (the command line, with
  its seed) and the file name (:func:`recording_id_for`), not a random one, and turns rerun's wall-clock
  ``log_time`` timeline off: what a file holds - entities, times, values, ids - depends on the seed only.
  (The bytes are not identical run to run: rerun stamps each chunk and row with its own time-based ids
  and the recording with its start time; ``tests/test_recording_stream.py`` compares two runs' contents.)

The logging functions of :mod:`narrow_road.recording.grid` and :mod:`narrow_road.recording.scenario`
take the stream explicitly.  :func:`read_recording` reads a file back (rows and times per entity), which the
tests and the CLI use to check what was written.
"""
from __future__ import annotations

import os
import tempfile
import traceback
import uuid
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import rerun as rr

DEFAULT_APP_ID = "narrow-road"
RUN_LOG = "run"                 # the run's own messages:
RUN_INFO = f"{RUN_LOG}/info"    #   what was recorded (static, when a description is given)
RUN_ERROR = f"{RUN_LOG}/error"  #   the exception that ended a failed run (static)
_ID_NAMESPACE = uuid.UUID("6f1d3c1e-9a57-4c8e-9a43-2d0b5a7e51c0")   # narrow-road recordings


def recording_id_for(app_id: str, description: str | None, path: str | Path) -> uuid.UUID:
    """The recording id of a file: a name-based UUID of (app id, description, file name)."""
    return uuid.uuid5(_ID_NAMESPACE, f"{app_id}\n{description or ''}\n{Path(path).name}")


def partial_path(path: str | Path) -> Path:
    """Where a failed run's finalised recording goes: ``NAME.partial.rrd`` beside ``NAME.rrd``."""
    path = Path(path)
    return path.with_name(path.stem + ".partial.rrd")


@contextmanager
def open_recording(path: str | Path, app_id: str = DEFAULT_APP_ID, *, blueprint=None,
                   recording_id: str | uuid.UUID | None = None, description: str | None = None,
                   log_time: bool = False) -> Iterator[rr.RecordingStream]:
    """Open ``path`` as a new rerun recording; yield its :class:`rerun.RecordingStream`.

    ``blueprint``: a :class:`rerun.blueprint.Blueprint` (or anything rerun accepts as one) sent as
    the file's default and active blueprint.  ``recording_id``: fixed id (None:
    :func:`recording_id_for`).
    ``description``: what is recorded (e.g. the command line), logged statically at :data:`RUN_INFO`
    and as the recording's name.  ``log_time``: keep rerun's wall-clock ``log_time`` timeline (off:
    files depend on the seed only).

    The file appears at ``path`` only when the block exits without an error; a failed block's file is
    finalised too and goes to :func:`partial_path` (``path`` untouched).  The exception propagates
    after the file is complete.
    """
    path = Path(path)
    if path.suffix != ".rrd":
        raise ValueError(f"recording path must end in .rrd, got {str(path)!r}")
    if path.exists() and path.is_dir():
        raise ValueError(f"recording path {str(path)!r} is a directory")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    # no automatic properties: they hold the wall-clock start time (the name is sent below)
    rec = rr.RecordingStream(app_id, recording_id=recording_id or recording_id_for(app_id, description, path),
                             send_properties=False)
    finished = False
    try:
        rec.save(tmp)
        rec.set_log_time_enabled(log_time)
        if blueprint is not None:
            rec.send_blueprint(blueprint, make_active=True, make_default=True)
        if description:
            rec.send_recording_name(description)
            rec.log(RUN_INFO, rr.TextLog(description, level=rr.TextLogLevel.INFO), static=True)
        yield rec
        finished = True
    except BaseException as exc:
        _log_failure(rec, exc)
        raise
    finally:
        try:
            rec.flush()
        finally:
            rec.disconnect()  # writes the footer and closes the file
            if os.path.exists(tmp):
                if finished:
                    os.replace(tmp, path)
                elif os.path.getsize(tmp) > 0:    # a failed run: finalised, beside the good one
                    os.replace(tmp, partial_path(path))
                else:  # nothing was ever written (save itself failed)
                    os.unlink(tmp)


def _log_failure(rec: rr.RecordingStream, exc: BaseException) -> None:
    """Write the failure into the recording itself (static, so it shows at every time)."""
    try:
        text = "run failed: " + "".join(traceback.format_exception_only(type(exc), exc)).strip()
        rec.log(RUN_ERROR, rr.TextLog(text, level=rr.TextLogLevel.ERROR), static=True)
    except Exception:  # never mask the original error
        pass


@dataclass
class EntityRows:
    """What a recording holds for one entity path: static rows, and the time of every temporal
    row on each timeline (``times["step"]`` -> sorted step numbers), and the component columns."""

    static: int = 0
    times: dict[str, list] = field(default_factory=dict)
    components: set[str] = field(default_factory=set)

    def rows(self, timeline: str = "step") -> int:
        return len(self.times.get(timeline, []))


def read_recording(path: str | Path, *, with_text: bool = False) -> dict[str, EntityRows]:
    """Read a finalised recording back: entity path -> :class:`EntityRows`.

    Raises ValueError when the file lacks its footer (not finalised) or is not an rrd file.
    ``with_text``: also collect TextLog bodies under ``times["text"]`` (in step order).
    """
    from rerun.chunk import RrdReader  # rerun is heavy to import: loaded only when used

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {str(path)!r}")
    try:
        store = RrdReader(path).store()  # needs the footer/manifest
    except Exception as e:
        raise ValueError(f"{str(path)!r} is not a finalised rerun recording: {e}") from e
    out: dict[str, EntityRows] = {}
    for chunk in store.stream():
        e = out.setdefault(chunk.entity_path, EntityRows())
        if chunk.is_static:
            e.static += chunk.num_rows
            continue
        rb = chunk.to_record_batch()
        names = rb.schema.names
        e.components.update(n for n in names if ":" in n)
        for tl in chunk.timeline_names:
            vals = rb.column(tl).to_pylist()
            e.times.setdefault(tl, []).extend(
                v.total_seconds() if hasattr(v, "total_seconds") else v for v in vals)
        if with_text and "TextLog:text" in names:
            e.times.setdefault("text", []).extend(x[0] for x in rb.column("TextLog:text").to_pylist())
    for e in out.values():
        if "text" in e.times and "step" in e.times:  # keep text in step order
            order = sorted(range(len(e.times["step"])), key=lambda i: e.times["step"][i])
            e.times["text"] = [e.times["text"][i] for i in order]
        for tl, v in e.times.items():
            if tl != "text":
                e.times[tl] = sorted(v)
    return out


__all__ = ["open_recording", "read_recording", "partial_path", "recording_id_for", "EntityRows", "DEFAULT_APP_ID", "RUN_LOG", "RUN_INFO",
           "RUN_ERROR"]
