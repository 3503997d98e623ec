"""The control centre's decisions, made and checked on its own grid model.

:class:`GreedyPlanner` is the engine's fallback policy (no per-case trained policy is shipped
yet): a coordinate search over the reachable devices' settings that minimises the predicted
band excess first (aiming a small margin inside the band), then losses, with small switching
and battery-use costs, every candidate predicted by
:class:`~gridresponder.respond.model.GridModel` at the hour's *estimated* operating point.
Battery set-points are limited to what the reported SoC allows for one hour.
Its changes become the hour's plan in :mod:`gridresponder.respond.proposal`.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gridresponder.band import band_excess_pu as excess_between
from gridresponder.cases import Case
from gridresponder.cases.battery import BatteryLimits, feasible_range_mw
from gridresponder.respond.estimate_types import DeviceSettings
from gridresponder.respond.model import GridModel
from gridresponder.respond.reading import settings_of, with_settings

#: Battery power levels the planner tries: ``(k / 8 - 1) · p_max_mw`` for k = 0..16.
_BATTERY_LEVELS = 17


@dataclass(frozen=True, slots=True)
class PlanCosts:
    """Weights of the planner's objective (per hour).

    Attributes:
        excess_per_pu: per p.u. of summed band excess over the buses.
        margin_pu: the planner aims ``margin_pu`` inside the band: the estimate it plans on is
            noisy (σ of a few mpu), and a plan that lands exactly on the limit lands outside
            it about half the time.
        margin_excess_per_pu: per p.u. of summed excess over the narrowed band.
        loss_ratio: per unit of losses / load.
        tap_step: per tap step moved.
        cap_switch: per capacitor switched.
        battery_use: per unit of |P| / p_max of each battery.
        diverged: cost of a candidate whose power flow diverges.
    """

    excess_per_pu: float = 100.0
    margin_pu: float = 0.003
    margin_excess_per_pu: float = 10.0
    loss_ratio: float = 1.0
    tap_step: float = 2e-4
    cap_switch: float = 1e-3
    battery_use: float = 2e-3
    diverged: float = 1e6


def band_excess_pu(case: Case, vm_pu: npt.NDArray[np.float64]) -> float:
    """Summed per-unit excess outside the case's voltage band (a non-finite voltage: 1 pu)."""
    vm = np.asarray(vm_pu, dtype=float)
    bad = ~np.isfinite(vm)
    return case.spec.band.excess_pu(vm[~bad]) + float(np.count_nonzero(bad))


def band_violations(case: Case, vm_pu: npt.NDArray[np.float64]) -> int:
    """Buses outside the case's voltage band."""
    return case.spec.band.violations(vm_pu, nan_violates=True)


class GreedyPlanner:
    """Coordinate search on the control centre's model (see the module docstring).

    Args:
        case: the case.
        model: the control centre's grid model (operating point already set for the hour).
        costs: objective weights.
        sweeps: most sweeps over the devices (stops at a fixed point).
    """

    name = "greedy"

    def __init__(
        self, case: Case, model: GridModel, costs: PlanCosts | None = None, sweeps: int = 3
    ) -> None:
        self.case = case
        self.model = model
        self.costs = costs or PlanCosts()
        self.sweeps = sweeps
        self.n_evals = 0

    def cost(self, current: DeviceSettings, cand: DeviceSettings) -> float:
        """The objective of ``cand`` (lower is better)."""
        self.n_evals += 1
        p = self.model.predict(cand)
        w = self.costs
        if not p.converged:
            return w.diverged
        j = w.excess_per_pu * band_excess_pu(self.case, p.vm_pu)
        lo, hi = self.case.spec.vm_min_pu + w.margin_pu, self.case.spec.vm_max_pu - w.margin_pu
        j += w.margin_excess_per_pu * excess_between(p.vm_pu, lo, hi)
        j += w.loss_ratio * p.losses_mw / max(p.load_mw, 1e-9)
        j += w.tap_step * sum(
            abs(a - b) for a, b in zip(cand.tap_pos, current.tap_pos, strict=True)
        )
        j += w.cap_switch * sum(a != b for a, b in zip(cand.cap_on, current.cap_on, strict=True))
        j += w.battery_use * sum(
            abs(pw) / b.p_max_mw
            for pw, b in zip(cand.battery_p_mw, self.case.batteries, strict=True)
        )
        return j

    def _choices(self, name: str, limits: Mapping[str, tuple[float, float]]) -> list[float]:
        c = self.case
        kind = c.devices.kind_of(name)
        if kind == "capacitor":
            return [0.0, 1.0]
        if kind == "oltc":
            o = c.oltcs[c.devices.index_of(name)]
            return [float(t) for t in range(o.tap_min, o.tap_max + 1)]
        b = c.batteries[c.devices.index_of(name)]
        lo, hi = limits[name]
        levels = {0.0, lo, hi}
        for k in range(_BATTERY_LEVELS):
            v = (k / ((_BATTERY_LEVELS - 1) / 2) - 1.0) * b.p_max_mw
            if lo - 1e-9 <= v <= hi + 1e-9:
                levels.add(v)
        return sorted(levels)

    def battery_limits(self, soc: tuple[float, ...]) -> dict[str, tuple[float, float]]:
        """Battery → (lowest, highest) set-point, MW, the reported SoC allows for one hour."""
        return {
            b.name: feasible_range_mw(BatteryLimits.of(b), s)
            for b, s in zip(self.case.batteries, soc, strict=True)
        }

    def plan(
        self,
        current: DeviceSettings,
        soc: tuple[float, ...],
        free: Collection[str],
        start: DeviceSettings | None = None,
    ) -> dict[str, float]:
        """New settings (device → value) for the ``free`` devices that improve the objective.

        Args:
            current: the settings the devices report now.
            soc: (n_bat,) reported state of charge.
            free: devices the planner may move (reachable, and in RID's acting set if used).
            start: where the search starts (e.g. a trained policy's proposal; its settings
                of devices not in ``free`` are ignored); default ``current``.

        Returns:
            Only the devices whose setting differs from ``current``.
        """
        c = self.case
        lim = self.battery_limits(soc)
        base = settings_of(c, current)
        best: dict[str, float] = {}
        if start is not None:
            begin = settings_of(c, start)
            best = {n: begin[n] for n in free if not math.isclose(begin[n], base[n], abs_tol=1e-9)}
        for name in free:  # a battery outside its SoC window is first brought inside it
            if name in lim:
                lo, hi = lim[name]
                was = best.get(name, base[name])
                v = min(max(was, lo), hi)
                if v != was:
                    best[name] = v
        best_j = self.cost(current, with_settings(c, current, best))
        order = [n for n in c.devices.names if n in set(free)]
        for _ in range(self.sweeps):
            improved = False
            for name in order:
                for v in self._choices(name, lim):
                    if v == best.get(name, base[name]):
                        continue
                    trial = {**best, name: v}
                    j = self.cost(current, with_settings(c, current, trial))
                    if j < best_j - 1e-12:
                        best, best_j, improved = trial, j, True
            if not improved:
                break
        return {n: v for n, v in best.items() if not math.isclose(v, base[n], abs_tol=1e-9)}
