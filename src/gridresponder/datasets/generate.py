"""Fusion datasets generated from the plant, with the control centre's view as the features.

:func:`generate_dataset` runs scenario-days (:class:`~gridresponder.datasets.draw.ScenarioDrawer`)
on the :class:`~gridresponder.plant.Plant`, the one true system behind its DNP3 outstations.
Each hour, as the response engine does, the control centre polls every outstation over the
simulated SCADA network, drains the IDS alerts and the network tap, estimates the state (WLS with
bad-data removal, :class:`~gridresponder.respond.estimation.StateEstimator`) and builds the
hour's row with :class:`~gridresponder.respond.evidence.EvidenceBuilder`: the same code, hence
the same row, as the engine's online detector sees.

An *operator* (no response engine) moves the devices through the master like a control
room would, after the hour's poll as the engine does: at 00:00 every device to a setting
drawn for the day (taps ``U{±tap_range}``, each capacitor on w.p. ``cap_on_probability``,
batteries ``U[±battery_p_fraction·p_max]``), and in every later hour, w.p.
``p_operator_command``, one random device to a new setting. So DIRECT_OPERATE frames from
the master are routine and say nothing about the label.

Labels, from the plant's truth (:class:`~gridresponder.plant.HourTruth`) and the rule in
:func:`gridresponder.fusion.features.cause_labels`:

* ``cause``: the natures of the events active in the hour (``Event.nature``; benign events
  count as none). A ``SetpointInjection`` is one frame, so its activity comes from the plant's
  log instead of its hours: cyber in its hour when the device refused it or already held the
  value, else cyber-physical from then on while the device holds the injected setting (until
  the operator's own command to it is applied);
* ``label``: abnormal, ``cause != none``;
* ``violating``: the true voltages leave the band (:class:`~gridresponder.band.VoltageBand`) or
  the power flow diverged;
* ``onset``: an event starts this hour.

Meta columns ``family`` (the scenario-day's ``process:kind`` tags) and ``day_of_year`` follow.
Rows of one scenario-day share ``group = "<family>/d<index>"``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from functools import partial
from multiprocessing import get_context

import numpy as np
import numpy.typing as npt
import pandas as pd

from gridresponder.band import VoltageBand
from gridresponder.cases import Case
from gridresponder.cases.calendar import HOURS, TRAIN_DAYS, VALIDATION_DAYS
from gridresponder.cases.scenarios import Scenario, SetpointInjection
from gridresponder.datasets.draw import DrawConfig, ScenarioDrawer
from gridresponder.errors import InputError
from gridresponder.fusion.features import CAUSES, cause_labels
from gridresponder.plant import Plant
from gridresponder.plant.records import HourTruth, PlantLog
from gridresponder.respond.engine import EngineConfig
from gridresponder.respond.estimation import StateEstimator
from gridresponder.respond.evidence import EvidenceBuilder, expected_settings, hour_records
from gridresponder.respond.model import GridModel
from gridresponder.respond.reading import GridReading, TelemetryReader
from gridresponder.threads import limit_threads

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class DatasetConfig:
    """Settings of :func:`generate_dataset` (see the module docstring).

    Attributes:
        days: days of the year the scenario-days draw from, uniformly with replacement
            (default: the training and validation days; the test days are the engine's).
        draw: the event processes.
        tap_range: the operator's daily taps are uniform in ``-tap_range..tap_range``.
        cap_on_probability: the operator switches a capacitor in for the day w.p. this.
        battery_p_fraction: the operator's daily battery set-point is ``U[±fraction·p_max]``.
        p_operator_command: per hour from 01:00, the operator moves one device w.p. this.
        band: the voltage band of ``violating``.
    """

    days: tuple[int, ...] = TRAIN_DAYS + VALIDATION_DAYS
    draw: DrawConfig = field(default_factory=DrawConfig)
    tap_range: int = 3
    cap_on_probability: float = 0.3
    battery_p_fraction: float = 0.5
    p_operator_command: float = 0.2
    band: VoltageBand = field(default_factory=VoltageBand)

    def __post_init__(self) -> None:
        if not self.days or any(isinstance(d, bool) or not 0 <= d < 364 for d in self.days):
            raise InputError("dataset days must be a non-empty tuple of days 0..363")
        if self.tap_range < 0 or not 0.0 <= self.cap_on_probability <= 1.0:
            raise InputError("need tap_range >= 0 and 0 <= cap_on_probability <= 1")
        if not 0.0 <= self.battery_p_fraction <= 1.0:
            raise InputError("battery_p_fraction must be in [0, 1]")
        if not 0.0 <= self.p_operator_command <= 1.0:
            raise InputError("p_operator_command must be in [0, 1]")


class _ControlCentre:
    """What the engine runs per hour, minus the decisions: poll, estimate, evidence row."""

    def __init__(self, case: Case) -> None:
        self.case = case
        engine = EngineConfig()  # the engine's metering σ and bad-data test
        self.reader = TelemetryReader(case, engine.accuracy)
        self.estimator = StateEstimator(
            case, lnr_threshold=engine.lnr_threshold, confidence=engine.chi2_confidence
        )
        self.model = GridModel(case)
        self.evidence = EvidenceBuilder(case)

    def hour_row(
        self,
        plant: Plant,
        hour: int,
        parts: list[npt.NDArray[np.float64]],
        readings: list[GridReading],
        delivered: Sequence[Mapping[str, float]],
    ) -> npt.NDArray[np.float64]:
        """The hour's evidence row, as the engine builds it.

        Appends the hour's cyber part to ``parts`` and its grid reading to ``readings`` (the
        day's); ``delivered`` holds, per earlier hour, the commands delivered after its poll.
        """
        wire = plant.wire()
        telemetry = wire.poll()
        alerts = wire.drain_alerts()
        traffic = wire.traffic()
        grid = self.reader.grid(telemetry)
        readings.append(grid)
        est = self.estimator.estimate(grid.measurements, grid.settings, grid.open_branches)
        i_ka = np.full(len(self.evidence.layout.branches), np.nan)
        if est.converged:
            self.model.set_operating_point(est, grid.settings)
            _, i_ka = self.model.branch_loading(grid.settings)
        parts.append(
            self.evidence.cyber_part(telemetry, hour_records(wire.records, hour), alerts, traffic)
        )
        commanded = expected_settings(self.case, readings, delivered)
        return self.evidence.row(
            estimate=est, i_ka=i_ka, grid=grid, cyber=parts, commanded=commanded
        )


class _Operator:
    """The routine commands of a control room (see the module docstring)."""

    def __init__(self, case: Case, config: DatasetConfig, rng: np.random.Generator) -> None:
        self.case, self.config, self.rng = case, config, rng

    def _setting(self, name: str) -> float:
        c, rng, cfg = self.case, self.rng, self.config
        for o in c.oltcs:
            if o.name == name:
                lo, hi = max(o.tap_min, -cfg.tap_range), min(o.tap_max, cfg.tap_range)
                return float(rng.integers(lo, hi + 1))
        for b in c.batteries:
            if b.name == name:
                f = cfg.battery_p_fraction
                return round(float(rng.uniform(-f, f)) * b.p_max_mw, 3)
        return float(rng.random() < cfg.cap_on_probability)

    def commands(self, hour: int) -> dict[str, float]:
        names = self.case.devices.names
        if hour == 0:
            return {n: self._setting(n) for n in names}
        if self.rng.random() < self.config.p_operator_command:
            name = names[int(self.rng.integers(len(names)))]
            return {name: self._setting(name)}
        return {}


def _natures(scenario: Scenario, log: PlantLog, truth: HourTruth) -> tuple[bool, bool, bool]:
    """(cyber, physical, cyber_physical) events active in the hour (see the module docstring)."""
    cyber = physical = cp = False
    for k, e in enumerate(scenario.events):
        if isinstance(e, SetpointInjection):
            nature = _injection_nature(e, log, truth.hour)
        elif k in truth.active_events:
            nature = e.nature
        else:
            continue
        cyber |= nature == "cyber"
        physical |= nature == "physical"
        cp |= nature == "cyber_physical"
    return cyber, physical, cp


def _injection_nature(e: SetpointInjection, log: PlantLog, hour: int) -> str:
    """An injection's nature in ``hour``, from the plant's log (its frame goes out once).

    ``"none"`` before its frame; ``"cyber"`` in the frame's hour when the device refused it or
    already held the value (no physical effect); from the frame's hour on, while the device
    holds the injected setting, ``"cyber_physical"``; ``"none"`` again from the poll after
    the control centre's own command to that device was applied (the event's ``end_hour``
    does not undo a setting the plant holds).
    """
    sent = [c for c in log.commands if c.source == "attacker" and c.device == e.device]
    if not sent or hour < sent[0].hour:
        return "none"
    first = sent[0]
    before = log.hours[first.hour - 1].settings[e.device] if first.hour >= 1 else math.nan
    if not first.applied or abs(before - first.value) < 1e-6:
        return "cyber" if hour == first.hour else "none"
    undone = any(
        c.source == "master" and c.device == e.device and c.applied and c.t_s > first.t_s
        and c.hour < hour
        for c in log.commands
    )  # fmt: skip
    return "none" if undone else "cyber_physical"


@dataclass(frozen=True, slots=True, eq=False)
class _Day:
    features: npt.NDArray[np.float64]  # (24, n_features)
    natures: npt.NDArray[np.bool_]  # (24, 3)
    violating: npt.NDArray[np.int64]  # (24,)
    onset: npt.NDArray[np.int64]  # (24,)
    converged: npt.NDArray[np.bool_]  # (24,) the estimate converged


def simulate_day(
    case: Case,
    scenario: Scenario,
    *,
    day_of_year: int,
    seed: int,
    config: DatasetConfig,
    centre: _ControlCentre | None = None,
) -> _Day:
    """One scenario-day on the plant: 24 feature rows and their truth."""
    centre = centre or _ControlCentre(case)
    plant = Plant(case, scenario, day=day_of_year, seed=seed)
    operator = _Operator(case, config, np.random.default_rng([seed, 1]))
    feats, natures, violating, onset, conv = [], [], [], [], []
    starts = {e.start_hour for e in scenario.events}
    parts: list[npt.NDArray[np.float64]] = []
    readings: list[GridReading] = []
    delivered: list[dict[str, float]] = []
    for h in range(HOURS):
        plant.begin_hour(h)
        row = centre.hour_row(plant, h, parts, readings, delivered)
        cmds = operator.commands(h)  # after the poll, as the engine's commands
        outcomes = plant.wire().send(cmds) if cmds else {}
        delivered.append({d: float(v) for d, v in cmds.items() if outcomes[d].delivered})
        truth = plant.end_hour()
        feats.append(row)
        natures.append(_natures(scenario, plant.log, truth))
        bad = not truth.converged or config.band.violations(truth.vm_pu, nan_violates=True) > 0
        violating.append(int(bad))
        onset.append(int(h in starts))
        conv.append(bool(row[centre.evidence.layout.columns.index("se_converged")] > 0.5))
    return _Day(
        np.vstack(feats),
        np.array(natures, dtype=bool),
        np.array(violating, dtype=np.int64),
        np.array(onset, dtype=np.int64),
        np.array(conv, dtype=bool),
    )


def _run_days(
    case: Case,
    items: Sequence[tuple[int, Scenario]],
    seed: int,
    cfg: DatasetConfig,
    centre: _ControlCentre | None = None,
) -> list[pd.DataFrame]:
    """Scenario-days ``(index, scenario)`` as tables (one worker's share)."""
    centre = centre or _ControlCentre(case)
    out = []
    for k, sc in items:
        rng = np.random.default_rng([seed, k, 2])
        doy = int(cfg.days[int(rng.integers(len(cfg.days)))])
        day = simulate_day(case, sc, day_of_year=doy, seed=int(rng.integers(2**31)), config=cfg,
                           centre=centre)  # fmt: skip
        out.append(_table(centre, sc, k, doy, day))
    return out


def generate_dataset(
    case: Case,
    n_days: int,
    *,
    seed: int,
    config: DatasetConfig | None = None,
    progress: Callable[[int, int], None] | None = None,
    scenarios: Sequence[Scenario] | None = None,
    workers: int = 1,
) -> pd.DataFrame:
    """``n_days`` scenario-days as a fusion feature table (v2 schema, ``24 · n_days`` rows).

    Args:
        case: the case (sent to the workers by pickling).
        n_days: scenario-days to draw (ignored when ``scenarios`` is given).
        seed: the one seed: scenario-day ``k`` is drawn from ``default_rng([seed, k])`` and
            runs on a day and plant seed from ``default_rng([seed, k, 2])``, so the table is
            the same for any ``workers``.
        config: dataset settings.
        progress: called as ``progress(days_done, days_total)`` as scenario-days finish.
        scenarios: run these scenarios instead of drawing (one scenario-day each).
        workers: processes to run scenario-days in (the estimator dominates: about 0.1 s
            per hour).

    Raises:
        InputError: ``n_days < 1`` or ``workers < 1``.
    """
    cfg = config or DatasetConfig()
    if isinstance(workers, bool) or workers < 1:
        raise InputError(f"workers must be >= 1, got {workers}")
    if scenarios is None:
        if isinstance(n_days, bool) or n_days < 1:
            raise InputError(f"n_days must be >= 1, got {n_days}")
        drawer = ScenarioDrawer(case, cfg.draw)
        scen = [drawer.draw(np.random.default_rng([seed, k]), k) for k in range(n_days)]
    else:
        scen = list(scenarios)
    items = list(enumerate(scen))
    chunks = [items[i : i + 4] for i in range(0, len(items), 4)]
    parts: list[pd.DataFrame] = []
    if workers == 1:
        limit_threads(torch=False)  # gridresponder.threads says why
        centre = _ControlCentre(case)
        for chunk in chunks:
            parts += _run_days(case, chunk, seed, cfg, centre)
            if progress is not None:
                progress(len(parts), len(items))
    else:
        ctx = get_context("spawn")
        one = partial(limit_threads, torch=False)  # each worker's BLAS on one thread
        with ProcessPoolExecutor(workers, ctx, initializer=one) as pool:
            futures = {pool.submit(_run_days, case, c, seed, cfg): k
                       for k, c in enumerate(chunks)}  # fmt: skip
            done: dict[int, list[pd.DataFrame]] = {}
            for fut in as_completed(futures):
                done[futures[fut]] = fut.result()
                if progress is not None:
                    progress(sum(len(v) for v in done.values()), len(items))
            parts = [t for k in range(len(chunks)) for t in done[k]]
    df = pd.concat(parts, ignore_index=True)
    logger.info(
        "fusion dataset %s: %d rows, causes %s",
        case.name,
        len(df),
        {c: int((df["cause"] == i).sum()) for i, c in enumerate(CAUSES)},
    )
    return df


def _table(centre: _ControlCentre, sc: Scenario, k: int, doy: int, day: _Day) -> pd.DataFrame:
    cause = cause_labels(day.natures[:, 0], day.natures[:, 1], day.natures[:, 2])
    family = sc.description if sc.name.startswith("ds") else sc.name
    meta = pd.DataFrame(
        {
            "scenario": family,
            "day": k,
            "hour": np.arange(HOURS, dtype=np.int64),
            "group": f"{family}/d{k}",
            "label": (cause != 0).astype(np.int64),
            "cause": cause.astype(np.int64),
            "violating": day.violating,
            "onset": day.onset,
            "converged": day.converged,
            "day_of_year": np.full(HOURS, doy, dtype=np.int64),
        }
    )
    body = pd.DataFrame(day.features, columns=list(centre.evidence.layout.columns))
    body["rtt_timed_out"] = body["rtt_timed_out"].astype(np.int64)
    return pd.concat([meta, body], axis=1)


__all__ = ["DatasetConfig", "generate_dataset", "simulate_day"]
