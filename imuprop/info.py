"""``imuprop info``: what a log holds, as a human table or as JSON.

For bags and MCAP files: every topic with its type and count, and for each
``sensor_msgs/Imu`` topic the report's ``stream`` block (rate, dt range,
duration, gap/duplicate/backwards/non-finite/saturated counts from
:func:`imuprop.quality.detect`), the |ω| range, whether the log's own
orientation is a valid reference, the frame ids and the transport delay
(record time − header stamp). For tables: the columns and the units
recognised, and the same stream block. For PX4 ULog files: the topics, the
hardware and software versions from the log's info messages, and the stream
block of each gyro topic.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from imuprop import quality
from imuprop._version import __version__
from imuprop.model import SCHEMA_VERSION, Event, GyroStream
from imuprop.options import TimingPolicy
from imuprop.quality import summary_lines

#: What the rates in ``info``'s topic table are: one definition, the report's.
RATE_NOTE = "1 / median interval, as in the stream block and the report; ~ not read: (count - 1) / listed span"

#: Events of each kind listed in the table, largest first.
EVENTS_PER_KIND = 3


def _stream_entry(stream: GyroStream, policy: TimingPolicy) -> dict[str, Any]:
    events = quality.detect(stream, policy)
    block = quality.summarize(stream, events).to_dict()
    omega_range = quality.abs_omega_range(stream.omega_b)  # every finite row, spikes included
    entry: dict[str, Any] = {
        "topic": stream.topic,
        "time_source": stream.time_source,
        "stream": block,
        "omega_abs_rad_s": {
            "min": omega_range[0] if omega_range else None,
            "max": omega_range[1] if omega_range else None,
        },
        "gap_factor": policy.gap_factor,
        "accel": stream.accel is not None,
        "reference": None,
        "frame_id": stream.frame_id,
        "events": [e.to_dict() for e in (*stream.events, *events)],
    }
    meta = dict(stream.meta)
    if "frame_ids" in meta:
        entry["frame_ids"] = meta["frame_ids"]
    if stream.reference is not None:
        entry["reference"] = {"source": stream.reference.source, "samples": len(stream.reference)}
    elif "orientation_placeholder" in meta:
        entry["reference_absent_because"] = f"orientation is a constant {meta['orientation_placeholder']} placeholder"
    elif "orientation_valid" in meta:
        entry["reference_absent_because"] = "no valid orientation (covariance[0] = -1, all zeros or not unit norm)"
    if stream.alt_t_ns is not None and len(stream):
        delay = stream.alt_t_ns - stream.t_ns if stream.time_source == "header" else stream.t_ns - stream.alt_t_ns
        entry["record_minus_header_ns"] = {
            "min": int(delay.min()),
            "median": int(np.median(delay)),
            "max": int(delay.max()),
        }
    return entry


def ros_type_name(msgtype: str, encoding: str) -> str:
    """A message type as its ROS version spells it: ``sensor_msgs/Imu`` in ROS 1, ``sensor_msgs/msg/Imu`` in ROS 2."""
    return msgtype.replace("/msg/", "/", 1) if encoding == "ros1" else msgtype


def _topic_entry(t: dict[str, Any]) -> dict[str, Any]:
    """A topic of the container's listing; its rate is the listing's mean until the stream is read."""
    return {
        "name": t["name"],
        "type": ros_type_name(t["type"], t["encoding"]),
        "count": t["count"],
        "encoding": t["encoding"],
        "rate_hz": t["rate_hz"],
        "rate_from": "listing_mean",
    }


def build_info(
    path: str | Path,
    *,
    topic: str | None = None,
    time_source: str | None = None,
    gap_factor: float | None = None,
    full_scale_rad_s: float | None = None,
    **options: Any,
) -> dict[str, Any]:
    """Everything ``imuprop info`` shows, JSON-safe.

    Args:
        path: any log imuprop reads.
        topic: only this IMU topic (bags, MCAP); default every IMU topic.
        time_source: ``header`` or ``log`` (bags, MCAP); ``None`` is the default, ``header``.
        gap_factor: a gap is an interval above this × the median interval, as
            when integrating; ``None`` is :class:`~imuprop.options.TimingPolicy`'s default.
        full_scale_rad_s: the gyro's full scale in rad/s, for the saturation
            check (``TimingPolicy.full_scale_rad_s``).
        **options: further :class:`~imuprop.readers.ReadOptions` fields (CSV options, ``progress``).

    Returns:
        ``schema_version``, ``imuprop_version``, ``input``, ``topics`` (bags and
        ULog: name, type in its ROS version's spelling, count, encoding, ``rate_hz``
        and ``rate_from``: ``median_interval`` for an IMU topic read, the
        stream block's ``rate_hz`` = 1 / median interval, else
        ``listing_mean`` = (count − 1) / span of the listed record times),
        ``table`` (CSV), ``log_info`` (ULog: hardware and software versions),
        ``streams`` (one entry per IMU topic, each with its
        report's ``stream`` block), ``stream`` (the block itself when there is one
        stream) and ``events`` (container damage).
    """
    from imuprop.readers import describe, find_reader, read

    p = Path(path)
    spec = find_reader(p)
    policy = TimingPolicy.from_options({"gap_factor": gap_factor, "full_scale_rad_s": full_scale_rad_s})
    if time_source is not None:
        options["time_source"] = time_source
    described = describe(p, topic=topic, **options)
    fmt = described.get("format", spec.format)
    out: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "imuprop_version": __version__,
        "input": {"path": str(p), "format": fmt, "topic": topic, "time_source": time_source or "header"},
    }
    streams: list[dict[str, Any]] = []
    if described.get("log_info"):
        out["log_info"] = described["log_info"]
    if "topics" in described:
        topics = described["topics"]
        out["topics"] = [_topic_entry(t) for t in topics]
        names = [t["name"] for t in topics if t["is_imu"] and t["count"] != 0]  # empty ones stay listed
        if topic is not None:
            names = [topic]
        for name in names:
            stream = read(p, topic=name, **options)
            streams.append(_stream_entry(stream, policy))
            n_read = int(stream.meta.get("messages_read", 0))
            for t in out["topics"]:
                if t["name"] == name:
                    if n_read > int(t["count"] or 0):
                        t["count"] = n_read  # a stale listing counts fewer (see its event): show what was read
                    t["rate_hz"], t["rate_from"] = streams[-1]["stream"]["rate_hz"], "median_interval"
        out["events"] = described.get("events", [])
    else:
        out["table"] = described
        streams.append(_stream_entry(read(p, **options), policy))
        out["events"] = []
    out["streams"] = streams
    if len(streams) == 1:
        out["stream"] = streams[0]["stream"]
        out["input"]["topic"] = streams[0]["topic"]
        out["input"]["time_source"] = streams[0]["time_source"]
    return out


def _fmt_ms(ns: float) -> str:
    return f"{ns * 1e-6:.3f} ms"


def render(info: dict[str, Any]) -> str:
    """The human table of :func:`build_info`'s result."""
    lines = [f"{info['input']['path']}  ({info['input']['format']})"]
    lines += _render_container(info)
    for s in info["streams"]:
        lines += _render_stream(s)
    return "\n".join(lines) + "\n"


