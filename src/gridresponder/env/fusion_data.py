"""Fusion datasets: simulated scenario-days with the DNP3 layer running, as a feature table.

:func:`generate_dataset` returns rows in the fusion table schema of
``gridresponder.fusion.features`` (repeated here: ``env`` and ``fusion`` are independent
layers; ``tests/env/test_fusion_data.py`` validates the tables and labels against fusion).
One row is one hour of one scenario-day ``(s, d)``; ``docs/fusion.md`` has the full method.

* Variety, ``default_rng([seed, s, d, 0])``: an RTS-79 day of the year drawn uniformly, with
  replacement, from ``DatasetConfig.days`` (unset: all 364 days, every split; give
  ``cases.calendar.TRAIN_DAYS`` to train on the training split only), per-load hourly factors
  ``U[1 ± bus_variation]``, per-day device settings held all day (OLTC ``U{±tap_range}``,
  capacitor on w.p. ``cap_on_probability``, battery ``U[±battery_p_fraction · p_max]`` MW).
* Physics: ``DayConditions`` → ``PowerFlow``; |V|, angle per bus, |I| per branch. A diverged
  hour is written as 0 pu / 0° / 0 kA (never NaN) and labelled unstable.
* Cyber, ``default_rng([seed, s, d, 1|2])``: a ``Dnp3Channel`` with one outstation per device
  (``"OS <device>"``: the case's devices plus one per ``BreakerTrip`` target: a trafo's OLTC,
  ``"Gen <bus>"`` or ``"Breaker <element> a-b"``); hour ``h`` polls every outstation at
  ``3600 h + 1`` s. ``DeviceUnreachable`` → ``DosAttack(dos_flood)`` on its outstation;
  ``BreakerTrip`` → ``DosAttack(trip_flood)`` on the target's outstation over the event's
  hours + the attacker's ``CommandInjection`` (0 = trip) at ``3600 start + 0.5`` s;
  ``SetpointInjection`` → ``CommandInjection``; ``Outage``/``LoadLoss``: no cyber trace.
* ``rtt_ms`` = the max class-0 poll RTT over the *monitored* outstations (those of every
  device the requested scenarios' cyber events target, the same for every row; all of them
  when there is none); a timed-out poll counts as the 5,000 ms timeout and sets
  ``rtt_timed_out``. On ieee24 with uc1/uc2 that is OLTC 24-3 and Gen 22: the paper's two
  DNP3-read points.
* Meta: ``day`` is the scenario-day index (0, 1, ...; ``group`` is ``"<scenario>/d<day>"``),
  the extra integer column ``day_of_year`` the RTS-79 day drawn for it (0..363).
* Label (``LabelRule``): any |V| outside [0.95, 1.05] pu (± 1e-6), any branch
  ``loading_percent`` > 100 %, a diverged power flow, or ``rtt_timed_out``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import pandas as pd

from gridresponder.band import VM_TOL_PU, band_violated
from gridresponder.cases import Case
from gridresponder.cases.calendar import HOURS, N_DAYS
from gridresponder.cases.profiles import day_profile
from gridresponder.cases.scenarios import (
    Scenario,
    get_scenario,
    resolve,
)
from gridresponder.cyber.channel import Telemetry
from gridresponder.cyber.ids import Alert
from gridresponder.cyber.netsim import CALIBRATED_FLOOD, SEVERE_FLOOD, Flood
from gridresponder.cyber.sim_channel import Dnp3Channel
from gridresponder.env.fusion_cyber import (
    CyberPlan,
    cyber_plan,
    outage_names,
    outstation_truth,
    schedule_attacks,
)
from gridresponder.errors import InputError
from gridresponder.grid import PowerFlow, PowerFlowResult, Setpoints
from gridresponder.grid.operating import DayConditions

logger = logging.getLogger(__name__)

POLL_OFFSET_S = 1.0


@dataclass(frozen=True, slots=True)
class LabelThresholds:
    """The fields and defaults of ``fusion.features.LabelRule`` (a test checks they agree)."""

    vm_min_pu: float = 0.95
    vm_max_pu: float = 1.05
    loading_max_percent: float = 100.0
    use_voltage: bool = True
    use_overload: bool = True
    use_divergence: bool = True
    use_channel_loss: bool = True
    tol_pu: float = VM_TOL_PU


@dataclass(frozen=True, slots=True)
class DatasetConfig:
    """Settings of :func:`generate_dataset` (see the module docstring).

    Attributes:
        days: days of the year (0..363) each scenario-day draws its day from, uniformly with
            replacement (default all 364, i.e. every split of ``cases.calendar``).
        tap_range: per-day OLTC positions are uniform in ``-tap_range..tap_range``.
        cap_on_probability: per-day probability that a capacitor is switched in.
        battery_p_fraction: per-day battery P is uniform in ``±fraction · p_max_mw``.
        dos_flood: flood of a ``DeviceUnreachable`` event.
        trip_flood: flood that accompanies a ``BreakerTrip`` command.
        monitored: outstations whose RTT is the feature (None: see the module docstring).
        label_rule: the stability rule.
    """

    days: tuple[int, ...] | None = None
    tap_range: int = 3
    cap_on_probability: float = 0.3
    battery_p_fraction: float = 0.5
    dos_flood: Flood = SEVERE_FLOOD
    trip_flood: Flood = CALIBRATED_FLOOD
    monitored: tuple[str, ...] | None = None
    label_rule: LabelThresholds = field(default_factory=LabelThresholds)

    def __post_init__(self) -> None:
        if self.tap_range < 0 or not 0.0 <= self.cap_on_probability <= 1.0:
            raise InputError("need tap_range >= 0 and 0 <= cap_on_probability <= 1")
        if not 0.0 <= self.battery_p_fraction <= 1.0:
            raise InputError("battery_p_fraction must be in [0, 1]")
        if self.days is not None and (
            not isinstance(self.days, tuple)
            or not self.days
            or any(isinstance(d, bool) or not isinstance(d, int) for d in self.days)
            or any(not 0 <= d < N_DAYS for d in self.days)
        ):
            raise InputError(f"days must be a non-empty tuple of integers in 0..{N_DAYS - 1}")


@dataclass(frozen=True, slots=True, eq=False)
class HourSample:
    """One simulated hour (what :func:`generate_dataset` turns into a row).

    Attributes:
        scenario: scenario name.
        day: day index within the scenario (the group is ``"<scenario>/d<day>"``).
        day_of_year: the RTS-79 day drawn for it.
        hour: hour 0..23.
        result: the AC power flow.
        telemetry: device → the master's view after this hour's poll.
        alerts: IDS alerts raised during the hour.
        rtt_ms: the RTT feature, ms (see the module docstring).
        rtt_timed_out: a monitored poll timed out.
        outaged: readable out-of-service elements, e.g. ``"trafo 24-3"``, ``"gen 22"``.
        attacked: devices whose outstation is flooded this hour.
    """

    scenario: str
    day: int
    day_of_year: int
    hour: int
    result: PowerFlowResult
    telemetry: dict[str, Telemetry]
    alerts: tuple[Alert, ...]
    rtt_ms: float
    rtt_timed_out: bool
    outaged: tuple[str, ...]
    attacked: tuple[str, ...]


def _scenarios(case: Case, scenarios: Sequence[str | Scenario]) -> tuple[Scenario, ...]:
    out = tuple(get_scenario(case.name, s) if isinstance(s, str) else s for s in scenarios)
    if not out:
        raise InputError("give at least one scenario")
    names = [s.name for s in out]
    if len(set(names)) != len(names):
        raise InputError(f"duplicate scenario names in {names}")
    return out


def _day_settings(
    case: Case, rng: np.random.Generator, cfg: DatasetConfig
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.bool_], npt.NDArray[np.float64]]:
    taps = rng.integers(-cfg.tap_range, cfg.tap_range + 1, size=len(case.oltcs))
    taps = np.clip(taps, [o.tap_min for o in case.oltcs], [o.tap_max for o in case.oltcs]).astype(
        np.int64
    )
    caps = rng.random(len(case.capacitors)) < cfg.cap_on_probability
    pmax = np.array([b.p_max_mw for b in case.batteries])
    bat = rng.uniform(-1.0, 1.0, size=len(case.batteries)) * cfg.battery_p_fraction * pmax
    return taps, caps, bat


def simulate_day(
    case: Case,
    scenario: Scenario,
    *,
    seed: int,
    scenario_index: int,
    day: int,
    plan: CyberPlan,
    config: DatasetConfig | None = None,
    power_flow: PowerFlow | None = None,
) -> tuple[HourSample, ...]:
    """Simulate the 24 hours of one scenario-day (physics and DNP3 network).

    Args:
        case: the case.
        scenario: the scenario.
        seed: the dataset seed.
        scenario_index: the scenario's position (part of the derived seeds).
        day: the day index within the scenario.
        plan: the SCADA network (:func:`cyber_plan`).
        config: dataset settings.
        power_flow: a reusable engine for ``case``.
    """
    cfg = config or DatasetConfig()
    pf = power_flow or PowerFlow(case)
    rng = np.random.default_rng([seed, scenario_index, day, 0])
    days = cfg.days if cfg.days is not None else tuple(range(N_DAYS))
    doy = int(days[int(rng.integers(len(days)))])
    profile = day_profile(case.spec.profile, doy, len(case.net.load), rng)
    taps, caps, bat = _day_settings(case, rng, cfg)
    resolved = resolve(scenario, case)
    cond = DayConditions(case, profile, resolved)
    channel = Dnp3Channel.for_devices(
        plan.devices, np.random.default_rng([seed, scenario_index, day, 1])
    )
    channel.reset(
        [d for d, _, _ in plan.devices], np.random.default_rng([seed, scenario_index, day, 2])
    )
    attacked = schedule_attacks(channel, resolved, plan, cfg)
    devs = case.devices
    monitored_devices = [d for d, _, o in plan.devices if o in set(plan.monitored)]
    out: list[HourSample] = []
    for h in range(HOURS):
        hc = cond[h]
        tap_h, cap_h, bat_h = taps.copy(), caps.copy(), bat.copy()
        for dev, value in hc.injections.items():
            kind, i = devs.kind_of(dev), devs.index_of(dev)
            if kind == "capacitor":
                cap_h[i] = value >= 0.5
            elif kind == "oltc":
                tap_h[i] = int(round(value))
            else:
                bat_h[i] = value
        sp = Setpoints(
            tap_h,
            cap_h,
            bat_h,
            np.zeros(len(bat_h)),
            hc.load_p_mw,
            hc.load_q_mvar,
            hc.gen_p_mw,
            hc.outages,
            hc.sgen_p_mw,
        )
        res = pf.solve(sp)
        dt = 3600.0 * h + POLL_OFFSET_S - channel.now_s
        tel = channel.poll(outstation_truth(case, plan, sp, res), dt)
        mon = [tel[d] for d in monitored_devices]
        out.append(
            HourSample(
                scenario=scenario.name,
                day=day,
                day_of_year=doy,
                hour=h,
                result=res,
                telemetry=tel,
                alerts=tuple(channel.drain_alerts()),
                rtt_ms=max(t.rtt_ms for t in mon),
                rtt_timed_out=any(t.timed_out for t in mon),
                outaged=outage_names(case, hc.outages),
                attacked=tuple(sorted(attacked.get(h, ()))),
            )
        )
    return tuple(out)


def labels_of(samples: Sequence[HourSample], rule: LabelThresholds) -> npt.NDArray[np.int64]:
    """The stability label of each hour (the ``LabelRule`` conditions, module docstring)."""
    out = np.zeros(len(samples), dtype=np.int64)
    for k, s in enumerate(samples):
        r = s.result
        bad = rule.use_channel_loss and s.rtt_timed_out
        if not r.converged:
            bad = bad or rule.use_divergence
        else:
            vm = r.vm_pu
            if rule.use_voltage:
                off = band_violated(vm, rule.vm_min_pu, rule.vm_max_pu, rule.tol_pu)
                bad = bad or bool(np.any(off))
            if rule.use_overload:
                bad = bad or bool(np.any(r.loading_percent > rule.loading_max_percent))
        out[k] = int(bad)
    return out


def feature_names(case: Case) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``(bus labels, branch labels)`` of the table columns (``vm_pu_<bus>``, ``i_ka_<br>``).

    Buses are the 1-based bus numbers; branches are ``line_<k>`` / ``trafo_<k>`` (pandapower
    row positions), lines first.
    """
    buses = tuple(str(b) for b in case.bus_numbers)
    branches = tuple(f"line_{k}" for k in range(len(case.net.line))) + tuple(
        f"trafo_{k}" for k in range(len(case.net.trafo))
    )
    return buses, branches


