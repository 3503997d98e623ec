"""Shared fixtures for the fusion tests: small synthetic tables with a known structure."""

from __future__ import annotations

import pandas as pd
import pytest

from gridresponder.fusion.features import FeatureSpec
from gridresponder.fusion.synthetic import make_synthetic_table, make_synthetic_v2_table


@pytest.fixture(scope="session")
def spec24() -> FeatureSpec:
    return FeatureSpec.from_counts(24, 38)


@pytest.fixture(scope="session")
def table(spec24: FeatureSpec) -> pd.DataFrame:
    """288 rows, 12 scenario-days, strong physical sag: well separable."""
    return make_synthetic_table(spec=spec24, n_days=4, physical_shift_pu=0.08, seed=3)


@pytest.fixture(scope="session")
def rtt_only_table(spec24: FeatureSpec) -> pd.DataFrame:
    """No physical signal at all: only the RTT tells unstable from stable."""
    return make_synthetic_table(spec=spec24, n_days=4, physical_shift_pu=0.0, seed=4)


@pytest.fixture(scope="session")
def v2_table() -> pd.DataFrame:
    """A schema-v2 table: 40 scenario-days of independent cyber/physical events (960 rows)."""
    return make_synthetic_v2_table(n_days=40, seed=11)
