"""The engine's online detector, trained by the orchestration layer on training days only.

The response engine (``gridresponder.respond.engine``) accepts any object with the
:class:`~gridresponder.respond.engine.Detector` protocol; it never trains one (it would need
the plant's truth). :func:`fit_case_detector` trains one per *case*, never per scenario, on a
fusion dataset of the plant (:func:`gridresponder.datasets.generate_dataset`: independent
cyber, physical, cyber-physical and benign processes; the control centre's poll, estimate and
evidence row as features) whose scenario-days are all drawn from
``gridresponder.cases.calendar.TRAIN_DAYS``, so the validation and test days the engine is
scored on are never seen. The model is ``gridresponder.fusion.online.OnlineDetector``
(scaler → PCA over the physical columns → gradient-boosted trees for abnormal and for the
four-way cause; no t-SNE in the online path). Its rows are the engine's own
(:class:`~gridresponder.respond.evidence.EvidenceBuilder`): the dataset builds them with the
same code from what the control centre received.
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
from gridresponder.datasets import DatasetConfig, generate_dataset
from gridresponder.errors import InputError
from gridresponder.fusion.features import CAUSES
from gridresponder.fusion.online import OnlineDetector
from gridresponder.respond.evidence import DetectorVerdict, FeatureLayout

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True, eq=False)
class EngineDetector:
    """A fitted per-case detector with the engine's ``Detector`` protocol.

    Attributes:
        detector: the fitted online detector (abnormal and four-way cause).
        layout: the engine's evidence row layout of the case.
        case_name: the case it was trained for.
        training_days_of_year: the distinct days of the year (0..363) its rows were drawn on.
        n_rows: training rows (hours).
        fit_s: wall time of dataset generation plus fitting, seconds.
    """

    detector: OnlineDetector
    layout: FeatureLayout
    case_name: str
    training_days_of_year: tuple[int, ...]
    n_rows: int
    fit_s: float
    _take: npt.NDArray[np.int64]

    def verdict(self, row: npt.NDArray[np.float64]) -> DetectorVerdict:
        """The verdict on one evidence row (``FeatureLayout`` order, ``(n_columns,)``).

        Raises:
            InputError: a row of the wrong length.
        """
        x = np.asarray(row, dtype=np.float64).reshape(-1)
        if x.size != len(self.layout.columns):
            msg = f"evidence row needs {len(self.layout.columns)} values, got {x.size}"
            raise InputError(msg)
        p, causes = self.detector.score_cause(x[self._take])
        return DetectorVerdict(float(p), CAUSES[int(np.argmax(causes))], tuple(causes))


@functools.lru_cache(maxsize=8)
def fit_case_detector(
    case_name: str, *, seed: int = 0, days: int = 60, workers: int = 2
) -> EngineDetector:
    """Train the engine's detector for a case on training days only (cached per arguments).

    Args:
        case_name: a case name or a spec file path (``load_case``).
        seed: the one seed of the dataset and of the fit.
        days: scenario-days of the training dataset (24 rows each; about 3 s each, most of
            it the state estimator).
        workers: processes generating the dataset (the detector is the same for any).

    Returns:
        The fitted detector.

    Raises:
        InputError: an unknown case, or ``days < 1``.
    """
    if isinstance(days, bool) or days < 1:
        raise InputError(f"days must be >= 1, got {days!r}")
    t0 = time.perf_counter()
    case = load_case(case_name)
    cfg = DatasetConfig(days=TRAIN_DAYS)
    df = generate_dataset(case, days, seed=seed, config=cfg, workers=workers)
    detector = OnlineDetector.fit(df, seed=seed)
    layout = FeatureLayout.of(case)
    index = {c: k for k, c in enumerate(layout.columns)}
    missing = [c for c in detector.columns if c not in index]
    if missing:  # the dataset's columns are the layout's: this is a programming error
        raise InputError(f"detector column {missing[0]!r} is not in the evidence layout")
    take = np.array([index[c] for c in detector.columns], dtype=np.int64)
    fit_s = time.perf_counter() - t0
    doy = tuple(sorted({int(d) for d in df["day_of_year"]}))
    logger.info(
        "%s detector: fitted in %.1f s on %d rows (%d abnormal), %d training days",
        case_name,
        fit_s,
        len(df),
        int(df["label"].sum()),
        len(doy),
    )
    return EngineDetector(detector, layout, case_name, doy, len(df), fit_s, take)


__all__ = ["EngineDetector", "fit_case_detector"]
