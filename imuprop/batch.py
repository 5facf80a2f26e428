"""Many logs through ``compare``'s pipeline on a Dask cluster, their results streamed into one Parquet table.

:func:`process_log` is the work of one log (it runs on a Dask worker): the
pipeline of :func:`imuprop.logrun.run_log`, the per-log outputs, and the rows
of the table, or the error that stopped the log. :func:`run_batch` finds the
logs, submits them to an embedded :class:`distributed.LocalCluster` (one
single-threaded worker process per core) or to an existing scheduler, and
writes each log's rows as it finishes into a part file beside the table
(``<table>.parts/``), so an interrupted batch keeps what was done; at the end
the parts and any earlier table (``resume``) are consolidated into the table.

The table has one row per log and run (:data:`SCHEMA`); a log that failed has
one row with its ``error`` and no run.
"""

from __future__ import annotations

import glob
import json
import logging
import os
import shutil
import time
import traceback
import uuid
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from imuprop import writers
from imuprop.errors import ConfigError, ImuPropError, InputError
from imuprop.logrun import LogOptions, run_log
from imuprop.naming import plan
from imuprop.options import RunSpec
from imuprop.outputs import atomic_path
from imuprop.progress import Progress
from imuprop.readers import REGISTRY, find_reader

if TYPE_CHECKING:
    import pyarrow as pa

#: Event kinds counted in their own ``events_<kind>`` column; any other kind counts in ``events_other``.
EVENT_KINDS = (
    "gap",
    "duplicate",
    "backwards",
    "nonfinite",
    "implausible",
    "saturation",
    "units",
    "jitter",
    "truncated",
    "corrupt",
    "listing",
    "gimbal_lock",
)

_INT, _FLOAT, _TEXT = "int64", "float64", "string"
#: The table's columns and their Arrow types, in order.
COLUMNS: tuple[tuple[str, str], ...] = (
    ("path", _TEXT),
    ("format", _TEXT),
    ("topic", _TEXT),
    ("time_source", _TEXT),
    ("run", _TEXT),
    ("method", _TEXT),
    ("solver", _TEXT),
    ("omega", _TEXT),
    ("samples", _INT),
    ("t0_ns", _INT),
    ("t1_ns", _INT),
    ("duration_s", _FLOAT),
    ("rate_hz", _FLOAT),
    ("gaps", _INT),
    ("duplicates", _INT),
    ("backwards", _INT),
    ("nonfinite", _INT),
    ("saturated", _INT),
    ("implausible", _INT),
    ("bias_mode", _TEXT),
    ("bias_x_rad_s", _FLOAT),
    ("bias_y_rad_s", _FLOAT),
    ("bias_z_rad_s", _FLOAT),
    ("bias_fit_iterations", _INT),
    ("bias_fit_rms_deg", _FLOAT),
    ("bias_fit_samples", _INT),
    ("bias_fit_run", _TEXT),
    ("reference", _TEXT),
    ("time_offset_ns", _INT),
    ("time_offset_mode", _TEXT),
    ("time_offset_standard_error_ns", _FLOAT),
    ("calibration_model", _TEXT),
    ("calibration_rms_deg", _FLOAT),
    ("calibration_best_out_of_sample", _TEXT),
    ("calibration_parameters", _TEXT),
    ("drift_against", _TEXT),
    ("drift_final_deg", _FLOAT),
    ("drift_max_deg", _FLOAT),
    ("drift_rms_deg", _FLOAT),
    ("drift_rate_deg_per_min", _FLOAT),
    ("drift_gaps_deg", _FLOAT),
    ("tilt_final_deg", _FLOAT),
    ("heading_final_deg", _FLOAT),
    ("max_norm_error", _FLOAT),
    ("max_orthogonality_error", _FLOAT),
    ("samples_per_s", _FLOAT),
    *((f"events_{kind}", _INT) for kind in EVENT_KINDS),
    ("events_other", _INT),
    ("wall_s", _FLOAT),
    ("error", _TEXT),
)

#: The drift block's figures the table has a column of (``drift_<key>``).
_DRIFT_KEYS = ("final_deg", "max_deg", "rms_deg", "rate_deg_per_min", "gaps_deg")