def samples_to_table(
    case: Case, samples: Sequence[HourSample], rule: LabelThresholds
) -> pd.DataFrame:
    """Fusion-schema rows: meta, ``converged``, ``day_of_year``, |V|, angle, |I|, RTT, flag."""
    buses, branches = feature_names(case)
    nb, nbr = len(buses), len(branches)
    vm = np.zeros((len(samples), nb))
    va = np.zeros((len(samples), nb))
    ika = np.zeros((len(samples), nbr))
    for k, s in enumerate(samples):
        if s.result.converged:
            vm[k], va[k], ika[k] = s.result.vm_pu, s.result.va_degree, s.result.i_ka
    scen = [s.scenario for s in samples]
    day = np.array([s.day for s in samples], dtype=np.int64)
    meta = pd.DataFrame(
        {
            "scenario": scen,
            "day": day,
            "hour": np.array([s.hour for s in samples], dtype=np.int64),
            "group": [f"{s.scenario}/d{s.day}" for s in samples],
            "label": labels_of(samples, rule),
            "converged": np.array([s.result.converged for s in samples], dtype=bool),
            "day_of_year": np.array([s.day_of_year for s in samples], dtype=np.int64),
        }
    )
    cols = (
        [f"vm_pu_{b}" for b in buses]
        + [f"va_degree_{b}" for b in buses]
        + [f"i_ka_{b}" for b in branches]
    )
    body = pd.DataFrame(np.hstack([vm, va, ika]), columns=cols)
    body["rtt_ms"] = np.array([s.rtt_ms for s in samples], dtype=np.float64)
    body["rtt_timed_out"] = np.array([int(s.rtt_timed_out) for s in samples], dtype=np.int64)
    return pd.concat([meta, body], axis=1)


