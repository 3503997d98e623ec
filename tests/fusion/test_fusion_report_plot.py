from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
from fusion_helpers import FAST_TSNE

from gridresponder.errors import InputError
from gridresponder.fusion.detectors import DetectorConfig
from gridresponder.fusion.plot import plot_paper_figure
from gridresponder.fusion.report import FusionReport, analyze, default_use_cases

FAST = DetectorConfig(n_splits=3, hgb_max_iter=40, if_n_estimators=40)


@pytest.fixture(scope="module")
def report(table: pd.DataFrame) -> FusionReport:
    return analyze(
        table,
        seed=5,
        paper_config=FAST_TSNE,
        detector_config=FAST,
        use_cases=default_use_cases(table["scenario"]),
    )


def test_report_shape(report: FusionReport) -> None:
    d = report.to_dict()
    json.dumps(d)  # plain JSON
    assert set(d["paper"]) == {"physical", "cyber_physical"}
    for mode in ("physical", "cyber_physical"):
        assert set(d["paper"][mode]) == {"precision", "recall", "f1", "transductive"}
        assert d["paper"][mode]["transductive"] is True
    assert set(d["detectors"]) == {"hgb", "isolation_forest"}
    for det in d["detectors"].values():
        assert set(det) == {"physical", "cyber_physical"}
        for scores in det.values():
            assert set(scores) == {"precision", "recall", "f1", "pr_auc"}
            assert all(0.0 <= v <= 1.0 for v in scores.values())
    assert set(d["paper_by_use_case"]) == {"UC1", "UC2"}
    assert d["meta"]["n_rows"] == 288 and d["meta"]["n_groups"] == 12
    assert d["meta"]["paper_transductive"] is True


def test_report_is_reproducible(table: pd.DataFrame, report: FusionReport) -> None:
    again = analyze(
        table,
        seed=5,
        paper_config=FAST_TSNE,
        detector_config=FAST,
        use_cases=default_use_cases(table["scenario"]),
    )
    assert again.to_dict() == report.to_dict()


def test_default_use_cases() -> None:
    assert default_use_cases(["normal", "uc2", "uc1", "dos-battery1", "uc1"]) == {
        "UC1": ("uc1", "normal"),
        "UC2": ("uc2", "normal"),
    }
    assert default_use_cases(["a", "b"]) == {}


def test_analyze_rejects_bad_input(table: pd.DataFrame) -> None:
    with pytest.raises(InputError):
        analyze(table.drop(columns=["label"]), seed=0)
    with pytest.raises(InputError):
        analyze(table, seed=0, use_cases={"X": ("nope",)}, run_detectors=False, run_paper=False)


def test_four_panel_png(report: FusionReport, tmp_path: Path) -> None:
    out = plot_paper_figure(report.paper_by_use_case, tmp_path / "fig" / "fusion.png")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    with pytest.raises(InputError):
        plot_paper_figure(report.paper_by_use_case, tmp_path / "fig.jpg")
    with pytest.raises(InputError):
        plot_paper_figure({}, tmp_path / "x.png")


def test_bench_tsne_small() -> None:
    from gridresponder.fusion.bench import bench_tsne

    out = bench_tsne(150, config=FAST_TSNE)
    assert out["n_rows"] == 150 and out["n_features"] == 87
    assert out["tsne_s"] > 0 and out["online_us_per_row"] > 0  # reported, never asserted