def schema() -> pa.Schema:
    """The table's Arrow schema (:data:`COLUMNS`)."""
    import pyarrow as pa

    return pa.schema([(name, getattr(pa, kind)()) for name, kind in COLUMNS])


@dataclass(frozen=True)
class LogOutcome:
    """What one log gave: its table rows, or the error that stopped it.

    Attributes:
        path: the log, as found.
        rows: one per run (empty when the log failed).
        error: the error's one line, naming library parameters; ``None`` on success.
        error_param: the parameter the error is about, if any.
        format: the log's format, where a reader claimed it.
        wall_s: seconds the log took on its worker.
    """

    path: str
    rows: tuple[dict[str, Any], ...] = ()
    error: str | None = None
    error_param: str | None = None
    format: str | None = None
    wall_s: float = 0.0


def _reader_suffixes() -> tuple[str, ...]:
    return tuple(s for spec in REGISTRY for s in spec.suffixes)


def _is_bag_folder(path: Path) -> bool:
    return (path / "metadata.yaml").is_file()


def _logs_in(folder: Path) -> list[Path]:
    """Logs under ``folder``: files a reader claims by suffix, and ROS 2 bag folders (not what is inside them)."""
    suffixes = _reader_suffixes()
    found: list[Path] = []
    for root, dirs, files in os.walk(folder):
        here = Path(root)
        bags = sorted(d for d in dirs if _is_bag_folder(here / d))
        found.extend(here / d for d in bags)
        dirs[:] = sorted(d for d in dirs if d not in bags)
        found.extend(here / f for f in sorted(files) if f.lower().endswith(suffixes))
    return found


def find_logs(specs: Sequence[str | Path]) -> list[Path]:
    """The logs that files, folders and glob patterns name, each once, in the order given.

    A folder is searched recursively for files whose suffix a reader claims
    and for ROS 2 bag folders; a ROS 2 bag folder is one log.

    Raises:
        InputError: a name that is neither a file, a folder nor a pattern matching something,
            or nothing found at all.
    """
    found: list[Path] = []
    for spec in specs:
        path = Path(spec)
        if path.is_dir() and not _is_bag_folder(path):
            found.extend(_logs_in(path))
        elif path.exists():
            found.append(path)
        elif glob.has_magic(str(spec)):
            matches = sorted(glob.glob(str(spec), recursive=True))
            if not matches:
                raise InputError(f"{spec}: expected a pattern matching logs, found none")
            found.extend(find_logs(matches))
        else:
            raise InputError(f"{spec}: no such file, folder or pattern")
    unique = list(dict.fromkeys(found))
    if not unique:
        raise InputError(f"{', '.join(map(str, specs))}: expected logs, found none")
    return unique


def _flat_log(path: str, report: Mapping[str, Any]) -> dict[str, Any]:
    """The columns a log's rows share, from its JSON report."""
    source, stream, bias = report["input"], report["stream"], report["bias"]
    ref = report.get("reference") or {}
    counts = ("samples", "t0_ns", "t1_ns", "duration_s", "rate_hz")
    anomalies = ("gaps", "duplicates", "backwards", "nonfinite", "saturated", "implausible")
    return {
        "path": path,
        **{k: source.get(k) for k in ("format", "topic", "time_source")},
        **{k: stream.get(k) for k in (*counts, *anomalies)},
        "bias_mode": bias["mode"],
        **dict(zip(("bias_x_rad_s", "bias_y_rad_s", "bias_z_rad_s"), bias["rad_s"], strict=True)),
        **{f"bias_fit_{k}": bias.get(k) for k in ("iterations", "rms_deg", "samples")},
        "bias_fit_run": bias.get("fit_run"),
        "reference": ref.get("source"),
        "time_offset_ns": ref.get("time_offset_ns"),
        "time_offset_mode": (ref.get("time_offset") or {}).get("mode"),
        "time_offset_standard_error_ns": (ref.get("time_offset") or {}).get("standard_error_ns"),
        **_calibration(report.get("calibration")),
        "drift_against": report.get("drift_against"),
    }


