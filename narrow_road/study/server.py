"""Running the study app under uvicorn, in one process or several workers sharing one database.

Worker processes are started by uvicorn from an import string, so the study's settings travel in the
environment variable ``NARROW_ROAD_STUDY_CONFIG`` (JSON of :class:`~narrow_road.study.app.StudyConfig`)
and :func:`app_from_env` builds each worker's app from it.
"""
from __future__ import annotations

import dataclasses
import gc
import json
import os

from narrow_road.study.app import StudyConfig, create_app

ENV = "NARROW_ROAD_STUDY_CONFIG"
KEEP_ALIVE = 75      # seconds an idle connection stays open: longer than a participant thinks about a move


def config_to_json(config: StudyConfig) -> str:
    d = {f.name: getattr(config, f.name) for f in dataclasses.fields(config) if f.name != "policies"}
    return json.dumps(d)


def config_from_json(text: str) -> StudyConfig:
    d = json.loads(text)
    if d.get("bays") is not None:
        d["bays"] = tuple(d["bays"])
    return StudyConfig(**d)


def app_from_env():
    """uvicorn factory of a worker's app (``narrow_road.study.server:app_from_env``)."""
    app = create_app(config_from_json(os.environ[ENV]))
    gc.freeze()
    return app


def _frozen(app):
    """Move everything built so far (modules, agents, the app) out of the collector's sight: a full
    collection over them took 55-75 ms, a pause every request in flight would wait for."""
    gc.freeze()
    return app


def serve(config: StudyConfig, *, host: str = "127.0.0.1", port: int = 8000, workers: int = 1,
          app=None, log_level: str = "warning") -> None:
    """Serve until interrupted.  ``app``: an already built app for a single worker."""
    import uvicorn  # uvicorn is heavy to import: loaded only when used

    if workers <= 1:
        uvicorn.run(_frozen(app or create_app(config)), host=host, port=port, log_level=log_level,
                    access_log=False, timeout_keep_alive=KEEP_ALIVE)
        return
    os.environ[ENV] = config_to_json(config)
    uvicorn.run("narrow_road.study.server:app_from_env", factory=True, host=host, port=port,
                workers=workers, log_level=log_level, access_log=False, timeout_keep_alive=KEEP_ALIVE)
