"""Add Volt-Var devices to any pandapower network from a :class:`~.spec.CaseSpec`.

Modelling choices (written down once, here):

* **Capacitor** → a pandapower ``shunt`` with ``q_mvar = -rating`` (pandapower counts shunt Q
  as consumption), ``step = 1``; "off" is ``in_service = False``. A negative rating is a shunt
  reactor: the same switched shunt, absorbing.
* **OLTC** → the transformer's tap changer on the HV side, ``tap_step_percent = step`` and
  positions ``-(n // 2) … n // 2``. The case's own ratio is folded into ``vn_hv_kv`` so that
  position 0 is exactly the original operating ratio (ieee24: 1.03 / 1.02).
  ``convert_line`` replaces a line by a transformer with the same series impedance, no
  magnetizing branch, and ``sn_mva`` equal to the line's thermal rating.
* **Battery** → a pandapower ``storage`` (load convention: ``p_mw > 0`` charges). GridResponder
  speaks generator convention everywhere else (``p_mw > 0`` discharges into the grid).
* **Removed generator** → ``in_service = False`` (the bus becomes a PQ bus).
* **Capacitive magnetizing branch** (a transformer with ``i0_percent < 0``: MATPOWER's charging
  of a line between voltage levels, which pandapower converts to a transformer; case118 has
  four) → two shunts of half its charging each, one at each end (the π model), and
  ``i0_percent = 0``. pandapower's power flow drops the sign of ``i0`` (it would model the
  charging as inductive) while lightsim2grid keeps it: 0.014 pu apart at case118's bus 81.
  Explicit shunts mean one grid for both. The shunts stay when the transformer is out.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandapower as pp
import pandapower.networks as pn

from gridresponder.cases.spec import CaseSpec
from gridresponder.errors import InputError


@dataclass(frozen=True, slots=True)
class Capacitor:
    """A placed switched shunt: ``shunt_index`` is its row in ``net.shunt``.

    ``q_mvar``: injected when on at 1 p.u., MVAr (> 0 a capacitor, < 0 a reactor).
    """

    name: str
    bus: int
    q_mvar: float
    shunt_index: int


@dataclass(frozen=True, slots=True)
class Oltc:
    """A placed tap changer: ``trafo_index`` is its row in ``net.trafo``."""

    name: str
    hv_bus: int
    lv_bus: int
    trafo_index: int
    tap_min: int
    tap_max: int
    step_percent: float

    @property
    def positions(self) -> int:
        """Number of tap positions (33 for ±16)."""
        return self.tap_max - self.tap_min + 1


@dataclass(frozen=True, slots=True)
class Battery:
    """A placed battery: ``storage_index`` is its row in ``net.storage``."""

    name: str
    bus: int
    storage_index: int
    p_max_mw: float
    e_max_mwh: float
    q_max_mvar: float
    soc_min: float
    soc_max: float
    soc_init: float
    efficiency: float


DeviceKind = Literal["capacitor", "oltc", "battery"]
"""The three kinds of controllable device, in the order :class:`Devices` lists them."""


@dataclass(frozen=True, slots=True)
class Devices:
    """Every controllable device added by an augmentation, in spec order."""

    capacitors: tuple[Capacitor, ...]
    oltcs: tuple[Oltc, ...]
    batteries: tuple[Battery, ...]

    @property
    def names(self) -> tuple[str, ...]:
        """All device names: capacitors, then OLTCs, then batteries."""
        return (
            tuple(c.name for c in self.capacitors)
            + tuple(o.name for o in self.oltcs)
            + tuple(b.name for b in self.batteries)
        )

    def _check(self, name: str) -> None:
        if name not in self.names:
            msg = f"unknown device '{name}' (devices: {', '.join(self.names)})"
            raise InputError(msg)

    def kind_of(self, name: str) -> DeviceKind:
        """The kind of the device called ``name``.

        Args:
            name: a device name, e.g. ``"Battery 1"``.

        Returns:
            ``"capacitor"``, ``"oltc"`` or ``"battery"``.

        Raises:
            InputError: no device has that name.
        """
        self._check(name)
        if any(c.name == name for c in self.capacitors):
            return "capacitor"
        if any(o.name == name for o in self.oltcs):
            return "oltc"
        return "battery"

    def index_of(self, name: str) -> int:
        """Index of the device called ``name`` within its kind (0 = the first of that kind).

        Raises:
            InputError: no device has that name.
        """
        kind = self.kind_of(name)
        return self.names_of(kind).index(name)

    def position(self, name: str) -> int:
        """Flat index of the device called ``name`` in :attr:`names`.

        Raises:
            InputError: no device has that name.
        """
        self._check(name)
        return self.names.index(name)

    def names_of(self, kind: DeviceKind) -> tuple[str, ...]:
        """Names of the devices of one kind, in spec order.

        Raises:
            InputError: ``kind`` is not one of the three device kinds.
        """
        if kind == "capacitor":
            return tuple(c.name for c in self.capacitors)
        if kind == "oltc":
            return tuple(o.name for o in self.oltcs)
        if kind == "battery":
            return tuple(b.name for b in self.batteries)
        msg = f"unknown device kind '{kind}' (kinds: capacitor, oltc, battery)"
        raise InputError(msg)

    def kind_at(self, position: int) -> tuple[DeviceKind, int]:
        """Kind and index within that kind of the device at flat ``position`` in :attr:`names`.

        Raises:
            InputError: ``position`` is outside ``0 .. len(names) - 1``.
        """
        nc, no = len(self.capacitors), len(self.oltcs)
        n = nc + no + len(self.batteries)
        if not 0 <= position < n:
            msg = f"device position {position} out of range 0..{n - 1}"
            raise InputError(msg)
        if position < nc:
            return "capacitor", position
        if position < nc + no:
            return "oltc", position - nc
        return "battery", position - nc - no


def base_network(name: str) -> pp.pandapowerNet:
    """A fresh copy of ``pandapower.networks.<name>()``.

    Raises:
        InputError: no such pandapower network.
    """
    fn = getattr(pn, name, None)
    if not callable(fn) or not name.startswith("case"):
        msg = f"unknown pandapower base network '{name}'"
        raise InputError(msg)
    return fn()


def _bus_index(net: pp.pandapowerNet, bus: int, what: str) -> int:
    idx = bus - 1
    if bus < 1 or idx not in net.bus.index:
        msg = f"{what}: bus {bus} does not exist (the case has buses 1..{len(net.bus)})"
        raise InputError(msg)
    return idx


def _convert_line(net: pp.pandapowerNet, hv: int, lv: int, name: str) -> int:
    line = net.line
    mask = ((line.from_bus == hv) & (line.to_bus == lv)) | (
        (line.from_bus == lv) & (line.to_bus == hv)
    )
    rows = line.index[mask & line.in_service]
    if len(rows) != 1:
        msg = f"{name}: expected one line between buses {hv + 1} and {lv + 1}, found {len(rows)}"
        raise InputError(msg)
    row = line.loc[rows[0]]
    vn_kv = float(net.bus.vn_kv.at[hv])
    z_base_ohm = vn_kv**2 / net.sn_mva
    r_pu = row.r_ohm_per_km * row.length_km / z_base_ohm / row.parallel
    x_pu = row.x_ohm_per_km * row.length_km / z_base_ohm / row.parallel
    sn_mva = float(np.sqrt(3) * vn_kv * row.max_i_ka * row.parallel)
    scale = sn_mva / net.sn_mva
    vk = 100 * float(np.hypot(r_pu, x_pu)) * scale
    vkr = 100 * float(r_pu) * scale
    net.line.drop(index=rows[0], inplace=True)
    return int(
        pp.create_transformer_from_parameters(
            net,
            hv_bus=hv,
            lv_bus=lv,
            sn_mva=sn_mva,
            vn_hv_kv=vn_kv,
            vn_lv_kv=float(net.bus.vn_kv.at[lv]),
            vkr_percent=vkr,
            vk_percent=vk,
            pfe_kw=0.0,
            i0_percent=0.0,
            name=name,
        )
    )


def _find_trafo(net: pp.pandapowerNet, hv: int, lv: int, name: str) -> int:
    t = net.trafo
    rows = t.index[((t.hv_bus == hv) & (t.lv_bus == lv)) | ((t.hv_bus == lv) & (t.lv_bus == hv))]
    if len(rows) != 1:
        msg = (
            f"{name}: expected one transformer between buses {hv + 1} and {lv + 1}, "
            f"found {len(rows)}"
        )
        raise InputError(msg)
    return int(rows[0])


def _split_capacitive_magnetizing(net: pp.pandapowerNet) -> None:
    """Replace every negative-``i0_percent`` magnetizing branch by two bus shunts (in place)."""
    t = net.trafo
    for i in t.index[t.i0_percent.to_numpy(dtype=float) < 0]:
        sn = float(t.at[i, "sn_mva"]) * float(t.at[i, "parallel"])
        p_mw = float(t.at[i, "pfe_kw"]) / 1000.0 * float(t.at[i, "parallel"])
        q_mvar = -float(np.sqrt(max((float(t.at[i, "i0_percent"]) / 100 * sn) ** 2 - p_mw**2, 0)))
        for side in ("hv_bus", "lv_bus"):
            bus = int(t.at[i, side])
            pp.create_shunt(
                net,
                bus,
                q_mvar=q_mvar / 2,
                p_mw=p_mw / 2,
                vn_kv=float(net.bus.at[bus, "vn_kv"]),
                name=f"charging of trafo {i}",
            )
        t.at[i, "i0_percent"] = 0.0
        t.at[i, "pfe_kw"] = 0.0


def augment(net: pp.pandapowerNet, spec: CaseSpec) -> tuple[pp.pandapowerNet, Devices]:
    """Return an augmented copy of ``net`` and the devices placed on it.

    Args:
        net: any pandapower network with buses indexed ``0 … n-1``.
        spec: the devices to add (bus numbers 1-based).

    Raises:
        InputError: a device on a bus that does not exist, a missing branch for an OLTC, ...
    """
    net = copy.deepcopy(net)
    if list(net.bus.index) != list(range(len(net.bus))):
        net = pp.toolbox.create_continuous_bus_index(net, start=0)
    _split_capacitive_magnetizing(net)
    for bus in spec.remove_gen_buses:
        b = _bus_index(net, bus, f"{spec.name}: remove_gen_buses")
        rows = net.gen.index[net.gen.bus == b]
        if len(rows) == 0:
            msg = f"{spec.name}: no generator at bus {bus} to remove"
            raise InputError(msg)
        net.gen.loc[rows, "in_service"] = False

    for bus, vm_pu in spec.vm_setpoints:
        b = _bus_index(net, bus, f"{spec.name}: vm_setpoints")
        gens = net.gen.index[(net.gen.bus == b) & net.gen.in_service]
        grids = net.ext_grid.index[net.ext_grid.bus == b]
        if len(gens) == 0 and len(grids) == 0:
            msg = f"{spec.name}: vm_setpoints: no generator or slack at bus {bus}"
            raise InputError(msg)
        net.gen.loc[gens, "vm_pu"] = vm_pu
        net.ext_grid.loc[grids, "vm_pu"] = vm_pu

    caps = []
    for c in spec.capacitors:
        b = _bus_index(net, c.bus, c.name)
        idx = pp.create_shunt(
            net, b, q_mvar=-c.q_mvar, p_mw=0.0, step=1, max_step=1, name=c.name, in_service=False
        )
        caps.append(Capacitor(c.name, c.bus, c.q_mvar, int(idx)))

    oltcs = []
    if "tap_phase_shifter" not in net.trafo.columns:
        net.trafo["tap_phase_shifter"] = False
    for o in spec.oltcs:
        hv = _bus_index(net, o.hv_bus, o.name)
        lv = _bus_index(net, o.lv_bus, o.name)
        ti = (
            _convert_line(net, hv, lv, o.name)
            if o.convert_line
            else _find_trafo(net, hv, lv, o.name)
        )
        row = net.trafo.loc[ti]
        if int(row.hv_bus) != hv:
            msg = f"{o.name}: bus {o.hv_bus} is the transformer's LV side, not its HV side"
            raise InputError(msg)
        ratio = 1.0
        if not np.isnan(row.tap_pos) and not np.isnan(row.tap_step_percent):
            sign = 1.0 if row.tap_side == "hv" else -1.0
            ratio = 1.0 + sign * (row.tap_pos - row.tap_neutral) * row.tap_step_percent / 100
        half = o.positions // 2
        net.trafo.loc[ti, ["vn_hv_kv"]] = float(row.vn_hv_kv) * ratio
        net.trafo.loc[ti, ["tap_side", "tap_changer_type"]] = ["hv", "Ratio"]
        net.trafo.loc[ti, ["tap_neutral", "tap_min", "tap_max", "tap_pos"]] = [0, -half, half, 0]
        net.trafo.loc[ti, ["tap_step_percent", "tap_step_degree"]] = [o.step_percent, 0.0]
        net.trafo.loc[ti, "tap_phase_shifter"] = False
        net.trafo.loc[ti, "name"] = o.name
        oltcs.append(Oltc(o.name, o.hv_bus, o.lv_bus, ti, -half, half, o.step_percent))
    net.trafo["tap_phase_shifter"] = net.trafo["tap_phase_shifter"].eq(True)

    bats = []
    for s in spec.batteries:
        b = _bus_index(net, s.bus, s.name)
        idx = pp.create_storage(
            net,
            b,
            p_mw=0.0,
            max_e_mwh=s.e_max_mwh,
            q_mvar=0.0,
            soc_percent=100 * s.soc_init,
            min_e_mwh=s.soc_min * s.e_max_mwh,
            max_p_mw=s.p_max_mw,
            min_p_mw=-s.p_max_mw,
            max_q_mvar=s.q_max_mvar,
            min_q_mvar=-s.q_max_mvar,
            name=s.name,
        )
        bats.append(
            Battery(
                s.name,
                s.bus,
                int(idx),
                s.p_max_mw,
                s.e_max_mwh,
                s.q_max_mvar,
                s.soc_min,
                s.soc_max,
                s.soc_init,
                s.efficiency,
            )
        )
    for sub, buses in spec.substations:
        for bus in buses:
            _bus_index(net, bus, f"{spec.name}: substation {sub}")
    return net, Devices(tuple(caps), tuple(oltcs), tuple(bats))
