"""One step's outcome, its ``info`` dict, and the observation built from it."""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import numpy.typing as npt

from gridresponder.cases.calendar import HOURS
from gridresponder.env import reward as rw
from gridresponder.env.comms import CommsLink
from gridresponder.env.spaces import observation_vector
from gridresponder.plant import HourTruth

if TYPE_CHECKING:
    from gridresponder.cases import Case
    from gridresponder.env.batch import BatchStep, DeviceColumns
    from gridresponder.env.voltvar import VoltVarEnv


class Transition(NamedTuple):
    """The outcome of one hour's control (what :meth:`VoltVarEnv.simulate` returns).

    Immutable (a ``NamedTuple``, cheaper to build per step than a frozen dataclass).

    Attributes:
        cap_on, tap_pos: device states after the step.
        battery_set_mw: battery setpoints held after the step, MW.
        battery_p_mw: delivered (projected) battery power, MW.
        soc: SoC after the step.
        vm_pu: (n_bus,) voltages, or None when the power flow diverged.
        losses_mw, load_mw, total_mw: losses, demand and total power injected, MW.
        terms: the reward terms.
        delivered: per device, whether its command was delivered.
    """

    cap_on: list[int]
    tap_pos: list[int]
    battery_set_mw: list[float]
    battery_p_mw: list[float]
    soc: list[float]
    vm_pu: npt.NDArray[np.float64] | None
    losses_mw: float
    load_mw: float
    total_mw: float
    terms: rw.RewardTerms
    delivered: list[bool]


def row_transition(step: BatchStep, k: int, cols: DeviceColumns) -> Transition:
    """Row ``k`` of a :class:`~gridresponder.env.batch.BatchStep` as a :class:`Transition`."""
    ok = bool(step.converged[k])
    setting = step.setting[k]
    return Transition(
        setting[cols.cap].astype(np.int64).tolist(),
        setting[cols.tap].astype(np.int64).tolist(),
        setting[cols.bat].tolist(),
        step.battery_p_mw[k].tolist(),
        step.soc[k].tolist(),
        step.vm_pu[k].copy() if ok else None,
        float(step.losses_mw[k]),
        float(step.load_mw[k]),
        float(step.total_mw[k]),
        rw.RewardTerms(*step.terms[k].tolist()),
        step.delivered[k].tolist(),
    )


def step_info(
    env: VoltVarEnv,
    t: Transition,
    battery_cmd_mw: list[float],
    prev: npt.NDArray[np.float64],
    h: int,
) -> dict[str, Any]:
    """The ``info`` dict of one step (keys documented in :class:`VoltVarEnv`).

    Args:
        env: the env.
        t: the step's transition.
        battery_cmd_mw: (n_bat,) the battery set-points the action asked for, MW.
        prev: (n_dev,) the true settings before the step (capacitors, taps, batteries).
        h: the hour stepped.
    """
    day = env.current_day
    assert day is not None
    terms, vm = t.terms, t.vm_pu
    if vm is None:
        viol, dev = env.case.n_bus, math.nan
    else:
        band = env.band
        lo, hi = band.lo_pu, band.hi_pu  # the limits widened by the band's tolerance
        v_lo, v_hi = float(vm.min()), float(vm.max())
        viol = int(((vm < lo) | (vm > hi)).sum()) if (v_lo < lo or v_hi > hi) else 0
        dev = max(v_hi - 1.0, 1.0 - v_lo)
    names = env.device_names
    delivered: tuple[str, ...]
    failed: tuple[str, ...]
    if all(t.delivered):
        delivered, failed = names, ()
    else:
        delivered = tuple(n for n, ok in zip(names, t.delivered, strict=True) if ok)
        failed = tuple(n for n, ok in zip(names, t.delivered, strict=True) if not ok)
    nsw = len(t.cap_on) + len(t.tap_pos)
    switches = sum(map(abs, map(operator.sub, t.cap_on + t.tap_pos, prev[:nsw].tolist())))
    down, inj = day.unreachable[h], day.injections[h]
    return {
        "hour": h,
        "day": day.day,
        "scenario": env.scenario_name,
        "converged": vm is not None,
        "f_volt": terms.f_volt,
        "f_ctrl": terms.f_ctrl,
        "f_ctrl_cap": terms.f_ctrl_cap,
        "f_ctrl_reg": terms.f_ctrl_reg,
        "f_ctrl_dis": terms.f_ctrl_dis,
        "f_ctrl_soc": terms.f_ctrl_soc,
        "f_power": terms.f_power,
        "f_diverge": terms.f_diverge,
        "losses_mw": t.losses_mw,
        "load_mw": t.load_mw,
        "total_mw": t.total_mw,
        "loss_ratio": t.losses_mw / t.total_mw if t.total_mw > 0 else math.nan,
        "violations": viol,
        "max_dev_pu": dev,
        "switches": int(switches),
        "delivered": delivered,
        "failed": failed,
        "unreachable": tuple(sorted(down)) if down else (),
        "injected": dict(inj) if inj else {},
        "cap_on": t.cap_on,
        "tap_pos": t.tap_pos,
        "battery_cmd_mw": battery_cmd_mw,
        "battery_p_mw": t.battery_p_mw,
        "battery_projected": [
            abs(a - b) > 1e-9 for a, b in zip(t.battery_p_mw, t.battery_set_mw, strict=True)
        ],
        "soc": t.soc,
    }


