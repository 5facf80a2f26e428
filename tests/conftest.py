"""Shared fixtures.

Real recordings live in ``../shared/realdata`` beside the checkout. Tests that
need them use the ``realdata`` fixture: they skip with a reason where the folder
is absent, unless ``IMUPROP_REQUIRE_REALDATA=1`` (set by ``.ci/run``), in which
case a missing folder is a failure.
"""

from __future__ import annotations

import io
import os
import re
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING, TypeAlias, TypedDict, cast

import numpy as np
import pytest
from numpy.typing import ArrayLike

from imuprop.model import GyroStream

if TYPE_CHECKING:
    from rosbags.typesys.stores import ros1_noetic, ros2_humble

    ImuMessage: TypeAlias = ros1_noetic.sensor_msgs__msg__Imu | ros2_humble.sensor_msgs__msg__Imu

REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"


class Terminal(io.StringIO):
    """Standard error as a terminal: progress bars are drawn on it (see the ``terminal`` fixture)."""

    def isatty(self) -> bool:
        return True

    def draws(self) -> list[str]:
        """Every line drawn, in order: each bar's redraws one by one, without their line ends."""
        return [d.rstrip("\n") for d in self.getvalue().split("\r") if d.strip()]

    @staticmethod
    def share(draw: str) -> int:
        """The percentage a bar's draw shows."""
        found = re.search(r"\] +(\d+)%", draw)
        assert found is not None, draw
        return int(found.group(1))

    def clear(self) -> None:
        self.seek(0)
        self.truncate()


@pytest.fixture
def terminal(monkeypatch: pytest.MonkeyPatch) -> Terminal:
    """A :class:`Terminal` as the standard error bars and notices draw on, from the first step and at every step.

    It replaces the ``sys`` that :mod:`imuprop.progress` sees rather than ``sys.stderr`` itself, which
    pytest's capture sets again as the test starts.
    """
    from imuprop import progress

    out = Terminal()
    monkeypatch.setattr(progress, "sys", SimpleNamespace(stderr=out))
    monkeypatch.setattr(progress, "DELAY_S", 0.0)
    monkeypatch.setattr(progress, "_REFRESH_S", 0.0)
    return out


@pytest.fixture(scope="session")
def realdata() -> Path:
    """The real-recordings folder, or a skip (a failure when it is required)."""
    if REALDATA.is_dir():
        return REALDATA
    if os.environ.get("IMUPROP_REQUIRE_REALDATA") == "1":
        pytest.fail(f"IMUPROP_REQUIRE_REALDATA=1 but {REALDATA} is missing")
    pytest.skip(f"real recordings not found at {REALDATA}")


@pytest.fixture
def private_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """HOME and the XDG folders inside ``tmp_path``: rerun's and Mesa's config, caches and
    analytics stay out of the user's home directory."""
    for var in ("HOME", "XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME", "XDG_STATE_HOME"):
        folder = tmp_path / "env" / var.lower()
        folder.mkdir(parents=True)
        monkeypatch.setenv(var, str(folder))
    return tmp_path / "env"


def synthetic_stream(
    n: int,
    seed: int,
    *,
    t0_ns: int,
    dt_ns: int,
    frame_id: str,
    omega_scale: float = 1.0,
    delay_ns: int = 500,
    delay_jitter_ns: int = 0,
) -> GyroStream:
    """A gyro stream of ``n`` seeded random samples for writing logs in tests.

    ``t_ns`` advances by ``dt_ns`` from ``t0_ns``; ω and the accelerometer are
    standard normal (ω times ``omega_scale``); the record times ``alt_t_ns``
    follow the stamps by ``delay_ns`` plus up to ``delay_jitter_ns`` of seeded jitter.
    """
    rng = np.random.default_rng(seed)
    t = t0_ns + np.arange(n, dtype=np.int64) * dt_ns
    omega = rng.normal(size=(n, 3)) * omega_scale
    accel = rng.normal(size=(n, 3))
    jitter = rng.integers(0, delay_jitter_ns, n) if delay_jitter_ns else 0
    return GyroStream(
        t_ns=t,
        omega_b=omega,
        source="test",
        format="sim",
        frame_id=frame_id,
        accel=accel,
        alt_t_ns=t + delay_ns + jitter,
    )


class BagOptions(TypedDict, total=False):
    """The keyword options of ``write_bag`` that tests choose per case."""

    storage: str
    profile: str
    compression: str
    big_endian: bool


class ReadKeywords(TypedDict, total=False):
    """The keyword options of ``imuprop.read`` that tests choose per case."""

    topic: str | None
    time_source: str | None
    time_col: str | None
    gyro_cols: tuple[str, str, str] | None
    gyro_unit: str | None
    time_unit: str | None
    delimiter: str | None
    progress: bool


class IntegrateOptions(TypedDict, total=False):
    """The keyword options of ``integrate`` that tests choose per case."""

    method: str
    solver: str
    omega: str
    omega_frame: str
    bias: str | ArrayLike | None
    initial: str | ArrayLike | None
    renormalize: str | int
    gimbal_margin_deg: float


def as_imu_message(message: object) -> ImuMessage:
    """A deserialized message known to be a sensor_msgs/Imu, typed as one.

    rosbags' deserializers return ``object``. The message is an instance of the
    ROS 1 (Noetic) or ROS 2 (Humble) class, or, from ``AnyReader`` on a ROS 1 bag,
    of a class built from the bag's own definition, which has the same fields.
    """
    return cast("ImuMessage", message)