def _render_container(info: dict[str, Any]) -> list[str]:
    lines: list[str] = []
    for label, value in info.get("log_info", {}).items():
        lines.append(f"  {label + ':':<18}{value}")
    if "topics" in info:
        width = max([len("topic"), *(len(t["name"]) for t in info["topics"])])
        twidth = max([len("type"), *(len(t["type"]) for t in info["topics"])])
        lines.append(f"  {'topic':<{width}}  {'type':<{twidth}}  {'count':>8}  {'rate':>12}")
        for t in info["topics"]:
            rate = "-" if t["rate_hz"] is None else f"{t['rate_hz']:.3f} Hz"
            mark = "~" if t["rate_hz"] is not None and t["rate_from"] == "listing_mean" else ""
            lines.append(f"  {t['name']:<{width}}  {t['type']:<{twidth}}  {t['count']:>8}  {mark + rate:>12}")
        lines.append(f"  rate: {RATE_NOTE}")
    if "table" in info:
        table = info["table"]
        lines.append(f"  columns: {', '.join(map(str, table.get('columns', [])))}")
        time = table.get("time", {})
        gyro = table.get("gyro", {})
        lines.append(f"  time: {time.get('column')} [{time.get('unit')}]")
        lines.append(
            f"  gyro: {', '.join(map(str, gyro.get('columns', [])))} [{gyro.get('unit')}"
            + (f", from {gyro['unit_from']}]" if gyro.get("unit_from") else "]")
            + (" rotation increments (delta angles)" if gyro.get("input") == "delta-angle" else "")
        )
        for key in ("accel", "quaternion"):
            if table.get(key):
                lines.append(f"  {key}: {', '.join(map(str, table[key]))}")
    for e in info.get("events", []):
        lines.append(f"  ! {e['kind']}: {e['detail']}")
    return lines


def _render_stream(s: dict[str, Any]) -> list[str]:
    lines: list[str] = []
    b = s["stream"]
    dt = b["dt_ns"]
    lines.append("")
    lines.append(f"IMU {s['topic'] or '(table)'}  (time source: {s['time_source']})")
    lines.append(f"  samples      {b['samples']} over {b['duration_s']:.3f} s, t0 {b['t0_ns']} ns")
    lines.append(
        f"  rate         {b['rate_hz']:.3f} Hz (dt median {_fmt_ms(dt['median'])}, "
        f"min {_fmt_ms(dt['min'])}, max {_fmt_ms(dt['max'])})"
    )
    lines.append(
        f"  anomalies    gaps {b['gaps']}, duplicates {b['duplicates']}, backwards {b['backwards']}, "
        f"non-finite {b['nonfinite']}, saturated {b['saturated']}"
    )
    w = s["omega_abs_rad_s"]
    if w["max"] is not None:
        lines.append(f"  |omega|      {w['min']:.6g} .. {w['max']:.6g} rad/s")
    if s.get("frame_ids"):
        lines.append(f"  frame_id     {', '.join(repr(f) for f in s['frame_ids'])}")
    if "record_minus_header_ns" in s:
        d = s["record_minus_header_ns"]
        lines.append(f"  record-stamp {_fmt_ms(d['median'])} median (min {_fmt_ms(d['min'])}, max {_fmt_ms(d['max'])})")
    if s["reference"] is not None:
        lines.append(f"  reference    orientation present, {s['reference']['samples']} valid samples")
    else:
        lines.append(
            f"  reference    none{': ' + s['reference_absent_because'] if 'reference_absent_because' in s else ''}"
        )
    events = [Event(e["kind"], e["t0_ns"], e["t1_ns"], e["detail"], e.get("data", {})) for e in s["events"]]
    summary = summary_lines(events, limit=EVENTS_PER_KIND, t0_ns=b["t0_ns"] if b["samples"] else None)
    if summary:
        lines.append(f"  events       (gap factor {s['gap_factor']:g}; the largest {EVENTS_PER_KIND} of each kind)")
        lines += [f"    {line}" for line in summary]
    return lines


__all__ = ["RATE_NOTE", "build_info", "render", "ros_type_name"]