def truth_transition(
    case: Case,
    weights: rw.RewardWeights,
    truth: HourTruth,
    prev_cap: list[int],
    prev_tap: list[int],
    prev_soc: list[float],
    battery_set_mw: list[float],
    delivered: list[bool],
    h: int,
) -> Transition:
    """The :class:`Transition` of one plant hour, every reward term from its truth.

    Args:
        case: the case (its band and battery ratings).
        weights: the reward weights.
        truth: the plant's :class:`~gridresponder.plant.HourTruth` of hour ``h``.
        prev_cap: (n_cap,) true capacitor status at the end of the previous hour.
        prev_tap: (n_oltc,) true tap positions at the end of the previous hour.
        prev_soc: (n_bat,) true SoC before the hour, fractions.
        battery_set_mw: (n_bat,) battery setpoints the plant holds, MW.
        delivered: per device (env order), whether its command was delivered.
        h: the hour.

    Returns:
        The transition: devices, SoC, voltages (None when the hour did not converge), losses,
        load and the terms of ``R = -F_volt - F_ctrl - F_power`` (a non-converged hour:
        ``-F_ctrl - F_diverge``).
    """
    c, st = case, truth.settings
    cap = [1 if st[x.name] >= 0.5 else 0 for x in c.capacitors]
    tap = [round(st[x.name]) for x in c.oltcs]
    p = [float(st[x.name]) for x in c.batteries]
    soc = [float(x) for x in truth.soc]
    w = weights
    soc_c = soc if w.soc_at == "next" else prev_soc
    soc0 = [b.soc_init for b in c.batteries]
    pmax = [b.p_max_mw for b in c.batteries]
    c_cap, c_reg, c_dis, c_soc = rw.f_ctrl(w, prev_cap, cap, prev_tap, tap, p, pmax, soc_c, soc0)
    losses, load = truth.losses_mw, truth.load_mw
    total = load + losses + sum(-x for x in p if x < 0.0)
    vm = truth.vm_pu.copy() if truth.converged else None
    if vm is None:
        terms = rw.RewardTerms(
            0.0, c_cap, c_reg, c_dis, c_soc, 0.0, rw.f_diverge(w, c.n_bus, HOURS - h)
        )
    else:
        f_volt = rw.f_volt(vm.tolist(), c.spec.vm_min_pu, c.spec.vm_max_pu)
        terms = rw.RewardTerms(f_volt, c_cap, c_reg, c_dis, c_soc, rw.f_power(w, losses, total))
    return Transition(cap, tap, battery_set_mw, p, soc, vm, losses, load, total, terms, delivered)


