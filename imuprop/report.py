"""The report stage: the stages' typed results gathered into one :class:`~imuprop.model.Report`."""

from __future__ import annotations

from imuprop.metrics import Scoring
from imuprop.model import AlignmentInfo, BiasInfo, CalibrationInfo, EnvelopeInfo, Event, GyroStream, InputInfo, Report
from imuprop.quality import Prepared
from imuprop.reference import Alignment


def build(
    stream: GyroStream,
    prepared: Prepared,
    alignment: Alignment,
    bias: BiasInfo,
    scoring: Scoring,
    *,
    calibration: CalibrationInfo | None = None,
    envelope: EnvelopeInfo | None = None,
) -> Report:
    """The report of one pipeline run.

    Events are listed as found: the reader's, the repairs', the reference's,
    then each run's.

    Args:
        stream: the stream as read.
        prepared: the quality stage's result.
        alignment: the alignment stage's result.
        bias: the bias stage's result.
        scoring: the scoring stage's result.
        calibration: the calibration fit's block, when one was fitted.
        envelope: the noise envelope's block, when a noise model was given.
    """
    events: list[Event] = [*stream.events, *prepared.events]
    if alignment.reference is not None:
        events.extend(alignment.reference.events)
    for result in scoring.results:
        events.extend(result.events)
    q0 = alignment.q0_wxyz
    return Report(
        input=InputInfo(stream.source, stream.format, stream.topic, stream.time_source),
        stream=prepared.summary,
        bias=bias,
        reference=alignment.info,
        runs=scoring.results,
        events=tuple(events),
        alignment=AlignmentInfo(
            mode=alignment.mode.value,
            t_ns=int(alignment.work.t_ns[0]),
            quat_wxyz=(float(q0[0]), float(q0[1]), float(q0[2]), float(q0[3])),
            excluded_before=alignment.excluded_before,
        ),
        drift_against=scoring.against,
        drift_note=scoring.note,
        calibration=calibration,
        envelope=envelope,
    )


__all__ = ["build"]
