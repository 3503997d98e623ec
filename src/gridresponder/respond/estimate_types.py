"""The state estimator's inputs and output, checked at construction.

Telemetered measurements, the device states the control centre believes in, and the estimate
(computed by :mod:`gridresponder.respond.estimation`).
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case
from gridresponder.errors import InputError

MeasurementKind = Literal["v", "va", "p", "q"]
ElementType = Literal["bus", "line", "trafo"]
BranchSide = Literal["from", "to"]


@dataclass(frozen=True, slots=True)
class Measurement:
    """One telemetered quantity.

    Attributes:
        kind: ``"v"`` |V| in pu, ``"va"`` angle in degrees, ``"p"`` MW, ``"q"`` MVAr.
        element_type: ``"bus"``, ``"line"`` or ``"trafo"`` (``v`` / ``va`` only on a bus).
        element: pandapower index of the bus / line / trafo.
        side: branch end (``"from"`` = line ``from_bus`` / trafo ``hv_bus``); None for a bus.
        value: the reading, in the unit of ``kind``; bus P/Q in generator convention; NaN means
            not available (stale, never received) and the measurement is not used.
        std_dev: its standard deviation, same unit, > 0.
        label: a readable name for alerts, e.g. ``"Bus 7 vm_pu"``, ``"Line 4-5 p_mw"``.

    Raises:
        InputError: unknown kind / element type, a side inconsistent with the element type,
            a non-positive or non-finite ``std_dev``, an infinite ``value``.
    """

    kind: MeasurementKind
    element_type: ElementType
    element: int
    side: BranchSide | None
    value: float
    std_dev: float
    label: str

    def __post_init__(self) -> None:
        bus = self.element_type == "bus"
        for bad, why in (
            (self.kind not in get_args(MeasurementKind), f"unknown measurement kind '{self.kind}'"),
            (self.element_type not in get_args(ElementType), "unknown element type"),
            (bus and self.side is not None, "a bus measurement takes side None"),
            (not bus and self.side not in get_args(BranchSide), "a branch needs side from/to"),
            (self.kind in ("v", "va") and not bus, f"'{self.kind}' is measured on a bus only"),
            (not (np.isfinite(self.std_dev) and self.std_dev > 0), "std_dev must be > 0"),
            (np.isinf(self.value), "infinite value"),
        ):
            if bad:
                raise InputError(f"{self.label}: {why}")


@dataclass(frozen=True, slots=True)
class DeviceSettings:
    """What the control centre believes the devices hold (from telemetry).

    Attributes:
        cap_on: (n_cap,) capacitor switched in, ``case.capacitors`` order.
        tap_pos: (n_oltc,) tap positions, ``case.oltcs`` order.
        battery_p_mw: (n_bat,) active power, generator convention (> 0 discharges).
        battery_q_mvar: (n_bat,) reactive power, generator convention (> 0 injects).
    """

    cap_on: tuple[bool, ...]
    tap_pos: tuple[int, ...]
    battery_p_mw: tuple[float, ...]
    battery_q_mvar: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class StateEstimate:
    """One WLS state estimate. Arrays are in ``case.bus_numbers`` order; NaN if not converged.

    Attributes:
        converged: the estimator met its tolerance on an observable measurement set.
        vm_pu: (n_bus,) voltage magnitudes, pu (NaN at buses cut off from the slack).
        va_degree: (n_bus,) voltage angles, degrees, slack reference.
        bus_p_mw: (n_bus,) estimated net injection (generation − load, batteries included,
            network shunts excluded), MW.
        bus_q_mvar: (n_bus,) the same for reactive power, MVAr.
        out_of_service: ``("line" | "trafo", index)`` branches the model took as open.
        n_measurements: telemetered measurements used in the final estimate.
        chi2: objective J(x) = Σ (r_i / σ_i)² at the final estimate (virtual ones included).
        chi2_threshold: chi-squared critical value (dof = m − n); inf without redundancy.
        normalized_residuals: |r_N| per telemetered measurement used, in input order.
        flagged: labels of measurements detected as bad data and excluded, in removal order.
        median_normalized_residual: median of ``normalized_residuals``.
        max_normalized_residual: max of ``normalized_residuals``.
        n_virtual: zero-injection virtual measurements added by the model.
        iterations: WLS iterations of the final estimate.
    """

    converged: bool
    vm_pu: npt.NDArray[np.float64]
    va_degree: npt.NDArray[np.float64]
    bus_p_mw: npt.NDArray[np.float64]
    bus_q_mvar: npt.NDArray[np.float64]
    out_of_service: frozenset[tuple[str, int]]
    n_measurements: int
    chi2: float
    chi2_threshold: float
    normalized_residuals: tuple[float, ...]
    flagged: tuple[str, ...]
    median_normalized_residual: float
    max_normalized_residual: float
    n_virtual: int = 0
    iterations: int = 0


def check_settings(case: Case, settings: DeviceSettings) -> None:
    """Check ``settings`` against the case's devices.

    Raises:
        InputError: a wrong number of entries, a tap outside its range, a non-finite power.
    """
    n_bat = len(case.batteries)
    sizes = {"cap_on": len(case.capacitors), "tap_pos": len(case.oltcs)}
    for name, n in {**sizes, "battery_p_mw": n_bat, "battery_q_mvar": n_bat}.items():
        if len(getattr(settings, name)) != n:
            msg = f"settings.{name}: expected {n} entries, got {len(getattr(settings, name))}"
            raise InputError(msg)
    for o, pos in zip(case.oltcs, settings.tap_pos, strict=True):
        if not o.tap_min <= pos <= o.tap_max:
            raise InputError(f"{o.name}: tap position {pos} outside [{o.tap_min}, {o.tap_max}]")
    if not np.all(np.isfinite(settings.battery_p_mw + settings.battery_q_mvar)):
        raise InputError("settings: battery P/Q must be finite")


def check_branches(case: Case, branches: Collection[tuple[str, int]]) -> frozenset[tuple[str, int]]:
    """Validate ``("line" | "trafo", pandapower index)`` pairs.

    Raises:
        InputError: an unknown element kind or index.
    """
    out = frozenset((str(k), int(i)) for k, i in branches)
    for kind, idx in out:
        if kind not in ("line", "trafo") or idx not in case.net[kind].index:
            raise InputError(f"open branch ({kind}, {idx}) is not a line or trafo of the case")
    return out