def day_return(
    case: Case, hours: Sequence[HourTruth], weights: rw.RewardWeights | None = None
) -> float:
    """The episode return of a plant day, from its truth alone (``R``, summed hour by hour).

    What a plant-mode :class:`~gridresponder.env.voltvar.VoltVarEnv` episode returns, scored
    on any plant log (the engine's day, the day without control): the devices start at
    neutral (capacitors off, taps 0, SoC at its initial value) as the plant does, and the day
    ends with its first diverged hour, whose penalty covers the hours left, as the episode
    does.

    Args:
        case: the case.
        hours: the plant's :class:`~gridresponder.plant.HourTruth` records, hour 0 first.
        weights: the reward weights (default :class:`~gridresponder.env.reward.RewardWeights`).
    """
    w = weights or rw.RewardWeights()
    cap, tap = [0] * len(case.capacitors), [0] * len(case.oltcs)
    soc = [b.soc_init for b in case.batteries]
    zero, sent = [0.0] * len(case.batteries), [False] * len(case.devices.names)
    total = 0.0
    for truth in hours:
        t = truth_transition(case, w, truth, cap, tap, soc, zero, sent, truth.hour)
        total += t.terms.reward
        if t.vm_pu is None:
            break
        cap, tap, soc = t.cap_on, t.tap_pos, t.soc
    return total


def read_telemetry(
    link: CommsLink,
    cap: list[int],
    tap: list[int],
    soc: list[float],
    p_mw: list[float],
    dt_s: float,
    soc_nominal: list[float],
) -> tuple[list[int], list[int], list[float]]:
    """Poll every device through ``link``: the (cap, tap, soc) the control centre now holds.

    A value never received (NaN) reads the device's nominal state (off, tap 0, initial SoC).
    """
    if link.fast:
        return list(cap), list(tap), list(soc)
    truth: list[dict[str, float]] = [{"status": float(c)} for c in cap]
    truth += [{"tap_pos": float(x)} for x in tap]
    truth += [{"soc": s, "p_mw": x} for s, x in zip(soc, p_mw, strict=True)]
    got: list[Mapping[str, float]] = list(link.poll(truth, dt_s))
    nc, no = len(cap), len(tap)

    def val(k: int, point: str, nominal: float) -> float:
        v = float(got[k].get(point, math.nan))
        return nominal if not math.isfinite(v) else v

    s_cap = [int(round(val(k, "status", 0.0))) for k in range(nc)]
    s_tap = [int(round(val(nc + k, "tap_pos", 0.0))) for k in range(no)]
    s_soc = [val(nc + no + k, "soc", s0) for k, s0 in enumerate(soc_nominal)]
    return s_cap, s_tap, s_soc


def build_observation(
    vm_pu: npt.NDArray[np.float64] | None,
    n_bus: int,
    cap: list[int],
    tap: list[int],
    tap_norm: list[tuple[int, int]],
    soc: list[float],
    hour_frac: float,
    link: CommsLink | None,
    closed: npt.NDArray[np.float64] | None = None,
) -> npt.NDArray[np.float32]:
    """The float32 observation vector (layout in :mod:`gridresponder.cases.layout`).

    The arithmetic is :func:`~gridresponder.cases.layout.observation_vector`'s (the one the
    control centre's :meth:`~gridresponder.cases.layout.ObservationLayout.build` uses).

    Args:
        vm_pu: (n_bus,) voltages, p.u., or None when diverged (reads 0.8 everywhere).
        n_bus: number of buses.
        cap: (n_cap,) capacitor status seen.
        tap: (n_oltc,) tap positions seen.
        tap_norm: (n_oltc,) ``(tap_min, tap_max - tap_min)`` per OLTC.
        soc: (n_bat,) SoC seen.
        hour_frac: hour the next action controls / 24.
        link: the comms link when its blocks are observed, else None.
        closed: (n_branch,) the topology block when observed, else None.

    Returns:
        The (size,) float32 observation.
    """
    comms = None if link is None else (link.reachable, link.rtt_ms, link.age_s)
    return observation_vector(vm_pu, n_bus, cap, tap, tap_norm, soc, hour_frac, comms, closed)