def _calibration(block: Mapping[str, Any] | None) -> dict[str, Any]:
    """The calibration columns: the model, its RMS, the best model out of sample, and each parameter as JSON."""
    if not block:
        return {}
    parameters = {p["name"]: p["value"] for p in block.get("parameters", ())}
    return {
        "calibration_model": block.get("fit"),
        "calibration_rms_deg": block.get("rms_deg"),
        "calibration_best_out_of_sample": block.get("best_out_of_sample"),
        "calibration_parameters": json.dumps(parameters, allow_nan=False),
    }


def _event_counts(kinds: Counter[str]) -> dict[str, int]:
    counts = {f"events_{kind}": kinds.get(kind, 0) for kind in EVENT_KINDS}
    counts["events_other"] = sum(n for kind, n in kinds.items() if kind not in EVENT_KINDS)
    return counts


def report_rows(path: str, report: Mapping[str, Any], wall_s: float) -> list[dict[str, Any]]:
    """One table row per run of a JSON report (:meth:`imuprop.model.Report.to_dict`)."""
    shared = _flat_log(path, report)
    runs = report["runs"]
    run_kinds: Counter[str] = Counter(e["kind"] for run in runs for e in run.get("events", ()))
    log_kinds = Counter(e["kind"] for e in report["events"]) - run_kinds
    rows = []
    for run in runs:
        drift, numerical = run["drift"], run["numerical"]
        kinds = log_kinds + Counter(e["kind"] for e in run.get("events", ()))
        rows.append(
            {
                **shared,
                "run": f"{run['method']}/{run['solver']}/{run['omega']}",
                **{k: run[k] for k in ("method", "solver", "omega", "samples_per_s")},
                **{f"drift_{k}": drift.get(k) for k in _DRIFT_KEYS},
                "tilt_final_deg": (drift.get("tilt") or {}).get("final_deg"),
                "heading_final_deg": (drift.get("heading") or {}).get("final_deg"),
                **{k: numerical.get(k) for k in ("max_norm_error", "max_orthogonality_error")},
                **_event_counts(kinds),
                "wall_s": wall_s,
            }
        )
    return rows


def process_log(
    path: str, options: LogOptions, runs: Sequence[RunSpec], outputs: Sequence[str] = (), *, own_process: bool = False
) -> LogOutcome:
    """One log's work: the pipeline, its outputs (``.json`` report, ``.rrd``) and its rows; never raises.

    Args:
        path: the log.
        options: as for :func:`imuprop.logrun.run_log`.
        runs: the runs to integrate.
        outputs: files to write the result to (their suffix picks the writer).
        own_process: the process runs nothing but imuprop's work (a worker of the embedded
            cluster): numba may skip its probes (:func:`imuprop.propagate.own_process`).

    Returns:
        The rows, or the error (an unexpected one is named with its type).
    """
    from imuprop.writers.report import json_safe

    if own_process:
        from imuprop import propagate

        propagate.own_process()
    start = time.perf_counter()
    try:
        fmt: str | None = find_reader(Path(path)).format
    except ImuPropError:
        fmt = None
    try:
        # A report alone needs no run's samples (a recording does): the runs are then scored a few at a time.
        samples = any(Path(out).suffix.lower() != ".json" for out in outputs)
        result = run_log(path, options, runs, keep_samples=samples)
        for out in outputs:
            writers.write(out, result)
        report = json_safe(result.report.to_dict())
    except ImuPropError as exc:
        return LogOutcome(path, error=str(exc), error_param=exc.param, format=fmt, wall_s=time.perf_counter() - start)
    except Exception as exc:  # a failed log never stops the batch; the table says why
        where = traceback.extract_tb(exc.__traceback__)[-1]
        text = " ".join(
            f"unexpected {type(exc).__name__}: {exc} (at {Path(where.filename).name}:{where.lineno})".split()
        )
        return LogOutcome(path, error=text, format=fmt, wall_s=time.perf_counter() - start)
    wall_s = time.perf_counter() - start
    return LogOutcome(path, rows=tuple(report_rows(path, report, wall_s)), format=fmt, wall_s=wall_s)


