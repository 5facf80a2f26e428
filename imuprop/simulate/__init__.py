"""Synthetic gyro logs: motions with analytic truth, and the logs ``imuprop simulate`` writes.

* :mod:`imuprop.simulate.motions`: closed-form motions (the truth is never integrated);
* :mod:`imuprop.simulate.logs`: a stream written as a log whose format the suffix names
  (CSV here, bags and MCAP by :mod:`imuprop.simulate.bag`).

These logs are inputs for the readers and the pipeline, apart from the result
writers of :mod:`imuprop.writers`.
"""

from __future__ import annotations

from imuprop.simulate.motions import (
    DEFAULT_RAMP_S,
    MOTIONS,
    MotionSpec,
    SimulatedMotion,
    delta_angles,
    motion,
    sensor_matrix,
    time_warp,
    to_stream,
)

__all__ = [
    "DEFAULT_RAMP_S",
    "MOTIONS",
    "MotionSpec",
    "SimulatedMotion",
    "delta_angles",
    "motion",
    "sensor_matrix",
    "time_warp",
    "to_stream",
]
