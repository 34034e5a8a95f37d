"""Shared test set-up: hypothesis profiles and the real AV16.3 figures."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci", derandomize=True, max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile("thorough", max_examples=1000, deadline=None)
settings.register_profile("dev", max_examples=20, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "dev"))

AV163_DATA = Path(__file__).resolve().parent / "data" / "av163"


@pytest.fixture(scope="session")
def av163_data() -> Path:
    """The real AV16.3 figures (calibration.json, gt/) kept in tests/data/av163 (see its README)."""
    return AV163_DATA


@pytest.fixture(scope="session")
def rig():
    import avgeom

    return avgeom.load_rig("av16.3")
