"""The hour's plan: the planner's changes as commands, checked as a whole on the engine's model.

:func:`draft_plan` turns the planner's changes into one :class:`~.events.PlanItem` per device
(with the predicted effect of that command alone, for the operator to read) and checks the
plan *as a whole* (:func:`check_plan`): a power flow on the estimated operating point with
every command of the plan applied must converge and must not predict a larger band excess
than doing nothing. A plan that fails is stored ``held`` and never offered. The same check
runs again on whatever the operator approved (less the commands dropped) on the current state
before anything is sent.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from gridresponder.cases import Case
from gridresponder.respond.estimate_types import DeviceSettings
from gridresponder.respond.events import PlanItem, PredictedEffect, Why
from gridresponder.respond.model import GridModel, Prediction
from gridresponder.respond.plan import band_excess_pu, band_violations
from gridresponder.respond.reading import with_settings

#: Slack on the band-excess comparison, p.u. (below the model's numerical noise).
_EXCESS_TOL_PU = 1e-9


@dataclass(frozen=True, slots=True)
class PlanCheck:
    """The verdict of a whole-plan check.

    Attributes:
        ok: the plan may be sent (converges, band excess not worse than doing nothing).
        effect: predicted voltages, losses and violations before and after the whole plan.
        msg: one line for the operator.
    """

    ok: bool
    effect: PredictedEffect
    msg: str


@dataclass(frozen=True, slots=True)
class DraftPlan:
    """The hour's plan before it is stored.

    Attributes:
        items: one command per device that changes.
        check: the whole-plan check.
    """

    items: tuple[PlanItem, ...]
    check: PlanCheck


def describe(case: Case, device: str, value: float) -> str:
    """One line an operator reads: ``"Switch Capacitor 1 on"``, ``"Set OLTC 1-4 to tap +3"``."""
    kind = case.devices.kind_of(device)
    if kind == "capacitor":
        return f"Switch {device} {'on' if value >= 0.5 else 'off'}"
    if kind == "oltc":
        return f"Set {device} to tap {int(value):+d}"
    verb = "discharge" if value > 0 else "charge"
    return f"Set {device} to {verb} {abs(value):.1f} MW" if value else f"Set {device} idle"


def _effect(case: Case, before: Prediction, after: Prediction) -> PredictedEffect:
    nan = np.full(case.n_bus, np.nan)
    vb = before.vm_pu if before.converged else nan
    va = after.vm_pu if after.converged else nan
    return PredictedEffect(
        vm_before=tuple(float(v) for v in vb),
        vm_after=tuple(float(v) for v in va),
        losses_before_mw=float(before.losses_mw),
        losses_after_mw=float(after.losses_mw),
        violations_before=band_violations(case, vb),
        violations_after=band_violations(case, va),
        bus_numbers=tuple(int(b) for b in case.bus_numbers),
    )


def check_plan(
    case: Case, model: GridModel, current: DeviceSettings, commands: Mapping[str, float]
) -> PlanCheck:
    """Check ``commands`` (device → value) as a whole at the model's operating point."""
    before = model.predict(current)
    after = model.predict(with_settings(case, current, commands))
    effect = _effect(case, before, after)
    counts = f"{effect.violations_before} → {effect.violations_after} buses outside the band"
    if not after.converged:
        return PlanCheck(False, effect, "the power flow with this plan does not converge")
    ex_before, ex_after = band_excess_pu(case, before.vm_pu), band_excess_pu(case, after.vm_pu)
    if ex_after > ex_before + _EXCESS_TOL_PU:
        excess = f"summed excess {ex_before:.4f} → {ex_after:.4f} pu"
        return PlanCheck(
            False, effect, f"predicted to worsen the voltage band ({counts}, {excess})"
        )
    losses = f"losses {effect.losses_before_mw:.2f} → {effect.losses_after_mw:.2f} MW"
    return PlanCheck(True, effect, f"check passed: {counts}, {losses}")


def draft_plan(
    case: Case,
    model: GridModel,
    current: DeviceSettings,
    changes: Mapping[str, float],
    *,
    roles: Mapping[str, str],
    sensitivity: Mapping[str, float],
) -> DraftPlan:
    """The hour's plan of ``changes`` (see the module docstring); empty when nothing changes."""
    check = check_plan(case, model, current, changes)
    if not changes:
        return DraftPlan((), check)
    before = model.predict(current)
    items = []
    for device, value in changes.items():
        alone = model.predict(with_settings(case, current, {device: value}))
        why = Why(roles.get(device, "not analysed"), float(sensitivity.get(device, 0.0)))
        items.append(
            PlanItem(
                device,
                float(value),
                describe(case, device, value),
                _effect(case, before, alone),
                why,
            )
        )
    return DraftPlan(tuple(items), check)


__all__ = ["DraftPlan", "PlanCheck", "check_plan", "describe", "draft_plan"]
