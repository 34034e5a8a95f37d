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

SHARED_AV163 = Path(__file__).resolve().parents[2] / "shared" / "data" / "av163"


@pytest.fixture(scope="session")
def av163_data() -> Path:
    """The real AV16.3 figures (calibration.json, gt/) beside the checkout, or skip."""
    if not (SHARED_AV163 / "calibration.json").is_file():
        pytest.skip("the AV16.3 figures (../shared/data/av163 beside the checkout) are not present")
    return SHARED_AV163


@pytest.fixture(scope="session")
def rig():
    import avgeom

    return avgeom.load_rig("av16.3")
