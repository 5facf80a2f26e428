"""Rerun: a pipeline result as a recording, the viewer, headless screenshots, the ``view`` command.

* :mod:`imuprop.rerun.layout`: timelines, entity names, decimation (no SDK);
* :mod:`imuprop.rerun.entities`: one function per entity group (3D bodies, Euler
  angles, ω, numerical drift, drift and its event markers, the event log);
* :mod:`imuprop.rerun.blueprint`: the layout the viewer opens on;
* :mod:`imuprop.rerun.recording`: the whole result logged into a stream, or saved as ``.rrd``;
* :mod:`imuprop.rerun.viewer`: the viewer process (found, started on 127.0.0.1, streamed to);
* :mod:`imuprop.rerun.render`: headless screenshots of an ``.rrd`` by the viewer itself;
* :mod:`imuprop.rerun.command`: what ``imuprop view`` does.

Only this package imports rerun-sdk.
"""

from __future__ import annotations

from imuprop.rerun.blueprint import blueprint
from imuprop.rerun.command import ViewOutcome, check_view_outputs, default_save_path, view
from imuprop.rerun.layout import (
    APPLICATION_ID,
    MAX_TRANSFORMS,
    REFERENCE,
    TIMELINE_ELAPSED,
    TIMELINE_STAMP,
    RecordingLayout,
    decimation,
    entity_name,
    run_names,
)
from imuprop.rerun.recording import log_result, new_recording, save
from imuprop.rerun.viewer import (
    SpawnedViewer,
    display_available,
    free_port,
    rerun_executable,
    spawn,
    viewer_env,
    wait_for_port,
)

__all__ = [
    "APPLICATION_ID",
    "MAX_TRANSFORMS",
    "REFERENCE",
    "TIMELINE_ELAPSED",
    "TIMELINE_STAMP",
    "RecordingLayout",
    "SpawnedViewer",
    "ViewOutcome",
    "blueprint",
    "check_view_outputs",
    "decimation",
    "default_save_path",
    "display_available",
    "entity_name",
    "free_port",
    "log_result",
    "new_recording",
    "rerun_executable",
    "run_names",
    "save",
    "spawn",
    "view",
    "viewer_env",
    "wait_for_port",
]
