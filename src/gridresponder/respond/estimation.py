"""The control centre's state estimator: pandapower WLS on DNP3 telemetry, with bad-data removal.

The control centre never reads the true state: it estimates it from telemetry (noisy, stale
under a DoS, possibly falsified) on its own copy of the case's network, into which each call
writes the device states it *believes* (:class:`DeviceSettings`) and the branches its breaker
telemetry reports open. Choices:

* Bus ``p`` / ``q`` and estimated injections are generator convention (generation − load);
  network shunts (capacitors, reactors) are in the admittance model, not in an injection.
  Branch ``p`` / ``q`` enter the branch at ``side`` ("from" = line from_bus / trafo hv_bus).
  Angles are degrees, slack reference.
* Not used, silently: NaN values (stale, never received), flows on branches taken as open,
  measurements on buses cut off from the slack by them.
* Zero-injection buses (no load, generator, static generator, battery, slack, and no bus P/Q
  measurement) get pandapower's virtual P = Q = 0 measurements (σ = 0.001 pu of the base, 0.1
  MW on 100 MVA): model knowledge, counted in J(x) and the dof, never flagged.
* Bad data: while J(x) = Σ (r_i / σ_i)² exceeds the chi-squared critical value (dof = m − n,
  n = 2·buses − 1), the measurement with the largest normalized residual |r_i| / √Ω_ii
  (Ω = R − H G⁻¹ Hᵀ) is removed if above ``lnr_threshold`` and the state re-estimated, at most
  ``max_removals`` times. A critical measurement (Ω_ii ≈ 0) gets r_N = 0; a removal that
  leaves the set unobservable is undone and ends the loop.
* Non-convergence (unobservable, singular gain, iteration cap) is ``converged=False`` with
  NaN arrays, never an exception.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from typing import Any, Literal, get_args

import numpy as np
import numpy.typing as npt
import pandas as pd
from pandapower.estimation.algorithm.base import WLSAlgorithm
from pandapower.estimation.ppc_conversion import pp2eppci
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.stats import chi2 as chi2_dist

from gridresponder.cases import Case
from gridresponder.errors import InputError
from gridresponder.respond.hat_diagonal import hat_diagonal

logger = logging.getLogger(__name__)

MeasurementKind = Literal["v", "va", "p", "q"]
ElementType = Literal["bus", "line", "trafo"]
BranchSide = Literal["from", "to"]

_PP_SIDE = {"line": {"from": "from", "to": "to"}, "trafo": {"from": "hv", "to": "lv"}}
_INJECTORS = ("load", "gen", "sgen", "storage", "ext_grid", "ward", "xward", "motor")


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


@dataclass(frozen=True, slots=True)
class _Solve:
    """One converged WLS run: per-bus results and the per-row residual statistics."""

    v_pu: npt.NDArray[np.complex128]  # (n_bus,) complex voltages, NaN off the slack's island
    s_mva: npt.NDArray[np.complex128]  # (n_bus,) injections, generator convention
    rows: npt.NDArray[np.int64]  # (m,) input position per row, -1 for a virtual measurement
    rn: npt.NDArray[np.float64]  # (m,) normalized residuals
    chi2: float
    threshold: float
    iterations: int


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


class StateEstimator:
    """WLS state estimation of one case on the control centre's own copy of its network.

    Args:
        case: the augmented case (its spec-built network is the model; the scenario never is).
        lnr_threshold: largest-normalized-residual threshold above which a measurement is bad.
        max_removals: at most this many measurements are removed per estimate.
        confidence: probability level of the chi-squared test.
        tolerance: WLS stop criterion on the state update (pu, rad).
        max_iterations: WLS iteration cap.

    Raises:
        InputError: a non-positive threshold, a negative ``max_removals``, a confidence
            outside (0, 1).
    """

    def __init__(
        self,
        case: Case,
        *,
        lnr_threshold: float = 3.0,
        max_removals: int = 5,
        confidence: float = 0.99,
        tolerance: float = 1e-7,
        max_iterations: int = 50,
    ) -> None:
        if not lnr_threshold > 0 or max_removals < 0 or not 0 < confidence < 1:
            msg = "estimator: need lnr_threshold > 0, max_removals >= 0, 0 < confidence < 1"
            raise InputError(msg)
        self.case = case
        self.lnr_threshold, self.max_removals = lnr_threshold, max_removals
        self.confidence, self.tolerance, self.max_iterations = confidence, tolerance, max_iterations
        self._net = net = case.copy_net()
        self._bus_index = np.asarray(net.bus.index, dtype=np.int64)
        self._bus_pos = {int(b): k for k, b in enumerate(self._bus_index)}
        on = {t: net[t].in_service.to_numpy(dtype=bool) for t in _INJECTORS}
        self._injecting = frozenset(int(b) for t in _INJECTORS for b in net[t].bus[on[t]])
        self._slack_buses = net.ext_grid.bus[net.ext_grid.in_service.astype(bool)].astype(int)
        self._base_in = {k: case.net[k].in_service.to_numpy(dtype=bool) for k in ("line", "trafo")}
        self._ends = {
            "line": (net.line.from_bus.to_numpy(dtype=int), net.line.to_bus.to_numpy(dtype=int)),
            "trafo": (net.trafo.hv_bus.to_numpy(dtype=int), net.trafo.lv_bus.to_numpy(dtype=int)),
        }

    def estimate(
        self,
        measurements: Sequence[Measurement],
        settings: DeviceSettings,
        open_branches: Collection[tuple[str, int]] = (),
    ) -> StateEstimate:
        """Estimate the state from ``measurements`` under ``settings`` and the open branches.

        Args:
            measurements: the telemetry (NaN values are not used; see the module docstring).
            settings: the device states the control centre believes in (they set the model's
                taps and capacitors, i.e. its admittances, and its battery P/Q).
            open_branches: ``("line" | "trafo", pandapower index)`` reported open by breakers.

        Returns:
            The estimate; ``converged=False`` (NaN arrays) when it could not be computed.

        Raises:
            InputError: invalid settings, an unknown element, a duplicated measurement.
        """
        check_settings(self.case, settings)
        opened = check_branches(self.case, open_branches)
        energized = self._apply(settings, opened)
        df = self._frame(measurements)
        usable = [i for i, m in enumerate(measurements) if self._usable(m, opened, energized)]
        flagged: list[int] = []
        sol = self._solve(df.loc[usable], energized)
        if sol is None:
            return self._result(None, opened, len(usable), ())
        for _ in range(self.max_removals):
            if sol.chi2 <= sol.threshold:
                break
            real = sol.rows >= 0
            worst = int(np.argmax(np.where(real, sol.rn, -1.0)))
            if not real[worst] or sol.rn[worst] <= self.lnr_threshold:
                break
            bad = int(sol.rows[worst])
            retry = self._solve(df.loc[[i for i in usable if i != bad]], energized)
            if retry is None:
                logger.warning(
                    "removing %s leaves the system unobservable", measurements[bad].label
                )
                break
            logger.info("bad data: %s (r_N = %.1f)", measurements[bad].label, sol.rn[worst])
            usable.remove(bad)
            flagged.append(bad)
            sol = retry
        return self._result(sol, opened, len(usable), tuple(measurements[i].label for i in flagged))

    # -- model and measurement table ------------------------------------------------------
    def _apply(self, settings: DeviceSettings, opened: frozenset[tuple[str, int]]) -> set[int]:
        """Write ``settings`` and the topology into the model; return the energized buses."""
        net, case = self._net, self.case
        for o, pos in zip(case.oltcs, settings.tap_pos, strict=True):
            net.trafo.at[o.trafo_index, "tap_pos"] = int(pos)
        for c, on in zip(case.capacitors, settings.cap_on, strict=True):
            net.shunt.at[c.shunt_index, "in_service"] = bool(on)
        for b, p, q in zip(
            case.batteries, settings.battery_p_mw, settings.battery_q_mvar, strict=True
        ):
            net.storage.at[b.storage_index, "p_mw"] = -float(p)
            net.storage.at[b.storage_index, "q_mvar"] = -float(q)
        rows: list[int] = []
        cols: list[int] = []
        for kind in ("line", "trafo"):
            on = self._base_in[kind].copy()
            for k, idx in opened:
                if k == kind:
                    on[net[kind].index.get_loc(idx)] = False
            net[kind]["in_service"] = on
            rows += self._ends[kind][0][on].tolist()
            cols += self._ends[kind][1][on].tolist()
        n = len(self._bus_index)
        ij = ([self._bus_pos[b] for b in rows], [self._bus_pos[b] for b in cols])
        graph = coo_matrix((np.ones(len(rows)), ij), shape=(n, n))
        _, comp = connected_components(graph, directed=False)
        live = {int(comp[self._bus_pos[int(b)]]) for b in self._slack_buses}
        return {int(b) for b, c in zip(self._bus_index, comp, strict=True) if int(c) in live}

    def _frame(self, measurements: Sequence[Measurement]) -> pd.DataFrame:
        """The measurements as pandapower's measurement table (index = input position)."""
        seen: dict[tuple[str, str, int, str | None], str] = {}
        rows = []
        for m in measurements:
            if int(m.element) not in self._net[m.element_type].index:
                raise InputError(f"{m.label}: no {m.element_type} with index {m.element}")
            key = (m.kind, m.element_type, int(m.element), m.side)
            if key in seen:
                raise InputError(f"duplicate measurement: '{m.label}' repeats '{seen[key]}'")
            seen[key] = m.label
            bus = m.element_type == "bus"
            # pandapower takes bus P/Q in load convention
            value = -m.value if bus and m.kind in ("p", "q") else m.value
            side = None if m.side is None else _PP_SIDE[m.element_type][m.side]
            rows.append((m.label, m.kind, m.element_type, int(m.element), value, m.std_dev, side))
        columns = ["name", "measurement_type", "element_type", "element", "value", "std_dev"]
        df = pd.DataFrame(rows, columns=[*columns, "side"])
        df["element"] = df["element"].astype(np.uint32)
        return df

    def _usable(
        self, m: Measurement, opened: frozenset[tuple[str, int]], energized: set[int]
    ) -> bool:
        if np.isnan(m.value) or (m.element_type, int(m.element)) in opened:
            return False
        if m.element_type == "bus":
            return int(m.element) in energized
        k = self._net[m.element_type].index.get_loc(int(m.element))
        return int(self._ends[m.element_type][0][k]) in energized

    # -- one WLS run ----------------------------------------------------------------------
    def _solve(self, meas: pd.DataFrame, energized: set[int]) -> _Solve | None:
        """Run pandapower's WLS on ``meas``; None when it fails (unobservable, diverged)."""
        if meas.empty:
            return None
        net = self._net
        net.measurement = meas
        bus_meas = meas[(meas.element_type == "bus") & meas.measurement_type.isin(["p", "q"])]
        zero = sorted(energized - self._injecting - set(bus_meas.element.astype(int).tolist()))
        solver = WLSAlgorithm(self.tolerance, self.max_iterations, logger)
        v_start, delta_start = self._start(meas)
        try:
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore")
                _, _, eppci = pp2eppci(
                    net, v_start, delta_start, zero_injection=zero, algorithm="wls"
                )
                eppci = solver.estimate(eppci)
        except (UserWarning, ValueError, IndexError, np.linalg.LinAlgError) as exc:
            logger.debug("state estimation failed: %s", exc)
            return None
        if not solver.successful or eppci is False or not np.all(np.isfinite(eppci.V)):
            return None
        return self._statistics(solver, eppci)

    def _start(self, meas: pd.DataFrame) -> tuple[pd.Series, pd.Series]:
        """The WLS start: each bus at its own |V| and angle readings, the rest at their mean.

        A start from this hour's readings takes about half the iterations of a flat start, and
        depends on nothing but the hour's telemetry, so a resumed engine estimates exactly as
        an uninterrupted one.
        """
        index = self._net.bus.index
        out = []
        for kind, flat in (("v", 1.0), ("va", 0.0)):
            rows = meas[meas.measurement_type == kind]
            read = rows.groupby("element").value.mean()
            fill = float(read.mean()) if len(read) else flat
            start = pd.Series(fill, index=index, dtype=float)
            start.loc[read.index.astype(int)] = read.to_numpy(dtype=float)
            out.append(start)
        return out[0], out[1]

    def _statistics(self, solver: WLSAlgorithm, e: Any) -> _Solve | None:
        """Residuals, chi-squared and normalized residuals of a converged run."""
        v = np.asarray(e.V)
        z = np.asarray(e.z, dtype=float)
        sigma = np.asarray(e.r_cov, dtype=float)
        n_state = len(e.E)
        ybus = e["internal"]["Ybus"]
        base_mva = float(e["baseMVA"])
        r = z - np.asarray(solver.hx, dtype=float).ravel()
        w = 1.0 / sigma**2
        try:
            omega = 1.0 / w - hat_diagonal(csr_matrix(solver.H, dtype=float), w)
        except np.linalg.LinAlgError:  # not positive definite: no statistics
            return None
        ok = omega > 1e-9 / w
        rn = np.where(ok, np.abs(r) / np.sqrt(np.where(ok, omega, 1.0)), 0.0)
        dof = len(z) - n_state
        threshold = float(chi2_dist.ppf(self.confidence, dof)) if dof > 0 else float("inf")
        # pandapower exposes its pd->ppc bus lookup only as a private attribute
        lookups = self._net._pd2ppc_lookups  # noqa: SLF001
        lookup = np.asarray(lookups["bus"], dtype=np.int64)[self._bus_index]
        inside = (lookup >= 0) & (lookup < len(v))
        vb, sb = np.full((2, len(self._bus_index)), np.nan + 0j)
        vb[inside] = v[lookup[inside]]
        sb[inside] = (v * np.conj(ybus @ v) * base_mva)[lookup[inside]]
        pp_rows = np.asarray(e.pp_meas_indices, dtype=np.int64)
        chi2 = float(np.sum(w * r**2))
        return _Solve(vb, sb, pp_rows, rn, chi2, threshold, int(solver.iterations or 0))

    # -- results --------------------------------------------------------------------------
    def _result(
        self,
        sol: _Solve | None,
        opened: frozenset[tuple[str, int]],
        n_used: int,
        flagged: tuple[str, ...],
    ) -> StateEstimate:
        nan = float("nan")
        if sol is None:
            v = np.full(len(self._bus_index), np.nan)
            return StateEstimate(
                False, v, v.copy(), v.copy(), v.copy(), opened, n_used, nan, nan, (), flagged,
                nan, nan,
            )  # fmt: skip
        real = sol.rows >= 0
        rn = tuple(float(x) for x in sol.rn[real][np.argsort(sol.rows[real], kind="stable")])
        return StateEstimate(
            True, np.abs(sol.v_pu), np.degrees(np.angle(sol.v_pu)), sol.s_mva.real.copy(),
            sol.s_mva.imag.copy(), opened, int(real.sum()),
            sol.chi2, sol.threshold, rn, flagged, float(np.median(rn)) if rn else nan,
            max(rn) if rn else nan, int((~real).sum()), sol.iterations,
        )  # fmt: skip
