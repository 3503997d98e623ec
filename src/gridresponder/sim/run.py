"""Run the engine against the plant for a day, then score the day from the plant's log.

This is the orchestration layer of ARCHITECTURE.md: it alone holds both sides of the wall.
:func:`run_day` builds the plant (true grid, scenario, attacker, outstations), hands the
engine nothing but the master's side of the wire (simulated, or live DNP3 over TCP on
loopback), and runs the hours in order: the plant moves to the hour, the engine polls,
decides and commands, the hour's physics completes. A second plant with the same day and
scenario and no control gives the "without engine" figures. The summary is computed from the
plant's log, never from what the engine believes (:mod:`gridresponder.sim.score`).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case, load_case
from gridresponder.cases.calendar import HOURS, TEST_DAYS, split_of
from gridresponder.cases.scenarios import Scenario, get_scenario, resolve
from gridresponder.plant import Plant
from gridresponder.respond.engine import (
    EngineConfig,
    EngineStoppedError,
    HourRecord,
    ResponseEngine,
)
from gridresponder.respond.reading import MasterWire
from gridresponder.respond.store import EventStore
from gridresponder.sim.report import write_report
from gridresponder.sim.score import (
    DaySummary,
    detection_delays,
    estimator_figures,
    false_and_band_alerts,
    loss_ratio,
    policy_counts,
    violations,
)

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class RunConfig:
    """One day of the engine against the plant.

    Attributes:
        case: case name.
        scenario: predefined scenario name or a scenario TOML file.
        day: day of the year.
        seed: the plant's seed (load variation, measurement noise, network).
        live: serve the plant's outstations over TCP on 127.0.0.1 (else the simulated network).
        auto_apply: approve every recommendation at once.
        decision_timeout_s: how long the engine waits each hour for operator decisions.
        use_rid: restrict the planner to RID's acting devices.
        use_detector: hand the engine the case's online detector, fitted here on training days
            only (:func:`gridresponder.sim.detector.fit_case_detector`; cached per case).
        base_port: first outstation port in live mode (0: free ports).
    """

    case: str = "wscc9"
    scenario: str = "dos-battery1"
    day: int = TEST_DAYS[0]
    seed: int = 0
    live: bool = False
    auto_apply: bool = False
    decision_timeout_s: float = 0.0
    use_rid: bool = False
    use_detector: bool = False
    base_port: int = 0


@dataclass(frozen=True, slots=True)
class DayResult:
    """A scored day: the summary, the true voltages with and without the engine, the timeline."""

    summary: DaySummary
    vm_with: npt.NDArray[np.float64]
    vm_without: npt.NDArray[np.float64]
    hours: tuple[HourRecord, ...]


def no_control_day(case: Case, scenario: Scenario, day: int, seed: int) -> Plant:
    """The plant's day with nobody commanding anything (its log holds the truth)."""
    plant = Plant(case, scenario, day=day, seed=seed)
    for h in range(HOURS):
        plant.begin_hour(h)
        plant.end_hour()
    return plant


def _vm_table(case: Case, plant: Plant) -> npt.NDArray[np.float64]:
    vm = np.full((HOURS, case.n_bus), np.nan)
    for t in plant.log.hours:
        vm[t.hour] = t.vm_pu
    return vm


def run_day(
    cfg: RunConfig,
    store: EventStore,
    *,
    report_dir: Path | None = None,
    on_hour: Callable[[HourRecord], None] | None = None,
    stop: threading.Event | None = None,
) -> DayResult:
    """Run and score one day (see the module docstring).

    A day that does not finish leaves its run ``aborted`` (``stop`` was set) or ``failed`` in
    the store; the simulated plant does not survive the process, so a new run starts afresh
    (resuming a run exactly once, across crashes, is the operator-loop issue's).

    Raises:
        InputError: unknown case or scenario, a bad scenario file, a day outside 0–363.
        EngineStoppedError: ``stop`` was set before the day was over.
    """
    case = load_case(cfg.case)
    scenario = get_scenario(case.name, cfg.scenario)
    resolve(scenario, case)  # validate against the case before any long work
    if split_of(cfg.day) == "train":
        logger.warning("day %d is a training day: its figures say little about new days", cfg.day)
    detector = None
    if cfg.use_detector:
        from gridresponder.sim.detector import fit_case_detector

        detector = fit_case_detector(case.name, seed=cfg.seed)
    plant = Plant(case, scenario, day=cfg.day, seed=cfg.seed)
    live = None
    wire: MasterWire
    if cfg.live:
        from gridresponder.plant.live import LivePlant

        live = LivePlant(plant, base_port=cfg.base_port)
        wire = live.master_wire()
    else:
        wire = plant.wire()
    engine = ResponseEngine(
        EngineConfig(
            case=case.name,
            label=scenario.name,
            auto_apply=cfg.auto_apply,
            decision_timeout_s=cfg.decision_timeout_s,
            use_rid=cfg.use_rid,
        ),
        store,
        wire,
        detector=detector,
        stop=stop,
    )
    try:
        for h in range(HOURS):
            plant.begin_hour(h)
            rec = engine.step_hour(h)
            plant.end_hour()
            if on_hour is not None:
                on_hour(rec)
    except EngineStoppedError:
        store.update_run(engine.run_id, status="aborted")
        raise
    except BaseException:
        store.update_run(engine.run_id, status="failed")
        raise
    finally:
        if live is not None:
            live.close()
    twin = no_control_day(case, scenario, cfg.day, cfg.seed)
    vm_with, vm_without = _vm_table(case, plant), _vm_table(case, twin)
    alerts = store.events(engine.run_id, "alert")
    delays = detection_delays(case, scenario, plant.log, alerts)
    false, band = false_and_band_alerts(plant.log, alerts)
    recs = store.recommendations(engine.run_id)
    cmds = store.commands()
    ids = {r.id for r in recs}
    mine = [c for c in cmds if c.rec_id in ids]
    summary = DaySummary(
        run_id=engine.run_id,
        case=case.name,
        scenario=scenario.name,
        day=cfg.day,
        violations_with_engine=violations(case, vm_with),
        violations_without_engine=violations(case, vm_without),
        loss_ratio_with_engine=loss_ratio(plant.log),
        loss_ratio_without_engine=loss_ratio(twin.log),
        commands_sent=len(mine),
        commands_delivered=sum(int(c.delivered) for c in mine),
        commands_to_unreachable=len(plant.log.unreached("master")),
        detection_delay_hours=delays[0] if delays else None,
        detection_delays_hours=delays,
        alerts=len(alerts),
        false_alerts=false,
        band_alerts=band,
        recommendations=len(recs),
        held_back=sum(int(r.held_back) for r in recs),
        rejected=sum(int(r.status == "rejected") for r in recs),
        policy_used=policy_counts(engine.hours),
        estimator=estimator_figures(engine.hours),
        decision_ms_median=float(np.median([r.decision_ms for r in engine.hours])),
    )
    store.append_event(
        engine.run_id, HOURS - 1, "report", {"msg": "day summary", **summary.to_dict()}
    )
    if report_dir is not None:
        timeline = [r.entry() for r in engine.hours]
        write_report(
            report_dir,
            summary.to_dict(),
            case.bus_numbers,
            vm_with,
            vm_without,
            case.spec.band,
            timeline,
        )
    return DayResult(summary, vm_with, vm_without, tuple(engine.hours))
