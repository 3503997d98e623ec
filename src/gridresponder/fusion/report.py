"""One call that runs the whole fusion comparison: :func:`analyze` → :class:`FusionReport`.

``FusionReport.to_dict()`` is shaped::

    {"paper": {"physical": {"precision", "recall", "f1", "transductive"},
               "cyber_physical": {...}},
     "detectors": {"hgb": {"physical": {"precision", "recall", "f1", "pr_auc"},
                           "cyber_physical": {...}},
                   "isolation_forest": {...}},
     "paper_by_use_case": {"UC1": {"physical": {...}, "cyber_physical": {...}}, ...},
     "detectors_by_use_case": {"UC1": {"hgb": {"physical": {...}, ...}, ...}, ...},
     "meta": {"n_rows", "n_groups", "n_unstable", "seed", "paper_transductive", ...}}

and, on a v2 table (with ``cause``), also::

     "cause": {"physical": {"none": {"precision", "recall", "f1"}, "cyber": {...},
                            "physical": {...}, "cyber_physical": {...}, "macro_f1"},
               "cyber_physical": {...}},
     "detection": {"false_alarms_per_day", "delay_hours_median", "delay_hours_max",
                   "events", "missed", "false_alarms", "event_free_days",
                   "precision", "recall", "f1"},
     "detection_physical": {...},
     "importance": {"top": [{"feature", "mean", "std"}, ...], "cyber_total",
                    "physical_total", ...}

The ``paper`` scores are transductive (in-sample, see :mod:`gridresponder.fusion.paper`);
everything else is out-of-fold over scenario-day groups. ``detection`` is the ``hgb``
detector's out-of-fold flags on the cyber-physical features, ``detection_physical`` on the
physical ones (:mod:`gridresponder.fusion.detection` defines false alarms and delays);
``importance`` is the fused four-way cause model's permutation importance on held-out folds
(:mod:`gridresponder.fusion.importance`).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from gridresponder.errors import InputError
from gridresponder.fusion.cause import CauseScores, cause_cv
from gridresponder.fusion.detection import DetectionScores, detection_scores
from gridresponder.fusion.detectors import (
    DETECTORS,
    DetectorConfig,
    DetectorScores,
    detector_oof,
    evaluate_detector,
    scores_of,
)
from gridresponder.fusion.features import CAUSES, MODES, validate_table
from gridresponder.fusion.importance import ImportanceResult, permutation_importances
from gridresponder.fusion.paper import PaperConfig, PaperResult, run_paper_mode

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True, eq=False)
class FusionReport:
    """Results of :func:`analyze`.

    Attributes:
        paper: mode → paper-mode result on the whole table (transductive scores).
        detectors: detector → mode → out-of-fold scores.
        paper_by_use_case: use case → mode → paper-mode result on that use case's rows
            (the panels of the paper's figure); empty when no use cases were asked for.
        detectors_by_use_case: use case → detector → mode → out-of-fold scores on that
            use case's rows (grouped CV within them); empty without use cases.
        n_rows: rows analysed.
        n_groups: scenario-day groups.
        n_unstable: rows labelled unstable (abnormal).
        seed: the seed everything was derived from.
        cause: v2 only: mode → out-of-fold four-way cause scores.
        detection: v2 only: the hgb detector's event-level scores, cyber-physical features.
        detection_physical: v2 only: the same with the physical features.
        importance: v2 only: permutation importance of the fused cause model.
        causes: v2 only: (n_rows,) the table's cause column (for the cause figure).
    """

    paper: Mapping[str, PaperResult]
    detectors: Mapping[str, Mapping[str, DetectorScores]]
    paper_by_use_case: Mapping[str, Mapping[str, PaperResult]] = field(default_factory=dict)
    detectors_by_use_case: Mapping[str, Mapping[str, Mapping[str, DetectorScores]]] = field(
        default_factory=dict
    )
    n_rows: int = 0
    n_groups: int = 0
    n_unstable: int = 0
    seed: int = 0
    cause: Mapping[str, CauseScores] = field(default_factory=dict)
    detection: DetectionScores | None = None
    detection_physical: DetectionScores | None = None
    importance: ImportanceResult | None = None
    causes: npt.NDArray[np.int64] | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (see the module docstring for its shape)."""
        out = self._base_dict()
        if self.cause:
            out["cause"] = {m: c.to_dict() for m, c in self.cause.items()}
        if self.detection is not None:
            out["detection"] = self.detection.to_dict()
        if self.detection_physical is not None:
            out["detection_physical"] = self.detection_physical.to_dict()
        if self.importance is not None:
            out["importance"] = self.importance.to_dict()
        if self.causes is not None:
            counts = np.bincount(self.causes, minlength=len(CAUSES))
            out["meta"]["cause_counts"] = {n: int(k) for n, k in zip(CAUSES, counts, strict=True)}
        out["meta"]["schema"] = "v2" if self.causes is not None else "v1"
        return out

    def _base_dict(self) -> dict[str, Any]:
        return {
            "paper": {m: r.to_dict() for m, r in self.paper.items()},
            "detectors": {
                d: {m: s.to_dict() for m, s in by_mode.items()}
                for d, by_mode in self.detectors.items()
            },
            "paper_by_use_case": {
                uc: {m: r.to_dict() for m, r in by_mode.items()}
                for uc, by_mode in self.paper_by_use_case.items()
            },
            "detectors_by_use_case": {
                uc: {d: {m: s.to_dict() for m, s in bm.items()} for d, bm in by_det.items()}
                for uc, by_det in self.detectors_by_use_case.items()
            },
            "meta": {
                "n_rows": self.n_rows,
                "n_groups": self.n_groups,
                "n_unstable": self.n_unstable,
                "seed": self.seed,
                "paper_transductive": True,
                "detector_evaluation": "out-of-fold, StratifiedGroupKFold over group",
            },
        }


def default_use_cases(scenarios: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """``{"UC1": ("uc1", "normal"), ...}`` for every ``uc*`` scenario present.

    ``normal`` rows join every use case when the table has them (stable reference states).
    """
    names = sorted({str(s) for s in scenarios})
    base = ("normal",) if "normal" in names else ()
    return {s.upper(): (s, *base) for s in names if s.lower().startswith("uc")}


def _sub_seed(seed: int, *keys: int) -> int:
    return int(np.random.default_rng([seed, *keys]).integers(0, 2**31 - 1))


def analyze(
    df: pd.DataFrame,
    *,
    seed: int,
    paper_config: PaperConfig | None = None,
    detector_config: DetectorConfig | None = None,
    use_cases: Mapping[str, Sequence[str]] | None = None,
    run_paper: bool = True,
    run_detectors: bool = True,
    run_cause: bool = True,
    importance_repeats: int = 3,
) -> FusionReport:
    """Run paper mode, the detectors and (v2) the cause analysis, physical vs cyber-physical.

    Args:
        df: a feature table (validated here; :class:`InputError` if malformed).
        seed: the one seed; every stage gets an ``int`` derived from it. Both feature sets
            share the derived seeds, and every detector shares the same grouped folds, so
            physical vs cyber-physical and hgb vs isolation forest compare on equal terms.
        paper_config: paper-mode settings.
        detector_config: detector settings.
        use_cases: panel name → scenario names whose rows form that panel (paper mode, and
            the detectors when ``run_detectors``); None = no per-use-case runs (see
            :func:`default_use_cases`).
        run_paper: run paper mode on the whole table.
        run_detectors: run the grouped-CV detectors (and, v2, the ``detection`` blocks).
        run_cause: on a v2 table, the grouped-CV four-way cause classifier per feature set.
        importance_repeats: shuffles per column and fold of the fused cause model's
            permutation importance (v2 with ``run_cause``); 0 skips it.
    """
    spec = validate_table(df)
    v2 = "cause" in df.columns
    if importance_repeats < 0:
        raise InputError(f"importance_repeats must be >= 0, got {importance_repeats}")
    paper: dict[str, PaperResult] = {}
    detectors: dict[str, dict[str, DetectorScores]] = {}
    by_uc: dict[str, dict[str, PaperResult]] = {}
    det_uc: dict[str, dict[str, dict[str, DetectorScores]]] = {}
    detection: dict[str, DetectionScores] = {}
    labels = df["label"].to_numpy(np.int64)
    for mode in MODES:
        if run_paper:
            paper[mode] = run_paper_mode(
                df, spec, mode, seed=_sub_seed(seed, 0), config=paper_config
            )
        if run_detectors:
            for det in DETECTORS:
                oof = detector_oof(
                    df, spec, det, mode, seed=_sub_seed(seed, 1), config=detector_config
                )
                detectors.setdefault(det, {})[mode] = scores_of(labels, oof)
                if det == "hgb" and v2:
                    detection[mode] = detection_scores(df, oof.flagged)
    cause: dict[str, CauseScores] = {}
    importance = None
    if v2 and run_cause:
        for mode in MODES:
            cv = cause_cv(df, spec, mode, seed=_sub_seed(seed, 4), config=detector_config)
            cause[mode] = cv.scores
            if mode == "cyber_physical" and importance_repeats > 0:
                importance = permutation_importances(
                    df,
                    spec,
                    cv,
                    seed=_sub_seed(seed, 5),
                    n_repeats=importance_repeats,
                    n_threads=(detector_config or DetectorConfig()).n_threads,
                )
    for u_idx, (uc, scen) in enumerate((use_cases or {}).items()):
        rows = df[df["scenario"].isin(list(scen))].reset_index(drop=True)
        if rows.empty:
            msg = f"use case {uc!r} matches no rows (scenarios {', '.join(scen)})"
            raise InputError(msg)
        by_uc[uc] = {
            mode: run_paper_mode(
                rows, spec, mode, seed=_sub_seed(seed, 2, u_idx), config=paper_config
            )
            for mode in MODES
        }
        if run_detectors:
            det_uc[uc] = {
                det: {
                    mode: evaluate_detector(
                        rows,
                        spec,
                        det,
                        mode,
                        seed=_sub_seed(seed, 3, u_idx),
                        config=detector_config,
                    )
                    for mode in MODES
                }
                for det in DETECTORS
            }
    return FusionReport(
        paper=paper,
        detectors=detectors,
        paper_by_use_case=by_uc,
        detectors_by_use_case=det_uc,
        n_rows=len(df),
        n_groups=int(df["group"].nunique()),
        n_unstable=int(df["label"].sum()),
        seed=seed,
        cause=cause,
        detection=detection.get("cyber_physical"),
        detection_physical=detection.get("physical"),
        importance=importance,
        causes=df["cause"].to_numpy(np.int64) if v2 else None,
    )