def _error_row(outcome: LogOutcome, message: str) -> dict[str, Any]:
    return {"path": outcome.path, "format": outcome.format, "wall_s": outcome.wall_s, "error": message}


def parts_folder(table: Path) -> Path:
    """Where a running batch keeps each finished log's rows: ``<table>.parts/``."""
    return table.with_name(table.name + ".parts")


def earlier_rows(source: Path) -> pa.Table:
    """The rows of a batch's table or part file ``source``, in :func:`schema`.

    Raises:
        InputError: not a Parquet file, or not with the table's columns and types
            (another table, or one an older imuprop wrote).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        return pq.read_table(source).select([n for n, _ in COLUMNS]).cast(schema())
    except (pa.ArrowException, KeyError, OSError) as exc:
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(f"{source}: expected the rows of an earlier batch's table to resume, found: {why}") from None


class TableSink:
    """Rows streamed into part files as logs finish, consolidated into the table at the end.

    The rows of the logs that finished within ``flush_s`` of each other go
    into one part: a part costs the batch's process a Parquet write and two
    fsyncs, on the cores the workers need. :meth:`flush` writes what is held;
    the driver calls it when the batch ends or is interrupted, so only a
    process killed outright loses rows, those of its last ``flush_s``.

    Args:
        table: the Parquet table.
        resume: keep the table's rows and any parts an interrupted batch left.
        flush_s: seconds between part files, at most.

    Raises:
        ConfigError: parts of an interrupted batch are there and ``resume`` is not set.
    """

    def __init__(self, table: Path, *, resume: bool, flush_s: float = 1.0) -> None:
        self.table = table
        self.parts = parts_folder(table)
        self.flush_s = flush_s
        self._held: list[Mapping[str, Any]] = []
        self._flushed = time.monotonic()
        if self.parts.exists() and not resume:
            raise ConfigError(
                f"resume not set: an interrupted batch left its results in {self.parts}; set it to keep "
                "them, or remove the folder",
                param="resume",
            )
        self.resume = resume

    def done(self) -> set[Path]:
        """The logs the table and the parts already hold, resolved (empty without ``resume``).

        Raises:
            InputError: the table or a part is not the rows of a batch (:func:`earlier_rows`).
        """
        if not self.resume:
            return set()
        sources = [p for p in (self.table, *self._parts()) if p.is_file()]
        return {Path(p).resolve() for src in sources for p in earlier_rows(src).column("path").to_pylist()}

    def _parts(self) -> list[Path]:
        """The finished parts, in the order written (a part being written is a hidden temporary file)."""
        if not self.parts.is_dir():
            return []
        return sorted(p for p in self.parts.glob("*.parquet") if not p.name.startswith("."))

    def add(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Hold one log's rows; write what is held when ``flush_s`` has passed since the last part."""
        self._held.extend(rows)
        if time.monotonic() - self._flushed >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        """Write the rows held as one part file, atomically."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        self._flushed = time.monotonic()
        if not self._held:
            return
        self.parts.mkdir(exist_ok=True)
        name = f"{time.time_ns():020d}-{uuid.uuid4().hex[:8]}.parquet"
        with atomic_path(self.parts / name) as tmp:
            pq.write_table(pa.Table.from_pylist(self._held, schema=schema()), tmp)
        self._held = []

    def consolidate(self) -> int:
        """Gather the earlier table (``resume``) and every part into the table, sorted by path; returns its rows."""
        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.parquet as pq

        self.flush()
        sources = self._parts()
        if self.resume and self.table.is_file():
            sources.insert(0, self.table)
        tables = [earlier_rows(src) for src in sources]
        merged = pa.concat_tables(tables) if tables else schema().empty_table()
        merged = merged.take(pc.sort_indices(merged, sort_keys=[("path", "ascending")]))
        with atomic_path(self.table) as tmp:
            pq.write_table(merged, tmp)
        shutil.rmtree(self.parts, ignore_errors=True)
        return int(merged.num_rows)


@dataclass
class BatchSummary:
    """How a batch went.

    Attributes:
        logs: logs found.
        skipped: logs the table already held (``resume``).
        succeeded: logs whose runs are in the table.
        failed: ``(path, message)`` of each log that failed.
        rows: rows in the consolidated table.
        wall_s: seconds the batch took.
    """

    logs: int = 0
    skipped: int = 0
    succeeded: int = 0
    failed: list[tuple[str, str]] = field(default_factory=list)
    rows: int = 0
    wall_s: float = 0.0


#: The embedded cluster's workers run one log at a time with the GIL held: no stack sampling every
#: 10 ms, and the event loop's health checks and monitors at the pace of logs, not of milliseconds.
_QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}


@contextmanager
def dask_client(*, workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A :class:`distributed.Client` of an existing scheduler, or of an embedded local cluster.

    Args:
        workers: worker processes of the local cluster (one thread each); default one per core.
        scheduler: the address of an existing scheduler (``tcp://host:8786``), whose
            workers see the same paths.

    Raises:
        ConfigError: both given, or the scheduler cannot be reached.
    """
    from distributed import Client, LocalCluster

    if scheduler is not None:
        if workers is not None:
            raise ConfigError("workers: applies to the local cluster, not to scheduler=ADDRESS", param="workers")
        from distributed.comm.addressing import get_address_host_port

        try:
            # Checked before a client is made: one that fails to start on a bad address leaves its event
            # loop's runner half started, and the next client in the process fails on an assertion.
            get_address_host_port(scheduler)  # a known scheme and a port
            client = Client(scheduler, timeout=10)  # type: ignore[no-untyped-call]
        except (OSError, TimeoutError, ValueError) as exc:  # ValueError: not an address (no port, unknown protocol)
            raise ConfigError(f"scheduler {scheduler!r}: cannot connect: {exc}", param="scheduler") from None
        with client:
            yield client
        return
    import dask

    n = workers or os.cpu_count() or 1
    # Dask sets MALLOC_TRIM_THRESHOLD_ in its workers, which turns off glibc's adaptive mmap threshold:
    # every large array is then mapped and unmapped afresh, and the readers' parsing runs twice as long.
    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    # A task runs in a worker thread, and glibc gives threads arenas of their own whose heaps it unmaps
    # when they empty: each log then faults its pages in afresh, ~50 % more faults and ~10 % more CPU
    # than the same log in a main thread. One arena for the process, as a plain run has.
    # (A value the user set wins: Dask takes the process's environment over its configuration.)
    environ["MALLOC_ARENA_MAX"] = "1"
    saved = dict(os.environ)  # the nannies run here, and put their workers' variables into os.environ
    try:
        with dask.config.set({"distributed.nanny.pre-spawn-environ": environ, **_QUIET_WORKERS}):
            cluster = LocalCluster(  # type: ignore[no-untyped-call]
                n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.ERROR
            )
        with cluster, Client(cluster) as client:  # type: ignore[no-untyped-call]
            yield client
    finally:
        os.environ.clear()
        os.environ.update(saved)


