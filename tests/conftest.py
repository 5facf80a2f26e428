"""Shared fixtures.

Real recordings live in ``../shared/realdata`` beside the checkout. Tests that
need them use the ``realdata`` fixture: they skip with a reason where the folder
is absent, unless ``IMUPROP_REQUIRE_REALDATA=1`` (set by ``.ci/run``), in which
case a missing folder is a failure.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"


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
