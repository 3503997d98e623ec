"""Turn a policy's action into recommended commands, each checked by a power flow.

A recommendation is one device command (a capacitor switch, a tap position, a battery
set-point) that differs from the device's current setting. Before it is shown, the engine
predicts its effect with the environment's own one-hour model (:meth:`VoltVarEnv.simulate`:
the same power flow and battery model, no state change): bus voltages, losses and voltage
violations before and after. A command the simulation predicts to *worsen* the voltage
violations (a larger sum of per-unit band excess) — on its own *and* as part of the hour's
set of commands (the set does better without it) — is **held back** and flagged; it is never
applied. A command that only helps together with the others is kept: coordinated control
(two taps moving together, a capacitor with a tap) is the point of the policy.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.respond.events import PredictedEffect, Why

_EPS_PU = 1e-6


@dataclass(frozen=True, slots=True)
class Proposal:
    """One recommended command before it is stored.

    Attributes:
        device: device name.
        value: capacitor 0/1, tap position, or battery set-point in MW.
        description: one line for the operator ("Switch Capacitor 1 on").
        effect: predicted voltages, losses and violations before and after.
        why: the device's RID role and sensitivity.
        held_back: the simulation predicts it worsens violations.
        held_reason: why it was held back ("" when not).
        action: the full env action that applies this command alone.
    """

    device: str
    value: float
    description: str
    effect: PredictedEffect
    why: Why
    held_back: bool
    held_reason: str
    action: npt.NDArray[Any]


def _band_excess(vm: npt.NDArray[np.float64] | None, lo: float, hi: float, n_bus: int) -> float:
    if vm is None:
        return float(n_bus)
    return float(np.sum(np.maximum(vm - hi - _EPS_PU, 0) + np.maximum(lo - _EPS_PU - vm, 0)))


def _violations(vm: npt.NDArray[np.float64] | None, lo: float, hi: float, n_bus: int) -> int:
    if vm is None:
        return n_bus
    return int(np.sum((vm < lo - _EPS_PU) | (vm > hi + _EPS_PU)))


def describe(env: VoltVarEnv, device: str, value: float) -> str:
    """One line an operator reads: ``"Switch Capacitor 1 on"``, ``"Set OLTC 1-4 to tap +3"``."""
    nc, no = len(env.case.capacitors), len(env.case.oltcs)
    k = env.case.devices.names.index(device)
    if k < nc:
        return f"Switch {device} {'on' if value >= 0.5 else 'off'}"
    if k < nc + no:
        return f"Set {device} to tap {int(value):+d}"
    verb = "discharge" if value > 0 else "charge" if value < 0 else "idle"
    return f"Set {device} to {verb} {abs(value):.1f} MW" if value else f"Set {device} idle"


def device_values(env: VoltVarEnv, action: npt.NDArray[Any]) -> dict[str, float]:
    """Device name → commanded value (cap 0/1, tap position, battery MW) of an env action."""
    d = env.layout.decode(action)
    pmax = [b.p_max_mw for b in env.case.batteries]
    values = [float(x) for x in d.cap_on] + [float(x) for x in d.tap_pos]
    values += [f * p for f, p in zip(d.battery_frac, pmax, strict=True)]
    return dict(zip(env.case.devices.names, values, strict=True))


def with_device(
    env: VoltVarEnv, base: npt.NDArray[Any], device: str, value: float
) -> npt.NDArray[Any]:
    """``base`` (an env action) with one device's setting replaced."""
    d = env.layout.decode(base)
    cap, tap, frac = list(d.cap_on), list(d.tap_pos), list(d.battery_frac)
    nc, no = len(cap), len(tap)
    k = env.case.devices.names.index(device)
    if k < nc:
        cap[k] = 1 if value >= 0.5 else 0
    elif k < nc + no:
        tap[k - nc] = int(round(value))
    else:
        pmax = env.case.batteries[k - nc - no].p_max_mw
        frac[k - nc - no] = float(value) / pmax
    return env.layout.encode(cap, tap, frac)


def propose(
    env: VoltVarEnv,
    action: npt.NDArray[Any],
    *,
    acting: frozenset[str] | None,
    roles: Mapping[str, str],
    sensitivity: Mapping[str, float],
) -> list[Proposal]:
    """The commands of ``action`` that change a device, each with its predicted effect.

    Args:
        env: the environment at the hour to control (not modified).
        action: the policy's action.
        acting: devices allowed to act (RID's essential and critical); None: every device.
        roles: device → RID role (``essential``, ``critical``, ``redundant``, ...).
        sensitivity: device → largest |sensitivity| of the device on the monitored states.
    """
    hold = env.hold_action()
    current = device_values(env, hold)
    wanted = device_values(env, action)
    down = env.unreachable_now()
    lo, hi, n_bus = env.case.spec.vm_min_pu, env.case.spec.vm_max_pu, env.case.n_bus
    changes = {
        d: v
        for d, v in wanted.items()
        if abs(v - current[d]) > 1e-9 and d not in down and (acting is None or d in acting)
    }
    if not changes:
        return []
    before = env.simulate(hold)
    vm_b = before.vm_pu
    full = apply_values(env, changes)
    excess_full = _band_excess(env.simulate(full).vm_pu, lo, hi, n_bus)
    out: list[Proposal] = []
    for device, value in changes.items():
        single = with_device(env, hold, device, value)
        after = env.simulate(single)
        vm_a = after.vm_pu
        nan = np.full(n_bus, np.nan)
        effect = PredictedEffect(
            vm_before=tuple(float(v) for v in (vm_b if vm_b is not None else nan)),
            vm_after=tuple(float(v) for v in (vm_a if vm_a is not None else nan)),
            losses_before_mw=float(before.losses_mw),
            losses_after_mw=float(after.losses_mw),
            violations_before=_violations(vm_b, lo, hi, n_bus),
            violations_after=_violations(vm_a, lo, hi, n_bus),
            bus_numbers=tuple(int(b) for b in env.case.bus_numbers),
        )
        alone_worse = _band_excess(vm_a, lo, hi, n_bus) > _band_excess(vm_b, lo, hi, n_bus) + 1e-9
        without = {d: v for d, v in changes.items() if d != device}
        vm_without = env.simulate(apply_values(env, without)).vm_pu
        harmful = excess_full > _band_excess(vm_without, lo, hi, n_bus) + 1e-9
        worse = alone_worse and (harmful or len(changes) == 1)
        reason = (
            "predicted to worsen voltage violations "
            f"({effect.violations_before} → {effect.violations_after} buses outside the band)"
            if worse
            else ""
        )
        out.append(
            Proposal(
                device,
                float(value),
                describe(env, device, value),
                effect,
                Why(roles.get(device, "unranked"), float(sensitivity.get(device, 0.0))),
                worse,
                reason,
                single,
            )
        )
    return out


def apply_values(env: VoltVarEnv, values: Mapping[str, float]) -> npt.NDArray[Any]:
    """The hold action with ``values`` (device → setting) applied on top."""
    action = env.hold_action()
    for device, value in values.items():
        action = with_device(env, action, device, value)
    return action