def _note(bar: Progress, summary: BatchSummary, total: int) -> None:
    done = summary.succeeded + len(summary.failed)
    bar.note = f"{summary.succeeded} done, {len(summary.failed)} failed, {total - done} left"
    bar.advance()


def run_batch(
    logs: Sequence[Path],
    table: Path,
    *,
    options: LogOptions,
    runs: Sequence[RunSpec],
    outputs: Sequence[Sequence[str]] | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    progress: bool = False,
    describe: Callable[[str, str | None], str] | None = None,
) -> BatchSummary:
    """Run every log through the pipeline on Dask, streaming rows into ``table`` as logs finish.

    Args:
        logs: the logs (:func:`find_logs`).
        table: the Parquet table, checked by the caller.
        options: as for :func:`imuprop.logrun.run_log`, the same for every log.
        runs: the runs of every log.
        outputs: per log (in order), the files its result is written to.
        workers: see :func:`dask_client`.
        scheduler: see :func:`dask_client`.
        resume: skip the logs the table (or an interrupted batch's parts) already holds.
        progress: a bar of logs done, failed and left, on a terminal only.
        describe: turns an error's message and parameter into the text the table keeps.

    Returns:
        The summary; failed logs are in the table with their error, never raised.
    """
    started = time.perf_counter()
    sink = TableSink(table, resume=resume)
    done = sink.done()
    todo = [(log, outs) for log, outs in zip(logs, outputs or [()] * len(logs), strict=True)]
    todo = [(log, outs) for log, outs in todo if log.resolve() not in done]
    summary = BatchSummary(logs=len(logs), skipped=len(logs) - len(todo))
    if todo:
        _submit_all(
            todo,
            sink,
            summary,
            options=options,
            runs=runs,
            workers=workers,
            scheduler=scheduler,
            progress=progress,
            describe=describe,
        )
    summary.rows = sink.consolidate()
    summary.wall_s = time.perf_counter() - started
    return summary


