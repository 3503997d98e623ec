"""The engine's online detector, trained by the orchestration layer on training days only.

The response engine (``gridresponder.respond.engine``) accepts any object with the
:class:`~gridresponder.respond.engine.Detector` protocol; it never trains one (it would need
the plant's truth and the scenario). :func:`fit_case_detector` trains one per *case*, not per
scenario: a fusion dataset (``gridresponder.env.fusion_data.generate_dataset``, the DNP3 layer
running) of ``normal`` plus every predefined scenario of the case
(``gridresponder.cases.scenarios.scenario_names``), ``days_per_scenario`` scenario-days each,
every one drawn from ``gridresponder.cases.calendar.TRAIN_DAYS``, so the validation and test
days the engine is scored on are never seen. The model is
``gridresponder.fusion.online.OnlineDetector`` (log1p RTT → scaler → PCA → gradient-boosted
trees, no t-SNE in the online path).

The RTT feature is the one the engine computes (``respond.reading``: the largest RTT over the
controllable devices' outstations, a timed-out poll counting as the timeout), so the dataset
monitors exactly those outstations rather than only the attacked ones.
"""

from __future__ import annotations

import functools
import logging
import time
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gridresponder.cases import load_case
from gridresponder.cases.calendar import TRAIN_DAYS
from gridresponder.cases.scenarios import get_scenario, scenario_names
from gridresponder.env.fusion_data import DatasetConfig, cyber_plan, generate_dataset
from gridresponder.errors import InputError
from gridresponder.fusion.features import FeatureSpec, validate_table
from gridresponder.fusion.online import OnlineDetector
from gridresponder.fusion.table import feature_row

logger = logging.getLogger(__name__)

#: Hours per scenario-day in a fusion dataset.
_HOURS = 24


@dataclass(frozen=True, slots=True, eq=False)
class EngineDetector:
    """A fitted per-case detector with the engine's ``Detector`` protocol.

    Attributes:
        detector: the fitted online detector.
        spec: the feature spec (bus and branch columns of the case).
        case_name: the case it was trained for.
        scenarios: the scenarios of its training set (``normal`` first).
        training_days_of_year: the distinct days of the year (0..363) its rows were drawn on.
        n_rows: training rows (hours).
        fit_s: wall time of dataset generation plus fitting, seconds.
    """

    detector: OnlineDetector
    spec: FeatureSpec
    case_name: str
    scenarios: tuple[str, ...]
    training_days_of_year: tuple[int, ...]
    n_rows: int
    fit_s: float

    def probability(
        self,
        vm_pu: npt.NDArray[np.float64],
        va_degree: npt.NDArray[np.float64],
        i_ka: npt.NDArray[np.float64],
        rtt_ms: float,
        timed_out: bool,
    ) -> float:
        """Probability that the hour is abnormal (unstable), from the fused row.

        Args:
            vm_pu: (n_bus,) estimated voltage magnitudes, per unit.
            va_degree: (n_bus,) estimated voltage angles, degrees.
            i_ka: (n_branch,) branch currents of the engine's model, kA (lines, then
                transformers); NaN entries count as 0 kA.
            rtt_ms: the master's largest RTT over the controllable devices, ms.
            timed_out: a controllable device's poll timed out.

        Returns:
            The probability in [0, 1]; 1.0 for a diverged state (non-finite voltages).

        Raises:
            InputError: an array does not match the case's buses or branches.
        """
        vm = np.asarray(vm_pu, dtype=np.float64)
        va = np.asarray(va_degree, dtype=np.float64)
        if not (np.all(np.isfinite(vm)) and np.all(np.isfinite(va))):
            return 1.0
        row = feature_row(
            self.spec,
            vm_pu=vm,
            va_degree=va,
            i_ka=np.nan_to_num(np.asarray(i_ka, dtype=np.float64)),
            rtt_ms=float(rtt_ms),
            rtt_timed_out=bool(timed_out),
            columns=self.detector.columns,
        )
        p, _ = self.detector.score(row)
        return float(p)


@functools.lru_cache(maxsize=8)
def fit_case_detector(
    case_name: str, *, seed: int = 0, days_per_scenario: int = 6
) -> EngineDetector:
    """Train the engine's detector for a case on training days only (cached per arguments).

    Args:
        case_name: a case name (``load_case``).
        seed: the one seed of the dataset and of the fit.
        days_per_scenario: scenario-days per scenario (24 rows each).

    Returns:
        The fitted detector.

    Raises:
        InputError: an unknown case, or ``days_per_scenario < 1``.
    """
    if isinstance(days_per_scenario, bool) or days_per_scenario < 1:
        msg = f"days_per_scenario must be >= 1, got {days_per_scenario!r}"
        raise InputError(msg)
    t0 = time.perf_counter()
    case = load_case(case_name)
    names = scenario_names(case_name)
    scenarios = [get_scenario(case_name, n) for n in names]
    devices = case.devices.names
    plan = cyber_plan(case, scenarios, DatasetConfig())
    monitored = tuple(sorted({plan.outstation_of(d) for d in devices}))
    config = DatasetConfig(days=TRAIN_DAYS, monitored=monitored)
    df = generate_dataset(
        case, scenarios, days_per_scenario * _HOURS * len(scenarios), seed=seed, config=config
    )
    spec = validate_table(df)
    detector = OnlineDetector.fit(df, seed=seed)
    fit_s = time.perf_counter() - t0
    days = tuple(sorted({int(d) for d in df["day_of_year"]}))
    logger.info(
        "%s detector: fitted in %.1f s on %d rows (%d unstable) of %s, %d training days",
        case_name,
        fit_s,
        len(df),
        int(df["label"].sum()),
        ", ".join(names),
        len(days),
    )
    return EngineDetector(
        detector=detector,
        spec=spec,
        case_name=case_name,
        scenarios=tuple(names),
        training_days_of_year=days,
        n_rows=len(df),
        fit_s=fit_s,
    )


__all__ = ["EngineDetector", "fit_case_detector"]
