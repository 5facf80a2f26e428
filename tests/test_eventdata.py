"""Each event kind's data matches its TypedDict: every required key, no key the type does not name."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, get_type_hints

import numpy as np
import pytest

import imuprop
from imuprop import eventdata, quality
from imuprop import simulate as sim
from imuprop.eventdata import payload
from imuprop.model import Event, GyroStream
from imuprop.options import TimingPolicy

TYPED: Mapping[str, Any] = {
    "gap": eventdata.GapData,
    "duplicate": eventdata.DuplicateData,
    "backwards": eventdata.BackwardsData,
    "nonfinite": eventdata.NonfiniteData,
    "implausible": eventdata.ImplausibleData,
    "saturation": eventdata.SaturationData,
    "gimbal_lock": eventdata.GimbalData,
    "truncated": eventdata.DamageData,
    "corrupt": eventdata.DamageData,
    "listing": eventdata.DamageData,
    "dropout": eventdata.DamageData,
    "skipped": eventdata.SkippedData,
}


def check_typed(events: list[Event] | tuple[Event, ...]) -> set[str]:
    """Assert every event of a typed kind carries exactly what its TypedDict allows; the kinds seen."""
    seen = set()
    for e in events:
        typed = TYPED.get(e.kind)
        if typed is None:
            continue
        seen.add(e.kind)
        keys = set(e.data)
        assert typed.__required_keys__ <= keys, (e.kind, typed.__required_keys__ - keys)
        assert keys <= set(get_type_hints(typed)), (e.kind, keys - set(get_type_hints(typed)))
    return seen


@pytest.fixture(scope="module")
def damaged() -> GyroStream:
    """Coning at 100 Hz with one of each repairable anomaly and a clipped axis."""
    m = sim.motion("coning", rate_hz=100.0, duration_s=6.0)
    s = sim.to_stream(m, source="damaged.csv")
    t, omega = s.t_ns.copy(), s.omega_b.copy()
    t[300:] += 500_000_000  # a gap
    t[100] = t[99]  # a duplicate
    t[200], t[201] = t[201], t[200]  # a backward step
    level = 0.8 * float(np.abs(omega[:, 0]).max())
    omega[:, 0] = np.clip(omega[:, 0], -level, level)
    omega[400] = np.nan
    omega[450, 1] = 1e9  # implausible
    return GyroStream(t_ns=t, omega_b=omega, source=s.source, format="csv", alt_t_ns=np.sort(t) + 1000)


def test_detected_and_repaired_events_match_their_types(damaged: GyroStream) -> None:
    found = check_typed(quality.detect(damaged))
    assert found == {"gap", "duplicate", "backwards", "nonfinite", "implausible", "saturation"}
    _, repaired = quality.repair(damaged, TimingPolicy(on_duplicate="average", on_nonfinite="drop"))
    assert check_typed(repaired) >= {"gap", "duplicate", "backwards", "nonfinite", "implausible"}
    assert all("action" in e.data for e in repaired if e.kind in TYPED)


def test_gimbal_events_carry_their_departure(tmp_path: Path) -> None:
    stream = sim.to_stream(sim.motion("gimbal-pass", rate_hz=200.0, duration_s=6.0), source=str(tmp_path / "p.csv"))
    report = imuprop.compare(stream, runs="all")
    locks = [e for r in report.runs for e in r.events if e.kind == "gimbal_lock"]
    assert locks
    assert check_typed(locks) == {"gimbal_lock"}
    assert any("jump_deg" in payload(e, "gimbal_lock") for e in locks)


def test_a_cut_csv_row_is_a_typed_truncated_event(tmp_path: Path) -> None:
    log = tmp_path / "cut.csv"
    log.write_text("t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n0,0.1,0.2,0.3\n5,0.4,0.5,0.6\n10,0.7")
    events = imuprop.read(log).events
    assert check_typed(events) == {"truncated"}
    assert payload(events[0], "truncated").get("line") == 4


def test_payload_refuses_another_kind(damaged: GyroStream) -> None:
    gap = next(e for e in quality.detect(damaged) if e.kind == "gap")
    assert payload(gap, "gap")["dt_ns"] > 400_000_000
    with pytest.raises(ValueError, match="expected a duplicate event, found gap"):
        payload(gap, "duplicate")
    damage = Event("listing", 0, 0, "stale listing", {"listed": 3, "read": 4})
    assert payload(damage, "truncated").get("read") == 4


def test_ulog_damage_and_dropouts_are_typed(tmp_path: Path) -> None:
    from ulog_bytes import sensor_gyro_log

    raw = sensor_gyro_log(10, dropouts={3: 20}, short_after=(6,)).bytes()
    log = tmp_path / "damaged.ulg"
    log.write_bytes(raw[:-5])
    assert check_typed(imuprop.read(log).events) == {"dropout", "corrupt", "truncated"}