def _submit_all(
    todo: Sequence[tuple[Path, Sequence[str]]],
    sink: TableSink,
    summary: BatchSummary,
    *,
    options: LogOptions,
    runs: Sequence[RunSpec],
    workers: int | None,
    scheduler: str | None,
    progress: bool,
    describe: Callable[[str, str | None], str] | None,
) -> None:
    """Submit every log, and write each one's rows as it finishes."""
    from distributed import as_completed

    with (
        dask_client(workers=workers, scheduler=scheduler) as client,
        Progress(len(todo), "batch", enabled=progress) as bar,
    ):
        futures = {
            client.submit(
                process_log, str(log), options, tuple(runs), tuple(outs), own_process=scheduler is None, pure=False
            ): str(log)
            for log, outs in todo
        }
        try:
            for future in as_completed(futures):  # type: ignore[no-untyped-call]
                try:
                    outcome: LogOutcome = future.result()
                except Exception as exc:  # a worker lost with its log: the log failed, not the batch
                    outcome = LogOutcome(futures[future], error=" ".join(f"{type(exc).__name__}: {exc}".split()))
                future.release()
                if outcome.error is None:
                    sink.add(outcome.rows)
                    summary.succeeded += 1
                else:
                    message = describe(outcome.error, outcome.error_param) if describe else outcome.error
                    sink.add([_error_row(outcome, message)])
                    summary.failed.append((outcome.path, message))
                _note(bar, summary, len(todo))
        finally:  # an interrupted batch keeps every log that finished
            sink.flush()


def plan_outputs(
    logs: Sequence[Path], out_dir: Path | None, *, name: str | None = None, rrd: bool = False
) -> list[list[str]]:
    """Per log, its report (and ``.rrd``) in ``out_dir`` named by the template ``name`` (``{stem}``); checked first.

    Raises:
        ConfigError: two logs whose outputs would be the same file, or ``rrd`` or ``name`` without ``out_dir``.
        OutputError: an output that cannot be written (:func:`imuprop.outputs.check_output`).
    """
    if out_dir is None:
        for param, given in (("rrd", rrd), ("out_name", name is not None)):
            if given:
                raise ConfigError(f"{param}: expected together with out_dir=DIR, which is not given", param=param)
        return [[] for _ in logs]
    name = "{stem}" if name is None else name
    if not Path(name).name.strip() or name.endswith(("/", os.sep)):  # "" or "sub/" would name every report ".json"
        found = f" {name!r}: expected a file name, such as {{stem}}" if name else ": expected a file name, found none"
        raise ConfigError(f"out_name{found}", param="out_name")
    templates = {"out_name": [str(out_dir / f"{name}.json"), *([str(out_dir / f"{name}.rrd")] if rrd else [])]}
    planned = [per_log["out_name"] for per_log in plan(templates, logs)]
    for paths in planned:
        for out in paths:
            writers.check_output(out, inputs=logs, option="out_dir")
    return planned


__all__ = [
    "COLUMNS",
    "EVENT_KINDS",
    "BatchSummary",
    "LogOutcome",
    "TableSink",
    "dask_client",
    "find_logs",
    "parts_folder",
    "plan_outputs",
    "process_log",
    "report_rows",
    "run_batch",
    "schema",
]
