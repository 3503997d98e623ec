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
from collections.abc import Collection, Hashable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pandas as pd
from pandapower.estimation.ppc_conversion import ExtendedPPCI
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.stats import chi2 as chi2_dist

from gridresponder.cases import Case
from gridresponder.errors import InputError
from gridresponder.respond.estimate_types import (
    DeviceSettings,
    Measurement,
    StateEstimate,
    check_branches,
    check_settings,
)
from gridresponder.respond.hat_diagonal import hat_diagonal
from gridresponder.respond.wls import SparseWLS
from gridresponder.respond.wls_inputs import WlsInputs

logger = logging.getLogger(__name__)

_PP_SIDE = {"line": {"from": "from", "to": "to"}, "trafo": {"from": "hv", "to": "lv"}}
_INJECTORS = ("load", "gen", "sgen", "storage", "ext_grid", "ward", "xward", "motor")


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


#: one row of pandapower's measurement table: name, type, element type, element, value, σ, side
_Row = tuple[str, str, str, int, float, float, str | None]


def _identity(m: Measurement) -> tuple[str, str, int, str | None, float]:
    """What a measurement is, without its reading (a key of the converted WLS input)."""
    return (m.kind, m.element_type, int(m.element), m.side, m.std_dev)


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
        self._elements = {k: frozenset(net[k].index.astype(int)) for k in ("bus", "line", "trafo")}
        self._from_bus = {
            k: dict(zip(net[k].index.astype(int).tolist(), self._ends[k][0].tolist(), strict=True))
            for k in ("line", "trafo")
        }
        #: pandapower's converted WLS input per measurement structure (its hits and misses)
        self.wls_inputs = WlsInputs()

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
            RuntimeError: pandapower converts readings in a way :class:`WlsInputs` does not
                know (a pandapower version this module was not written for).
        """
        check_settings(self.case, settings)
        opened = check_branches(self.case, open_branches)
        energized = self._apply(settings, opened)
        table, values = self._frame(measurements)
        usable = [i for i, m in enumerate(measurements) if self._usable(m, opened, energized)]
        model = (settings.tap_pos, settings.cap_on, opened)
        flagged: list[int] = []
        sol = self._solve(table, values, usable, measurements, energized, model)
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
            rest = [i for i in usable if i != bad]
            retry = self._solve(table, values, rest, measurements, energized, model)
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

    def _frame(
        self, measurements: Sequence[Measurement]
    ) -> tuple[list[_Row], npt.NDArray[np.float64]]:
        """Each measurement's row of pandapower's measurement table, and (n,) its reading there.

        Raises:
            InputError: an unknown element, a duplicated measurement.
        """
        seen: dict[tuple[str, str, int, str | None], str] = {}
        rows: list[_Row] = []
        for m in measurements:
            if int(m.element) not in self._elements[m.element_type]:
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
        return rows, np.array([r[4] for r in rows], dtype=float)

    def _usable(
        self, m: Measurement, opened: frozenset[tuple[str, int]], energized: set[int]
    ) -> bool:
        if np.isnan(m.value) or (m.element_type, int(m.element)) in opened:
            return False
        if m.element_type == "bus":
            return int(m.element) in energized
        return self._from_bus[m.element_type][int(m.element)] in energized

    # -- one WLS run ----------------------------------------------------------------------
    def _solve(
        self,
        table: list[_Row],
        values: npt.NDArray[np.float64],
        rows: list[int],
        measurements: Sequence[Measurement],
        energized: set[int],
        model: Hashable,
    ) -> _Solve | None:
        """Run pandapower's WLS on the ``rows`` of ``table``; None when it fails.

        ``model`` names the network state :meth:`_apply` wrote (taps, capacitors, open
        branches); with the rows' identities it keys the converted input (``WlsInputs``).
        """
        if not rows:
            return None
        used = [measurements[i] for i in rows]
        metered = {int(m.element) for m in used if m.element_type == "bus" and m.kind in ("p", "q")}
        zero = sorted(energized - self._injecting - metered)
        # the zero-injection buses follow from the model's open branches and the rows used
        structure = (model, tuple((i, _identity(measurements[i])) for i in rows))
        vm_start, va_start = self._start(rows, measurements, values)
        solver = SparseWLS(self.tolerance, self.max_iterations, logger)
        convert = lambda: self._table(table, rows, measurements)  # noqa: E731 (a miss only)
        try:
            wls = self.wls_inputs.get(
                structure, self._net, convert, zero, values, vm_start, va_start
            )
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore")
                eppci = solver.estimate(wls.eppci)
        except (UserWarning, ValueError, IndexError, np.linalg.LinAlgError) as exc:
            logger.debug("state estimation failed: %s", exc)
            return None
        if not solver.successful or eppci is False or not np.all(np.isfinite(eppci.V)):
            return None
        return self._statistics(solver, eppci, wls.bus_lookup)

    @staticmethod
    def _table(
        table: list[_Row], rows: list[int], measurements: Sequence[Measurement]
    ) -> tuple[pd.DataFrame, list[tuple[str, str, int, str | None, float]]]:
        """The ``rows`` as pandapower's measurement table, and each input position's identity."""
        columns = ["name", "measurement_type", "element_type", "element", "value", "std_dev"]
        df = pd.DataFrame([table[i] for i in rows], columns=[*columns, "side"], index=rows)
        df["element"] = df["element"].astype(np.uint32)
        return df, [_identity(m) for m in measurements]

    def _start(
        self, rows: list[int], measurements: Sequence[Measurement], values: npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """The WLS start: each bus at its own |V| and angle readings, the rest at their mean.

        (n_bus,) pu and degrees, ``net.bus.index`` order. A start from this hour's readings
        takes about half the iterations of a flat start, and depends on nothing but the hour's
        telemetry, so a resumed engine estimates exactly as an uninterrupted one.
        """
        out = []
        for kind, flat in (("v", 1.0), ("va", 0.0)):
            at = [i for i in rows if measurements[i].kind == kind]
            read = values[at]
            start = np.full(len(self._bus_index), float(read.mean()) if at else flat)
            start[[self._bus_pos[int(measurements[i].element)] for i in at]] = read
            out.append(start)
        return out[0], out[1]

    def _statistics(
        self, solver: SparseWLS, e: ExtendedPPCI, lookup: npt.NDArray[np.int64]
    ) -> _Solve | None:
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
            omega = 1.0 / w - hat_diagonal(csr_matrix(solver.H), w)
        except np.linalg.LinAlgError:  # not positive definite: no statistics
            return None
        ok = omega > 1e-9 / w
        rn = np.where(ok, np.abs(r) / np.sqrt(np.where(ok, omega, 1.0)), 0.0)
        dof = len(z) - n_state
        threshold = float(chi2_dist.ppf(self.confidence, dof)) if dof > 0 else float("inf")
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
