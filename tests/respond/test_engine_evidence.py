"""The engine's hour: its evidence row reaches the detector, its record shows every outstation and
branch, and a resumed engine rebuilds the row's memory from its journal."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.calendar import TEST_DAYS
from gridresponder.cases.scada import ScadaSpec
from gridresponder.cases.scenarios import get_scenario
from gridresponder.fusion.features import CAUSES
from gridresponder.plant import Plant
from gridresponder.respond.engine import EngineConfig, ResponseEngine
from gridresponder.respond.evidence import DetectorVerdict, FeatureLayout
from gridresponder.respond.store import EventStore

CASE = load_case("wscc9")


class RecordingDetector:
    """Says 'cyber' whenever a poll timed out; keeps every row it was shown."""

    def __init__(self) -> None:
        self.rows: list[npt.NDArray[np.float64]] = []
        self.col = FeatureLayout.of(CASE).columns

    def verdict(self, row: npt.NDArray[np.float64]) -> DetectorVerdict:
        self.rows.append(np.array(row))
        timed_out = row[self.col.index("rtt_timed_out")] > 0.5
        probs = (0.1, 0.9, 0.0, 0.0) if timed_out else (0.9, 0.1, 0.0, 0.0)
        return DetectorVerdict(probs[1], CAUSES[int(np.argmax(probs))], probs)


@pytest.fixture
def store(tmp_path: Path) -> Iterator[EventStore]:
    s = EventStore.open(tmp_path / "s.sqlite")
    yield s
    s.close()


def test_row_record_and_resume(store: EventStore) -> None:
    plant = Plant(CASE, get_scenario("wscc9", "dos-battery1"), day=TEST_DAYS[0], seed=0)
    det = RecordingDetector()
    cfg = EngineConfig(case="wscc9", auto_apply=True)
    engine = ResponseEngine(cfg, store, plant.wire(), detector=det)
    for h in range(8):
        plant.begin_hour(h)
        engine.step_hour(h)
        plant.end_hour()
    cols = det.col
    assert len(det.rows) == 8 and all(r.size == len(cols) for r in det.rows)
    since = cols.index("cy_since_timeout_h")
    dos_start = get_scenario("wscc9", "dos-battery1").events[0].start_hour
    assert det.rows[dos_start - 1][since] == 24.0  # no timeout yet today
    assert det.rows[-1][since] == 0.0  # Battery 1's outstation times out every DoS hour
    causes = [e.payload["cause"] for e in store.events(engine.run_id, "assessment")]
    assert causes[dos_start - 1] == "none" and causes[-1] == "cyber"
    meas = store.events(engine.run_id, "measurements")[-1].payload
    scada = ScadaSpec.of(CASE)
    assert {r.device for r in scada.rows} <= set(meas["cyber"]["outstations"])
    branches = meas["branches"]
    assert set(branches) == {f"line-{i}" for i in CASE.net.line.index} | {
        f"trafo-{i}" for i in CASE.net.trafo.index
    }
    monitored = {f"{e}-{i}" for e, i in (r.element for r in scada.of_kind("branch"))}
    assert all(b["in_service"] is True for k, b in branches.items() if k in monitored)
    assert all(b["in_service"] is None for k, b in branches.items() if k not in monitored)
    # a new engine on the same run picks up where the journal ends, with the same memory
    det2 = RecordingDetector()
    again = ResponseEngine(cfg, store, plant.wire(), detector=det2, run_id=engine.run_id)
    assert again.next_hour == 8
    plant.begin_hour(8)
    again.step_hour(8)
    plant.end_hour()
    assert det2.rows[0][since] == 0.0
    for signal, count in (("alert", "cy_ids_any"), ("foreign", "cy_frames_foreign")):
        seen = [r[cols.index(count)] > 0 for r in (*det.rows, det2.rows[0])]
        hits = [h for h, x in enumerate(seen) if x]
        expected = 24.0 if not hits else float(8 - hits[-1])
        assert det2.rows[0][cols.index(f"cy_since_{signal}_h")] == expected, signal
