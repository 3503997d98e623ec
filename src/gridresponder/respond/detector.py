"""The engine's online detector: fitted once per case and scenario on simulated days.

The detector (``gridresponder.fusion.online.OnlineDetector``: scaler + PCA + gradient-boosted
trees, no t-SNE in the online path) is trained on a fusion dataset the simulator generates
with the DNP3 layer running: ``normal`` days and days of the scenario being defended, on
training days disjoint from the day being run (the generator draws random days from its own
seed). Fitting takes a few seconds; the result is cached in the process.
"""

from __future__ import annotations

import functools
import logging

import numpy as np
import numpy.typing as npt

from gridresponder.cases import load_case
from gridresponder.env.fusion_data import generate_dataset
from gridresponder.fusion.features import FeatureSpec, validate_table
from gridresponder.fusion.online import OnlineDetector
from gridresponder.fusion.table import feature_row

logger = logging.getLogger(__name__)


class EngineDetector:
    """Score one hour's fused state: probability that the grid is in an unstable state.

    Args:
        detector: the fitted online detector.
        spec: the feature spec (bus and branch columns of the case).
    """

    def __init__(self, detector: OnlineDetector, spec: FeatureSpec) -> None:
        self.detector = detector
        self.spec = spec

    def probability(
        self,
        vm_pu: npt.NDArray[np.float64],
        va_degree: npt.NDArray[np.float64],
        i_ka: npt.NDArray[np.float64],
        rtt_ms: float,
        timed_out: bool,
    ) -> float:
        """Detector probability of instability for one state (a diverged state is 1)."""
        if not np.all(np.isfinite(vm_pu)):
            return 1.0
        row = feature_row(
            self.spec,
            vm_pu=vm_pu,
            va_degree=va_degree,
            i_ka=np.nan_to_num(i_ka),
            rtt_ms=float(rtt_ms),
            rtt_timed_out=bool(timed_out),
            columns=self.detector.columns,
        )
        p, _ = self.detector.score(row)
        return float(p)


@functools.lru_cache(maxsize=8)
def fit_engine_detector(
    case_name: str, scenario: str, *, days: int = 8, seed: int = 0
) -> EngineDetector:
    """Generate ``days`` days of ``normal`` and of ``scenario`` and fit the online detector."""
    case = load_case(case_name)
    scenarios = ["normal"] if scenario == "normal" else ["normal", scenario]
    df = generate_dataset(case, scenarios, days * 24 * len(scenarios), seed=seed)
    spec = validate_table(df)
    det = OnlineDetector.fit(df, seed=seed)
    logger.info("online detector fitted on %d rows (%s)", len(df), ", ".join(scenarios))
    return EngineDetector(det, spec)
