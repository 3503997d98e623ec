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

The ``paper`` scores are transductive (in-sample, see :mod:`gridresponder.fusion.paper`);
the ``detectors`` scores are out-of-fold over scenario-day groups.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from gridresponder.errors import InputError
from gridresponder.fusion.detectors import (
    DETECTORS,
    DetectorConfig,
    DetectorScores,
    evaluate_detector,
)
from gridresponder.fusion.features import MODES, validate_table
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
        n_unstable: rows labelled unstable.
        seed: the seed everything was derived from.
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

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (see the module docstring for its shape)."""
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
) -> FusionReport:
    """Run paper mode and the engine-mode detectors, physical vs cyber-physical.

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
        run_detectors: run the grouped-CV detectors.
    """
    spec = validate_table(df)
    paper: dict[str, PaperResult] = {}
    detectors: dict[str, dict[str, DetectorScores]] = {}
    by_uc: dict[str, dict[str, PaperResult]] = {}
    det_uc: dict[str, dict[str, dict[str, DetectorScores]]] = {}
    for mode in MODES:
        if run_paper:
            paper[mode] = run_paper_mode(
                df, spec, mode, seed=_sub_seed(seed, 0), config=paper_config
            )
        if run_detectors:
            for det in DETECTORS:
                detectors.setdefault(det, {})[mode] = evaluate_detector(
                    df, spec, det, mode, seed=_sub_seed(seed, 1), config=detector_config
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
    )