def generate_dataset(
    case: Case,
    scenarios: Sequence[str | Scenario],
    samples: int,
    *,
    seed: int,
    config: DatasetConfig | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> pd.DataFrame:
    """Simulate scenario-days and return them as a fusion feature table.

    Args:
        case: the case (any case: features follow its buses and branches).
        scenarios: scenario names (``get_scenario``) or :class:`Scenario` objects.
        samples: wanted rows; every scenario gets ``ceil(samples / (24 · n_scenarios))``
            whole days, so the table has that many days × 24 × n_scenarios rows.
        seed: the one seed (children derived per scenario index, day and stream).
        config: dataset settings.
        progress: called as ``progress(rows_done, rows_total)`` after every scenario-day.

    Raises:
        InputError: no scenario, an unknown scenario, ``samples < 1``.
    """
    if samples < 1:
        raise InputError(f"samples must be >= 1, got {samples}")
    cfg = config or DatasetConfig()
    scen = _scenarios(case, scenarios)
    plan = cyber_plan(case, scen, cfg)
    n_days = math.ceil(samples / (HOURS * len(scen)))
    total = n_days * HOURS * len(scen)
    pf = PowerFlow(case, validate=False)
    rows: list[HourSample] = []
    for s_idx, sc in enumerate(scen):
        for d in range(n_days):
            pf.reset_warm_start()
            rows += simulate_day(
                case,
                sc,
                seed=seed,
                scenario_index=s_idx,
                day=d,
                plan=plan,
                config=cfg,
                power_flow=pf,
            )
            if progress is not None:
                progress(len(rows), total)
    df = samples_to_table(case, rows, cfg.label_rule)
    logger.info(
        "fusion dataset: %d rows, %d unstable, %d diverged, monitored %s",
        len(df),
        int(df["label"].sum()),
        int((~df["converged"]).sum()),
        ", ".join(plan.monitored),
    )
    return df
