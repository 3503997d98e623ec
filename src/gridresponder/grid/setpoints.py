"""What the power-flow engine is told to solve: device setpoints, loads and outages."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case
from gridresponder.errors import InputError

#: Element kinds that can be taken out of service.
OUTAGE_ELEMENTS = ("line", "trafo", "gen", "load")


@dataclass(frozen=True, slots=True)
class Setpoints:
    """One operating point to solve. Arrays follow the case's device / pandapower row order.

    Attributes:
        tap_pos: (n_oltc,) int tap positions, each within the OLTC's [tap_min, tap_max].
        cap_on: (n_cap,) bool capacitor switched in.
        battery_p_mw: (n_bat,) battery active power, generator convention (> 0 discharges).
        battery_q_mvar: (n_bat,) battery reactive power, generator convention (> 0 injects).
        load_p_mw: (n_load,) active demand of each ``net.load`` row.
        load_q_mvar: (n_load,) reactive demand of each ``net.load`` row.
        gen_p_mw: (n_gen,) active dispatch of each ``net.gen`` row (the slack balances).
        sgen_p_mw: (n_sgen,) active output of each ``net.sgen`` row (fixed-P units: the
            RTS-24 has 22 of them); empty for a case without static generators.
        outages: ``(element, pandapower index)`` pairs out of service, element in
            :data:`OUTAGE_ELEMENTS`.
    """

    tap_pos: npt.NDArray[np.int64]
    cap_on: npt.NDArray[np.bool_]
    battery_p_mw: npt.NDArray[np.float64]
    battery_q_mvar: npt.NDArray[np.float64]
    load_p_mw: npt.NDArray[np.float64]
    load_q_mvar: npt.NDArray[np.float64]
    gen_p_mw: npt.NDArray[np.float64]
    outages: frozenset[tuple[str, int]] = frozenset()
    sgen_p_mw: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def neutral(cls, case: Case) -> Setpoints:
        """Every device at neutral (capacitors off, taps 0, batteries idle), base loads."""
        net = case.net
        return cls(
            tap_pos=np.zeros(len(case.oltcs), dtype=np.int64),
            cap_on=np.zeros(len(case.capacitors), dtype=bool),
            battery_p_mw=np.zeros(len(case.batteries)),
            battery_q_mvar=np.zeros(len(case.batteries)),
            load_p_mw=net.load.p_mw.to_numpy(dtype=float).copy(),
            load_q_mvar=net.load.q_mvar.to_numpy(dtype=float).copy(),
            gen_p_mw=net.gen.p_mw.to_numpy(dtype=float).copy(),
            sgen_p_mw=net.sgen.p_mw.to_numpy(dtype=float).copy(),
        )

    def with_(self, **changes: object) -> Setpoints:
        """A copy with some fields replaced (``dataclasses.replace``)."""
        return replace(self, **changes)  # type: ignore[arg-type]


def validate_setpoints(case: Case, sp: Setpoints) -> None:
    """Check shapes, tap ranges and outage references against the case.

    Raises:
        InputError: a wrong shape, a tap outside its range, an unknown outage element.
    """
    net = case.net
    shapes = {
        "tap_pos": len(case.oltcs),
        "cap_on": len(case.capacitors),
        "battery_p_mw": len(case.batteries),
        "battery_q_mvar": len(case.batteries),
        "load_p_mw": len(net.load),
        "load_q_mvar": len(net.load),
        "gen_p_mw": len(net.gen),
    }
    if len(sp.sgen_p_mw) or len(net.sgen):
        shapes["sgen_p_mw"] = len(net.sgen)
    for name, n in shapes.items():
        arr = getattr(sp, name)
        if np.shape(arr) != (n,):
            msg = f"setpoints.{name}: expected shape ({n},), got {np.shape(arr)}"
            raise InputError(msg)
    for o, pos in zip(case.oltcs, sp.tap_pos, strict=True):
        if not o.tap_min <= pos <= o.tap_max:
            msg = f"{o.name}: tap position {pos} outside [{o.tap_min}, {o.tap_max}]"
            raise InputError(msg)
    for element, idx in sp.outages:
        if element not in OUTAGE_ELEMENTS:
            msg = (
                f"outage of unknown element kind '{element}' (known: {', '.join(OUTAGE_ELEMENTS)})"
            )
            raise InputError(msg)
        if idx not in net[element].index:
            msg = f"outage: no {element} with index {idx}"
            raise InputError(msg)
