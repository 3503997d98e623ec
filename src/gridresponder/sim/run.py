"""Run the engine against the plant for a day, then score the day from the plant's log.

This is the orchestration layer of ARCHITECTURE.md: it alone holds both sides of the wall.
:func:`run_day` builds the plant (true grid, scenario, attacker, outstations), hands the
engine nothing but the master's side of the wire (simulated, or live DNP3 over TCP on
loopback), and runs the hours in order: the plant moves to the hour, the engine polls,
decides and commands, the hour's physics completes. A second plant with the same day and
scenario and no control gives the "without engine" figures. The summary is computed from the
plant's log, never from what the engine believes (:mod:`gridresponder.sim.score`).

Crashes: a run is stored with its identity (:func:`run_identity`: case, scenario content
hash, day, seed, settings hash). A process killed mid-run leaves its run ``running``; the
next :func:`run_day` with the same identity resumes it: the plant is rebuilt from its field
journal (:mod:`gridresponder.sim.field`) and the engine continues where its own journal ends,
sending each command exactly once. An unfinished run with another identity is an error naming
the differences, unless ``new_run`` (then it is marked ``aborted`` and a new run starts).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import threading
from collections.abc import Callable, Collection
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case, load_case
from gridresponder.cases.calendar import HOURS, TEST_DAYS, split_of
from gridresponder.cases.registry import is_spec_file
from gridresponder.cases.scenarios import Scenario, get_scenario, resolve
from gridresponder.env.transition import day_return
from gridresponder.errors import InputError
from gridresponder.plant import Plant
from gridresponder.respond.engine import (
    EngineConfig,
    EngineStoppedError,
    HourRecord,
    ResponseEngine,
)
from gridresponder.respond.events import RunIdentity
from gridresponder.respond.payloads import finite
from gridresponder.respond.policy_step import engine_policy_path
from gridresponder.respond.reading import MasterWire
from gridresponder.respond.store import EventStore
from gridresponder.sim.field import (
    FieldJournal,
    HourDriver,
    JournaledHours,
    JournaledWire,
    journal_path,
    replay,
)
from gridresponder.sim.report import write_report
from gridresponder.sim.score import (
    DaySummary,
    detection_delays,
    detector_causes,
    estimator_figures,
    false_and_band_alerts,
    loss_ratio,
    policy_counts,
    violations,
)
from gridresponder.threads import limit_threads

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
        policy: the engine's policy: ``pretrained`` (the trained policy, refined by the
            greedy planner, best kept), ``agent`` (the trained policy against holding, no
            search), ``greedy`` (the planner alone) or ``auto`` (``pretrained`` where a policy
            is at hand, else ``greedy``). The policy file's SHA-256 is part of the run's
            identity.
        model: a trained model (``.zip`` or run folder) instead of the case's shipped policy
            ("": the shipped one).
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
    policy: str = "auto"
    model: str = ""


@dataclass(frozen=True, slots=True)
class DayResult:
    """A scored day.

    Attributes:
        summary: the day's figures.
        vm_with: (24, n_bus) true voltages with the engine, p.u.
        vm_without: (24, n_bus) true voltages without it, p.u.
        hours: the engine's hour records.
        frames: every command frame the master sent, as the plant saw it:
            ``(hour, device, value, reached)``.
    """

    summary: DaySummary
    vm_with: npt.NDArray[np.float64]
    vm_without: npt.NDArray[np.float64]
    hours: tuple[HourRecord, ...]
    frames: tuple[tuple[int, str, float, bool], ...] = ()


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


def run_identity(cfg: RunConfig, scenario: Scenario) -> RunIdentity:
    """What makes the run of ``cfg`` the run it is (``base_port`` aside: ports may change)."""
    settings = {k: v for k, v in asdict(cfg).items() if k not in ("case", "scenario", "day")}
    settings.pop("seed")
    settings.pop("base_port")
    settings.pop("model")  # the file's SHA-256 below says which policy, wherever it lies
    if is_spec_file(cfg.case):  # what the file says, not only where it lies
        settings["case_sha256"] = hashlib.sha256(Path(cfg.case).read_bytes()).hexdigest()
    # a bad policy or model fails here, before any run
    path = engine_policy_path(cfg.case, cfg.policy, cfg.model)
    settings["policy_sha256"] = (
        None if path is None else hashlib.sha256(path.read_bytes()).hexdigest()
    )
    blob = json.dumps(settings, sort_keys=True)
    return RunIdentity(
        case=cfg.case,
        scenario=scenario.name,
        scenario_sha256=hashlib.sha256(repr(scenario).encode()).hexdigest(),
        day=cfg.day,
        seed=cfg.seed,
        config_sha256=hashlib.sha256(blob.encode()).hexdigest(),
        settings=blob,
    )


def _run_to_resume(
    store: EventStore, identity: RunIdentity, *, new_run: bool, later: Collection[RunIdentity]
) -> int | None:
    """The unfinished run of ``identity`` to resume (None: start one); see the module doc.

    Raises:
        InputError: an unfinished run of another identity (not one of ``later``'s) and not
            ``new_run``; or the run to resume has lost its field journal.
    """
    unfinished = store.unfinished_runs()
    if new_run:
        for r in unfinished:
            store.update_run(r.id, status="aborted")
            with contextlib.suppress(FileNotFoundError):
                journal_path(store.path, r.id).unlink()
            logger.warning("run %d left unfinished: marked aborted (a new run was asked for)", r.id)
        return None
    unscored = []
    for r in store.runs():
        if r.status != "finished":
            continue
        if store.latest(r.id, "report") is not None:  # done: a journal left by a crash goes
            with contextlib.suppress(FileNotFoundError):
                journal_path(store.path, r.id).unlink()
        elif r.identity == identity:
            unscored.append(r)
    for r in [*unfinished, *unscored]:
        if r.identity == identity:
            path = journal_path(store.path, r.id)
            if not path.is_file():
                msg = f"run {r.id} cannot be resumed: its field journal {path} is missing"
                raise InputError(msg + "; pass --new-run to start afresh")
            return r.id
    for r in unfinished:
        if r.identity not in later:
            diff = "; ".join(identity.differences(r.identity)) if r.identity else "no identity"
            raise InputError(
                f"{store.path} holds unfinished run {r.id} of another identity ({diff}): "
                "rerun it with its own options to resume it, or pass --new-run"
            )
    return None


def run_day(
    cfg: RunConfig,
    store: EventStore,
    *,
    report_dir: Path | None = None,
    on_hour: Callable[[HourRecord], None] | None = None,
    stop: threading.Event | None = None,
    new_run: bool = False,
    later: Collection[RunIdentity] = (),
) -> DayResult:
    """Run (or resume) and score one day (see the module docstring).

    A day that does not finish leaves its run ``aborted`` (``stop`` was set) or ``failed`` in
    the store; a process that is killed leaves it ``running``, to be resumed. The process's
    BLAS and torch run on one thread from here on (:mod:`gridresponder.threads`).

    Args:
        cfg: the run.
        store: the event store.
        report_dir: write the HTML report there.
        on_hour: called with each hour's record.
        stop: set it to stop before the next hour.
        new_run: abort any unfinished run of the store and start a new one.
        later: identities the caller will run after this one (their unfinished runs are left
            for then, not an error).

    Raises:
        InputError: unknown case or scenario, a bad scenario file, a day outside 0–363, an
            unfinished run of another identity (see :func:`_run_to_resume`).
        EngineStoppedError: ``stop`` was set before the day was over.
    """
    limit_threads()  # the process's BLAS and torch on one thread: gridresponder.threads says why
    case = load_case(cfg.case)
    scenario = get_scenario(case.name, cfg.scenario)
    resolve(scenario, case)  # validate against the case before any long work
    identity = run_identity(cfg, scenario)
    resume = _run_to_resume(store, identity, new_run=new_run, later=later)
    if split_of(cfg.day) == "train":
        logger.warning("day %d is a training day: its figures say little about new days", cfg.day)
    detector = None
    if cfg.use_detector:
        from gridresponder.sim.detector import fit_case_detector

        detector = fit_case_detector(cfg.case, seed=cfg.seed)
    plant = Plant(case, scenario, day=cfg.day, seed=cfg.seed)
    live = None
    base: MasterWire
    if cfg.live:
        from gridresponder.plant.live import LivePlant

        live = LivePlant(plant, base_port=cfg.base_port)
        base = live.master_wire()
    else:
        base = plant.wire()
    # the case as given (a spec file's path): what the HMI loads its layout from
    run_id = store.start_run(cfg.case, scenario.name, identity) if resume is None else resume
    path = journal_path(store.path, run_id)
    journal = FieldJournal(path)  # locked: one process per run
    try:
        engine = _drive(cfg, store, run_id, resume is not None, plant, live, base, journal,
                        detector, stop, on_hour)  # fmt: skip
    finally:
        journal.close()
        if live is not None:
            live.close()
    out = _score(cfg, case, scenario, store, engine, plant, report_dir)
    with contextlib.suppress(FileNotFoundError):
        path.unlink()  # scored: never resumed
    return out


def _drive(
    cfg: RunConfig,
    store: EventStore,
    run_id: int,
    resuming: bool,
    plant: Plant,
    live: Any,
    base: MasterWire,
    journal: FieldJournal,
    detector: Any,
    stop: threading.Event | None,
    on_hour: Callable[[HourRecord], None] | None,
) -> ResponseEngine:
    """Replay the field (when resuming), then run the engine's remaining hours."""
    driver: HourDriver = live if live is not None else plant
    if resuming:
        replay(FieldJournal.read(journal.path), driver, base)
    hours = JournaledHours(driver, journal)
    engine = ResponseEngine(
        EngineConfig(
            case=cfg.case,
            label=store.run(run_id).scenario,
            auto_apply=cfg.auto_apply,
            decision_timeout_s=cfg.decision_timeout_s,
            use_rid=cfg.use_rid,
            policy=cfg.policy,
            model=cfg.model,
        ),
        store,
        JournaledWire(base, journal),
        detector=detector,
        stop=stop,
        run_id=run_id,
    )
    done = engine.next_hour
    if resuming:
        ended = len(plant.log.hours)  # the plant ends an hour only after the engine did
        if not (ended == done or (ended == done - 1 and plant.hour_open)):
            raise InputError(
                f"run {run_id} cannot be resumed: its field journal {journal.path} holds "
                f"{ended} ended hours, the engine finished {done}; pass --new-run to start afresh"
            )
        logger.warning("resuming run %d at hour %d", run_id, done)
    try:
        if plant.hour_open and plant.hour < done:
            hours.end_hour()  # the engine finished the hour; the crash came before the plant did
        for h in range(done, HOURS):
            if not (plant.hour_open and plant.hour == h):
                hours.begin_hour(h)
            rec = engine.step_hour(h)
            hours.end_hour()
            if on_hour is not None:
                on_hour(rec)
    except (EngineStoppedError, KeyboardInterrupt):
        logger.warning(
            "run %d stopped at hour %d: the same command resumes it", run_id, engine.next_hour
        )
        raise
    except BaseException:
        store.update_run(run_id, status="failed")
        with contextlib.suppress(FileNotFoundError):
            journal.path.unlink()
        raise
    return engine


def _score(
    cfg: RunConfig,
    case: Case,
    scenario: Scenario,
    store: EventStore,
    engine: ResponseEngine,
    plant: Plant,
    report_dir: Path | None,
) -> DayResult:
    """The day's summary from the plant's log and the store (written as a ``report`` event)."""
    twin = no_control_day(case, scenario, cfg.day, cfg.seed)
    vm_with, vm_without = _vm_table(case, plant), _vm_table(case, twin)
    alerts = store.events(engine.run_id, "alert")
    delays = detection_delays(case, scenario, plant.log, alerts)
    false, band = false_and_band_alerts(plant.log, alerts)
    causes, detector_false = detector_causes(plant.log, store.events(engine.run_id, "assessment"))
    recs = store.recommendations(engine.run_id)
    mine = store.commands(run_id=engine.run_id)
    summary = DaySummary(
        run_id=engine.run_id,
        case=case.name,
        scenario=scenario.name,
        day=cfg.day,
        violations_with_engine=violations(case, vm_with),
        violations_without_engine=violations(case, vm_without),
        loss_ratio_with_engine=loss_ratio(plant.log),
        loss_ratio_without_engine=loss_ratio(twin.log),
        reward_with_engine=day_return(case, plant.log.hours),
        reward_without_engine=day_return(case, twin.log.hours),
        commands_sent=len(mine),
        commands_delivered=sum(int(c.delivered) for c in mine),
        commands_to_unreachable=len(plant.log.unreached("master")),
        detection_delay_hours=delays[0] if delays else None,
        detection_delays_hours=delays,
        alerts=len(alerts),
        false_alerts=false,
        band_alerts=band,
        recommendations=len(recs),
        held_back=sum(int(r.status == "held") for r in recs),
        rejected=sum(int(r.status == "rejected") for r in recs),
        policy_used=policy_counts(engine.hours),
        estimator=estimator_figures(engine.hours),
        decision_ms_median=float(np.median([r.decision_ms for r in engine.hours])),
        causes=causes,
        detector_false_alarms=detector_false,
    )
    store.append_event(
        engine.run_id,
        HOURS - 1,
        "report",
        {"msg": "day summary", **finite(summary.to_dict())},  # NaN (no converged hour): null
        key="report",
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
    frames = tuple(
        (c.hour, c.device, c.value, c.reached) for c in plant.log.commands if c.source == "master"
    )
    return DayResult(summary, vm_with, vm_without, tuple(engine.hours), frames)
