"""What the plant's outstations measure: every served point as one flat vector.

:class:`FieldMeasurements` lays every analog and binary input of a :class:`ScadaSpec` out in
one array (spec order, then the kind's points), gathers the true values from a power-flow
result and the device state in one indexing operation, adds seeded Gaussian noise, applies the
deadbands (a reported value moves only when the new measurement differs from it by more than
the deadband), adds the hour's measurement-injection offsets to the reported bus voltages and
writes the result into the outstation databases.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case
from gridresponder.cases.scada import ScadaSpec, branch_names
from gridresponder.cyber.outstation import Outstation
from gridresponder.cyber.points import KIND_POINTS
from gridresponder.grid import PowerFlowResult, Setpoints
from gridresponder.plant.records import MeasurementNoise

#: Source blocks of the gather vector, in order.
_BLOCKS = ("vm", "va", "p", "q", "closed", "cap_on", "cap_q", "tap", "bat_p", "bat_q", "soc")


class FieldMeasurements:
    """The flat measurement vector of a case's SCADA spec.

    Args:
        case: the case.
        scada: its SCADA spec.
        outstations: the outstations serving the spec (by map name).
        noise: noise and deadbands.
        rng: the only source of noise.
    """

    def __init__(
        self,
        case: Case,
        scada: ScadaSpec,
        outstations: Sequence[Outstation],
        noise: MeasurementNoise,
        rng: np.random.Generator,
    ) -> None:
        self.noise = noise
        self._rng = rng
        nb, nbr = case.n_bus, len(branch_names(case))
        sizes = {
            "vm": nb,
            "va": nb,
            "p": nbr,
            "q": nbr,
            "closed": nbr,
            "cap_on": len(case.capacitors),
            "cap_q": len(case.capacitors),
            "tap": len(case.oltcs),
            "bat_p": len(case.batteries),
            "bat_q": len(case.batteries),
            "soc": len(case.batteries),
        }
        start, acc = {}, 0
        for b in _BLOCKS:
            start[b] = acc
            acc += sizes[b]
        self._n_src = acc
        bus_pos = {int(b): k for k, b in enumerate(case.bus_numbers)}
        self._branch_pos = {(el, idx): k for k, (el, idx, _, _) in enumerate(branch_names(case))}
        self._oltc_branch = np.array(
            [self._branch_pos[("trafo", o.trafo_index)] for o in case.oltcs], dtype=np.int64
        )
        self._cap_bus = np.array([bus_pos[c.bus] for c in case.capacitors], dtype=np.int64)
        self._cap_q = np.array([c.q_mvar for c in case.capacitors], dtype=float)
        n = noise
        sigma_of = {"vm_pu": n.vm_sigma_pu, "va_deg": n.va_sigma_deg}
        band_of = {"vm_pu": n.vm_deadband_pu, "va_deg": n.va_deadband_deg}
        by_name = {o.map.name: o for o in outstations}
        gather: list[int] = []
        sigma: list[float] = []
        band: list[float] = []
        self._targets: list[tuple[Outstation, str, str]] = []
        vm_bus: list[int] = []
        for r in scada.rows:
            ai, bi, _, _ = KIND_POINTS[r.kind]
            for point in (*ai, *bi):
                src = self._source(r.kind, r.element, point, start, bus_pos)
                gather.append(src)
                measured = point in ai and (  # binaries (breaker status) carry no noise
                    r.kind in ("bus", "branch")
                    or (point in ("p_mw", "q_mvar") and r.kind in ("oltc", "capacitor"))
                )
                sigma.append(sigma_of.get(point, n.pq_sigma_mw) if measured else 0.0)
                band.append(band_of.get(point, n.pq_deadband_mw) if measured else 0.0)  # MW: p, q
                self._targets.append((by_name[r.outstation], r.device, point))
                vm_bus.append(r.bus if (r.kind == "bus" and point == "vm_pu") else -1)
        self._gather = np.array(gather, dtype=np.int64)
        self._sigma = np.array(sigma, dtype=float)
        self._band = np.array(band, dtype=float)
        self._vm_bus = np.array(vm_bus, dtype=np.int64)
        self._noisy = bool(np.any(self._sigma > 0))
        #: (n_point,) the values last reported (before measurement-injection offsets).
        self.reported: npt.NDArray[np.float64] = np.full(len(gather), np.nan)
        self.offsets: Mapping[int, float] = {}

    def _source(
        self,
        kind: str,
        element: tuple[str, int],
        point: str,
        start: Mapping[str, int],
        bus_pos: Mapping[int, int],
    ) -> int:
        """Index into the gather vector of ``point`` of the row ``(kind, element)``."""
        el, k = element
        if kind == "bus":
            return start["vm" if point == "vm_pu" else "va"] + bus_pos[k]
        if kind == "branch":
            block = {"p_mw": "p", "q_mvar": "q", "closed": "closed"}[point]
            return start[block] + self._branch_pos[(el, k)]
        if kind == "capacitor":
            return start["cap_on" if point == "status" else "cap_q"] + k
        if kind == "oltc":
            if point == "tap_pos":
                return start["tap"] + k
            return start["p" if point == "p_mw" else "q"] + int(self._oltc_branch[k])
        return start[{"p_mw": "bat_p", "q_mvar": "bat_q", "soc": "soc"}[point]] + k

    def truth(
        self,
        result: PowerFlowResult,
        sp: Setpoints,
        soc: npt.NDArray[np.float64],
        open_branches: frozenset[tuple[str, int]],
    ) -> npt.NDArray[np.float64]:
        """(n_point,) the true value of every served point."""
        vm, va = result.vm_pu, result.va_degree
        closed = np.array([key not in open_branches for key in self._branch_pos], dtype=float)
        cap_on = sp.cap_on.astype(float)
        cap_q = cap_on * self._cap_q * vm[self._cap_bus] ** 2
        src = np.concatenate(
            (
                vm,
                va,
                result.p_from_mw,
                result.q_from_mvar,
                closed,
                cap_on,
                cap_q,
                sp.tap_pos.astype(float),
                sp.battery_p_mw,
                sp.battery_q_mvar,
                soc,
            )
        )
        return np.asarray(src[self._gather], dtype=float)

    def report(self, truth: npt.NDArray[np.float64]) -> None:
        """Measure ``truth`` (noise, deadband, offsets) and write every outstation database."""
        measured = truth
        if self._noisy:
            measured = truth + self._sigma * self._rng.standard_normal(len(truth))
        rep = self.reported
        move = ~(np.abs(measured - rep) <= self._band)  # NaN on either side: report
        rep[move] = measured[move]
        out = rep.copy()
        for bus, off in self.offsets.items():
            out[self._vm_bus == bus] += off
        for (o, device, point), v in zip(self._targets, out.tolist(), strict=True):
            o.update(device, point, v)
