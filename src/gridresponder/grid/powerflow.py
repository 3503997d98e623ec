"""The inner-loop AC power-flow engine, on a lightsim2grid ``GridModel``.

Built once per case, then ``solve(setpoints)`` changes only what differs from the last solve
and runs a warm-started Newton-Raphson (8 µs on case9, 15 µs on case24 for the solve itself).

lightsim2grid 1.2 quirks handled here:

* it ignores a pandapower shunt's ``step`` and drops out-of-service shunts from their bus, so
  the model is converted with every capacitor in service and then switched with
  ``deactivate_shunt`` / ``reactivate_shunt``;
* it ignores a transformer's off-nominal ``vn_hv_kv / vn_lv_kv`` and the pandapower tap, so every
  transformer ratio is computed here (pandapower's formula, the fixed taps of transformers
  without an OLTC included) and set with ``change_ratio_trafo``;
* it keeps the sign of a negative ``i0_percent`` where pandapower drops it: the case
  augmentation turns such a magnetizing branch into explicit shunts
  (:func:`~gridresponder.cases.augment.augment`), so both see the same grid;
* a pandapower-created transformer needs ``tap_phase_shifter = False`` (the augmentation sets it);
* it raises on some infeasible topologies (an islanded bus): that is a diverged solve here.
"""

from __future__ import annotations

import cmath
import copy
import logging
import warnings
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case
from gridresponder.errors import InputError
from gridresponder.grid.results import BranchInfo, BranchRaw, PowerFlowResult
from gridresponder.grid.setpoints import Setpoints, validate_setpoints

logger = logging.getLogger(__name__)

#: Run an iterator for its side effects at C speed (``map`` over grid-model setters).
_consume: Callable[[Iterable[object]], None] = deque[object](maxlen=0).extend


def branch_info(case: Case) -> BranchInfo:
    """The case's branch table: in-order lines, then transformers, with readable names."""
    net = case.net
    names: list[str] = []
    fb: list[int] = []
    tb: list[int] = []
    kind: list[str] = []
    idx: list[int] = []
    for i, row in net.line.iterrows():
        f, t = int(row.from_bus) + 1, int(row.to_bus) + 1
        names.append(f"Line {f}-{t}")
        fb.append(f)
        tb.append(t)
        kind.append("line")
        idx.append(int(i))
    for i, row in net.trafo.iterrows():
        h, lo = int(row.hv_bus) + 1, int(row.lv_bus) + 1
        name = (
            row["name"] if isinstance(row["name"], str) and row["name"] else f"Transformer {h}-{lo}"
        )
        names.append(name)
        fb.append(h)
        tb.append(lo)
        kind.append("trafo")
        idx.append(int(i))
    return BranchInfo(
        tuple(names),
        np.array(fb, dtype=np.int64),
        np.array(tb, dtype=np.int64),
        tuple(kind),
        np.array(idx, dtype=np.int64),
    )


def trafo_base_ratios(case: Case) -> npt.NDArray[np.float64]:
    """(n_trafo,) off-nominal ratio of every transformer as the case sets it (HV over LV).

    pandapower's formula: the tapped side's rated voltage times ``1 + (tap_pos - tap_neutral)
    * tap_step_percent / 100`` (no tap changer: factor 1). An OLTC's own ratio is folded into
    its ``vn_hv_kv`` by :func:`~gridresponder.cases.augment.augment` and its position is 0, so
    this is its ratio at position 0; a transformer without an OLTC keeps the case's fixed tap
    (case118's 345/138 kV units sit at position -1).
    """
    net = case.net
    t = net.trafo
    vn = net.bus.vn_kv
    step = t.tap_step_percent.to_numpy(dtype=float)
    moved = (t.tap_pos.to_numpy(dtype=float) - t.tap_neutral.to_numpy(dtype=float)) * step / 100
    factor = np.where(np.isfinite(moved), 1.0 + moved, 1.0)
    side = t.tap_side.to_numpy(dtype=object)
    hv_kv = t.vn_hv_kv.to_numpy(dtype=float) * np.where(side == "hv", factor, 1.0)
    lv_kv = t.vn_lv_kv.to_numpy(dtype=float) * np.where(side == "lv", factor, 1.0)
    return np.asarray(
        (hv_kv / vn.loc[t.hv_bus].to_numpy()) / (lv_kv / vn.loc[t.lv_bus].to_numpy()),
        dtype=float,
    )


@dataclass(frozen=True, slots=True)
class ModelLayout:
    """Where a case's controllable elements sit in its lightsim2grid model.

    Attributes:
        oltc_trafo: (n_oltc,) transformer position of each OLTC.
        oltc_step: (n_oltc,) ratio step per tap, fraction.
        oltc_ratio0: (n_oltc,) off-nominal ratio at tap 0.
        cap_shunt: (n_cap,) shunt position of each capacitor.
        battery_storage: (n_bat,) storage position of each battery.
        n_storage, n_gen, n_sgen: element counts in the model (``n_gen`` includes the slack).
    """

    oltc_trafo: tuple[int, ...]
    oltc_step: tuple[float, ...]
    oltc_ratio0: tuple[float, ...]
    cap_shunt: tuple[int, ...]
    battery_storage: tuple[int, ...]
    n_storage: int
    n_gen: int
    n_sgen: int

    def ratios(self, tap_pos: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
        """(..., n_oltc) ratios of tap positions (pandapower's formula, HV-side taps)."""
        return np.asarray(self.oltc_ratio0) * (1.0 + tap_pos * np.asarray(self.oltc_step))


#: Above this many buses the default Newton tolerance is 1e-8 pu instead of 1e-10.
LARGE_CASE_BUSES = 500


def resistive_shunts(net: Any) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """The in-service shunts of ``net`` that draw active power: ``(bus, p_mw)``.

    ``bus``: (k,) pandapower bus indices; ``p_mw``: (k,) their draw at 1 p.u., MW
    (pandapower's ``p_mw * step``, scaled by ``(vn_bus / vn_shunt)²``), so a shunt draws
    ``p_mw * vm²`` at bus voltage ``vm``.
    """
    sh = net.shunt
    p = sh.p_mw.to_numpy(dtype=float) * sh.step.to_numpy(dtype=float)
    on = sh.in_service.to_numpy(dtype=bool) & (p != 0.0)
    bus = sh.bus.to_numpy(dtype=np.int64)[on]
    scale = (net.bus.vn_kv.loc[bus].to_numpy(dtype=float) / sh.vn_kv.to_numpy(dtype=float)[on]) ** 2
    return bus, p[on] * scale


class PowerFlow:
    """Warm-started AC power flow of one case.

    Args:
        case: the augmented case; its network is converted once.
        tol_pu: Newton-Raphson mismatch tolerance, p.u. (default 1e-10, or 1e-8 above
            :data:`LARGE_CASE_BUSES` buses: double precision leaves case1354pegase's
            mismatch near 1e-9 pu, so a tighter tolerance never converges)
        max_iter: iteration cap; not converging within it is a diverged solve.
        validate: check every setpoint against the case (shapes, tap ranges); switch off only
            in a hot loop whose inputs are already validated.

    Shunts that draw active power (case300 has 17) are modelled: the solver includes them,
    and the power-balance losses take their ``p_mw * vm²`` out (:func:`resistive_shunts`).

    Raises:
        InputError: a capacitor device's shunt draws active power (its switching would move
            a resistive load the losses do not follow).
    """

    def __init__(
        self,
        case: Case,
        *,
        tol_pu: float | None = None,
        max_iter: int = 30,
        validate: bool = True,
    ) -> None:
        from lightsim2grid.gridmodel import init_from_pandapower

        self.case = case
        self.tol_pu = (
            tol_pu if tol_pu is not None else (1e-10 if case.n_bus <= LARGE_CASE_BUSES else 1e-8)
        )
        self.max_iter = max_iter
        self.validate = validate
        net = case.copy_net()
        net.shunt["in_service"] = True
        # lightsim2grid 1.2 takes a shunt's p/q as drawn at its bus's rated voltage: rate every
        # shunt there (pandapower scales a shunt rated otherwise by (vn_bus / vn_shunt)²)
        vn_bus = net.bus.vn_kv.loc[net.shunt.bus].to_numpy(dtype=float)
        scale = (vn_bus / net.shunt.vn_kv.to_numpy(dtype=float)) ** 2
        net.shunt["p_mw"] *= scale
        net.shunt["q_mvar"] *= scale
        net.shunt["vn_kv"] = vn_bus
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self._gm: Any = init_from_pandapower(net)
        ref = case.net
        self._cap_pos = np.array(
            [ref.shunt.index.get_loc(c.shunt_index) for c in case.capacitors], dtype=np.int64
        )
        for pos in self._cap_pos:
            self._gm.deactivate_shunt(int(pos))
        for pos in np.flatnonzero(~ref.shunt.in_service.to_numpy(dtype=bool)):
            if pos not in self._cap_pos:
                self._gm.deactivate_shunt(int(pos))
        self._oltc_pos = np.array(
            [ref.trafo.index.get_loc(o.trafo_index) for o in case.oltcs], dtype=np.int64
        )
        self._oltc_step = np.array([o.step_percent / 100 for o in case.oltcs])
        self._ratio0 = trafo_base_ratios(case)
        for k, r in enumerate(self._ratio0):
            self._gm.change_ratio_trafo(k, float(r))
        self._bat_pos = np.array(
            [ref.storage.index.get_loc(b.storage_index) for b in case.batteries], dtype=np.int64
        )
        cap_shunts = {int(c.shunt_index) for c in case.capacitors}
        if any(ref.shunt.p_mw.loc[sorted(cap_shunts)].to_numpy() != 0.0):
            raise InputError(f"{case.name}: a capacitor device's shunt draws active power")
        #: (k,) buses and (k,) MW at 1 p.u. of the fixed resistive shunts
        self.resistive_shunt_bus, self.resistive_shunt_p_mw = resistive_shunts(ref)
        self.branches = branch_info(case)
        self.bus_numbers = case.bus_numbers
        self._n_line = len(ref.line)
        self._line_rating_ka = (ref.line.max_i_ka * ref.line.df * ref.line.parallel).to_numpy()
        self._trafo_sn_mva = (ref.trafo.sn_mva * ref.trafo.parallel).to_numpy()
        self._trafo_vn_hv = ref.trafo.vn_hv_kv.to_numpy()
        self._trafo_vn_lv = ref.trafo.vn_lv_kv.to_numpy()
        self._pos = {
            "line": {int(i): k for k, i in enumerate(ref.line.index)},
            "trafo": {int(i): k for k, i in enumerate(ref.trafo.index)},
            "gen": {int(i): k for k, i in enumerate(ref.gen.index)},
            "load": {int(i): k for k, i in enumerate(ref.load.index)},
        }
        self._base_gen_in_service = ref.gen.in_service.to_numpy(dtype=bool)
        # lightsim2grid 1.2 converts out-of-service elements as connected: switch them off.
        for table, off in (
            ("line", self._gm.deactivate_powerline),
            ("trafo", self._gm.deactivate_trafo),
            ("gen", self._gm.deactivate_gen),
            ("load", self._gm.deactivate_load),
            ("storage", self._gm.deactivate_storage),
        ):
            for pos in np.flatnonzero(~ref[table].in_service.to_numpy(dtype=bool)):
                off(int(pos))
        self._v_init = self._flat_start()
        self._v_warm = self._v_init.copy()
        self._init_applied()
        self._applied_load_in = np.ones(len(ref.load), dtype=bool)
        self._islanded = False
        self._island_cache: dict[frozenset[tuple[str, int]], bool] = {}

    def _flat_start(self) -> npt.NDArray[np.complex128]:
        """Flat start: 1 pu, generator set-points, and the slack at its own angle.

        lightsim2grid keeps the slack's starting phasor as the reference, so its angle
        (``ext_grid.va_degree``: 30° on case118, -29.4° on illinois200) is set here, as
        pandapower does; with 0° every reported angle would be shifted against the
        control centre's pandapower model.
        """
        v = np.ones(self._gm.total_bus(), dtype=np.complex128)
        net = self.case.net
        for table in ("gen", "ext_grid"):
            t = net[table]
            on = t.in_service.to_numpy(dtype=bool)
            va = t.va_degree.to_numpy(dtype=float)[on] if table == "ext_grid" else 0.0
            v[t.bus.to_numpy()[on]] = t.vm_pu.to_numpy()[on] * np.exp(1j * np.deg2rad(va))
        return v

    # -- applying setpoints --------------------------------------------------------------
    # The applied state is kept as Python lists: below ~50 items, list comparison and
    # iteration beat numpy, and the hot loop (``solve_lean``) never builds an array.
    def _init_applied(self) -> None:
        sp = Setpoints.neutral(self.case)
        self._a_tap: list[int] = sp.tap_pos.tolist()
        self._a_cap: list[bool] | list[int] = sp.cap_on.tolist()
        self._a_bp: list[float] = sp.battery_p_mw.tolist()
        self._a_bq: list[float] = sp.battery_q_mvar.tolist()
        self._a_lp: list[float] = sp.load_p_mw.tolist()
        self._a_lq: list[float] = sp.load_q_mvar.tolist()
        self._a_gp: list[float] = sp.gen_p_mw.tolist()
        self._a_sg: list[float] = sp.sgen_p_mw.tolist()
        self._a_out: frozenset[tuple[str, int]] = frozenset()
        self._ratio0_l: list[float] = self._ratio0.tolist()
        self._oltc_pos_l: list[int] = self._oltc_pos.tolist()
        self._oltc_step_l: list[float] = self._oltc_step.tolist()
        self._cap_pos_l: list[int] = self._cap_pos.tolist()
        self._bat_pos_l: list[int] = self._bat_pos.tolist()
        gm = self._gm
        n_gen_model, n_sgen_model = len(gm.get_generators()), len(gm.get_static_generators())
        self._load_mask = np.ones(len(self._a_lp), dtype=bool)
        self._gen_mask = np.arange(n_gen_model) < len(self._a_gp)  # the slack comes last
        self._gen_buf = np.zeros(n_gen_model, dtype=np.float32)
        self._sgen_mask = np.arange(n_sgen_model) < len(self._a_sg)
        self._sgen_buf = np.zeros(n_sgen_model, dtype=np.float32)
        self._bat_mask = np.zeros(len(gm.get_storages()), dtype=bool)
        self._bat_mask[self._bat_pos] = True
        self._bat_buf = np.zeros(len(self._bat_mask), dtype=np.float32)
        self._lp_applied = np.array(self._a_lp, dtype=np.float32)
        # push the neutral injections once: the model then holds exactly what the (float32)
        # buffers say, which the power-balance losses rely on
        self.set_gens(np.array(self._a_gp, dtype=np.float32))
        self.set_sgens(np.array(self._a_sg, dtype=np.float32))
        self.set_battery_p(np.array(self._a_bp, dtype=np.float32))
        self.set_loads(self._lp_applied, np.array(self._a_lq, dtype=np.float32))
        self._layout = ModelLayout(
            tuple(self._oltc_pos_l),
            tuple(self._oltc_step_l),
            tuple(self._ratio0[self._oltc_pos].tolist()),
            tuple(self._cap_pos_l),
            tuple(self._bat_pos_l),
            len(self._bat_mask),
            n_gen_model,
            n_sgen_model,
        )

    def _apply_lists(
        self,
        tap: list[int],
        cap: list[bool] | list[int],
        bp: list[float],
        bq: list[float],
        lp: list[float],
        lq: list[float],
        gp: list[float],
        outages: frozenset[tuple[str, int]],
        sg: list[float] | None = None,
    ) -> None:
        """Push to the grid model the setpoint groups that differ from the last applied ones.

        Each group goes through the primitives below (array setters where lightsim2grid has
        them); rewriting an unchanged element sets the same value, so results are unaffected.
        """
        if tap != self._a_tap:
            self.set_taps(tap)
        if cap != self._a_cap:
            self.switch_capacitors(cap)
        if bp != self._a_bp:
            self.set_battery_p(np.array(bp, dtype=np.float32))
            self._a_bp = list(bp)
        if bq != self._a_bq:
            _consume(map(self._gm.change_q_storage, self._bat_pos_l, [-float(x) for x in bq]))
            self._a_bq = list(bq)
        if lp != self._a_lp or lq != self._a_lq:
            self.set_loads(np.array(lp, dtype=np.float32), np.array(lq, dtype=np.float32))
            self._a_lp, self._a_lq = list(lp), list(lq)
        if gp != self._a_gp:
            self.set_gens(np.array(gp, dtype=np.float32))
            self._a_gp = list(gp)
        if sg is not None and sg != self._a_sg:
            self.set_sgens(np.array(sg, dtype=np.float32))
            self._a_sg = list(sg)
        if outages != self._a_out:
            self.set_outages(outages)

    # -- the primitives every solve path pushes through (one home for each setter) -------
    def set_taps(self, tap: list[int]) -> None:
        """(n_oltc,) tap positions: the ratios (pandapower's formula) pushed one by one.

        lightsim2grid has no array setter for ratios (``update_trafos_parameters`` does not
        change them).
        """
        r0, step_l, pos_l = self._ratio0_l, self._oltc_step_l, self._oltc_pos_l
        ratios = [r0[p] * (1.0 + float(t) * s) for p, t, s in zip(pos_l, tap, step_l, strict=True)]
        _consume(map(self._gm.change_ratio_trafo, pos_l, ratios))
        self._a_tap = list(tap)

    def switch_capacitors(self, cap: list[bool] | list[int]) -> None:
        """(n_cap,) capacitor status: one (de)activation per capacitor that changed."""
        gm, pos_c = self._gm, self._cap_pos_l
        for k, (a, b) in enumerate(zip(cap, self._a_cap, strict=True)):
            if a != b:
                (gm.reactivate_shunt if a else gm.deactivate_shunt)(pos_c[k])
        self._a_cap = list(cap)

    def set_battery_p(self, p_mw: npt.NDArray[np.float32]) -> None:
        """(n_bat,) battery active power, generator convention (+ discharge), MW."""
        if len(p_mw):
            buf = np.zeros(len(self._bat_mask), dtype=np.float32)  # fresh: push_row shares its
            buf[self._bat_pos] = -p_mw
            self._gm.update_storages_p(self._bat_mask, buf)
            self._bat_buf = buf

    def set_loads(self, p_mw: npt.NDArray[np.float32], q_mvar: npt.NDArray[np.float32]) -> None:
        """(n_load,) active and reactive demand, MW and Mvar (float32: lightsim2grid's type)."""
        self._gm.update_loads_p(self._load_mask, p_mw)
        self._gm.update_loads_q(self._load_mask, q_mvar)
        self._lp_applied = p_mw.copy()

    def set_gens(self, p_mw: npt.NDArray[np.float32]) -> None:
        """(n_gen,) dispatch of ``net.gen`` rows, MW."""
        if len(p_mw):
            buf = np.zeros(len(self._gen_mask), dtype=np.float32)
            buf[: len(p_mw)] = p_mw
            self._gm.update_gens_p(self._gen_mask, buf)
            self._gen_buf = buf

    def set_sgens(self, p_mw: npt.NDArray[np.float32]) -> None:
        """(n_sgen,) output of ``net.sgen`` rows, MW."""
        if len(p_mw):
            buf = np.zeros(len(self._sgen_mask), dtype=np.float32)
            buf[: len(p_mw)] = p_mw
            self._gm.update_sgens_p(self._sgen_mask, buf)
            self._sgen_buf = buf

    def set_outages(self, outages: frozenset[tuple[str, int]]) -> None:
        """The elements out of service (``(table, pandapower index)``); resets the warm start."""
        self._apply_outages(self._a_out, outages)
        self._a_out = outages

    @property
    def outages(self) -> frozenset[tuple[str, int]]:
        """The elements out of service as last applied."""
        return self._a_out

    @property
    def load_in_service(self) -> npt.NDArray[np.bool_]:
        """(n_load,) the loads the outages applied last leave in service (read-only view)."""
        view = self._applied_load_in.view()
        view.flags.writeable = False
        return view

    def clone(self) -> PowerFlow:
        """An independent copy (its own grid model, applied state and warm start).

        Copying the converted model costs well under a millisecond; converting the case
        again (the constructor) some tens.
        """
        other = copy.copy(self)
        fresh = {
            "_gm": self._gm.copy(),
            "_v_warm": self._v_warm.copy(),
            "_applied_load_in": self._applied_load_in.copy(),
            "_lp_applied": self._lp_applied.copy(),
            "_gen_buf": self._gen_buf.copy(),
            "_sgen_buf": self._sgen_buf.copy(),
            "_bat_buf": self._bat_buf.copy(),
            "_island_cache": dict(self._island_cache),
        }
        for name in ("_a_tap", "_a_cap", "_a_bp", "_a_bq", "_a_lp", "_a_lq", "_a_gp", "_a_sg"):
            fresh[name] = list(getattr(self, name))
        for name, value in fresh.items():
            setattr(other, name, value)
        return other

    def newton(self) -> npt.NDArray[np.complex128] | None:
        """Warm-started Newton-Raphson on what was pushed: (n_bus,) complex V, or None.

        None when the grid is islanded or the solve diverged (the next one starts flat).
        """
        v = self.newton_raw()
        if v is None or not cmath.isfinite(v.sum()):  # one reduction: NaN/inf propagate
            self._v_warm = self._v_init.copy()
            return None
        return v

    # -- the batch's row push (grid.batch computes what changed for all rows at once) ---------
    @property
    def layout(self) -> ModelLayout:
        """Positions and constants of the controllable elements in the grid model."""
        return self._layout

    def push_row(
        self,
        taps: list[int],
        tap_changed: list[int],
        ratios: list[float],
        caps: list[int],
        cap_changed: list[int],
        storage_p32: npt.NDArray[np.float32],
        load_p32: npt.NDArray[np.float32],
        load_q32: npt.NDArray[np.float32],
        gen_p32: npt.NDArray[np.float32],
        sgen_p32: npt.NDArray[np.float32],
    ) -> None:
        """Push one grid's hour, the changes already worked out (the batch's hot path).

        Args:
            taps: (n_oltc,) the new tap positions (become the applied ones).
            tap_changed: OLTC indices whose position changed; ``ratios`` their new ratios.
            ratios: the changed OLTCs' ratios (:meth:`ModelLayout.ratios`).
            caps: (n_cap,) the new capacitor status.
            cap_changed: capacitor indices whose status changed.
            storage_p32: (n_storage,) storage power in the model's load convention (-P), MW.
            load_p32: (n_load,) active demand, MW.
            load_q32: (n_load,) reactive demand, Mvar.
            gen_p32: (n_gen_model,) generator set-points (the slack's entry is not used).
            sgen_p32: (n_sgen_model,) static generator output.
        """
        gm, lay = self._gm, self._layout
        if tap_changed:
            pos = lay.oltc_trafo
            _consume(map(gm.change_ratio_trafo, [pos[k] for k in tap_changed], ratios))
            self._a_tap = taps
        if cap_changed:
            pos_c = lay.cap_shunt
            for k in cap_changed:
                (gm.reactivate_shunt if caps[k] else gm.deactivate_shunt)(pos_c[k])
            self._a_cap = caps
        gm.update_storages_p(self._bat_mask, storage_p32)
        gm.update_loads_p(self._load_mask, load_p32)
        gm.update_loads_q(self._load_mask, load_q32)
        if len(gen_p32):
            gm.update_gens_p(self._gen_mask, gen_p32)
        if len(sgen_p32):
            gm.update_sgens_p(self._sgen_mask, sgen_p32)
        # what the list path compares against is now unknown: force its next push
        self._a_bp = self._a_lp = self._a_lq = self._a_gp = self._a_sg = []
        self._bat_buf, self._lp_applied = storage_p32, load_p32
        self._gen_buf, self._sgen_buf = gen_p32, sgen_p32

    def newton_raw(self) -> npt.NDArray[np.complex128] | None:
        """:meth:`newton` without the finiteness check (the batch checks all rows at once).

        A non-finite result must be followed by :meth:`reset_warm_start`.
        """
        if self._islanded:
            return None
        try:
            v: npt.NDArray[np.complex128] = self._gm.ac_pf(self._v_warm, self.max_iter, self.tol_pu)
        except Exception as exc:  # lightsim2grid raises on e.g. an islanded bus
            logger.debug("power flow failed: %s", exc)
            self._v_warm = self._v_init.copy()
            return None
        if v.size == 0:
            self._v_warm = self._v_init.copy()
            return None
        self._v_warm = v
        return v

    def gen_p_mw(self) -> npt.NDArray[np.float64]:
        """(n_gen_model,) generator active output after a solve (slack last), MW."""
        return self._gm.get_gen_res()[0]

    def _apply(self, sp: Setpoints) -> None:
        self._apply_lists(
            sp.tap_pos.tolist(),
            sp.cap_on.tolist(),
            sp.battery_p_mw.tolist(),
            sp.battery_q_mvar.tolist(),
            sp.load_p_mw.tolist(),
            sp.load_q_mvar.tolist(),
            sp.gen_p_mw.tolist(),
            sp.outages,
            sp.sgen_p_mw.tolist() if len(sp.sgen_p_mw) else None,
        )

    def _apply_outages(
        self, old: frozenset[tuple[str, int]], new: frozenset[tuple[str, int]]
    ) -> None:
        gm = self._gm
        act = {
            "line": gm.deactivate_powerline,
            "trafo": gm.deactivate_trafo,
            "gen": gm.deactivate_gen,
            "load": gm.deactivate_load,
        }
        react = {
            "line": gm.reactivate_powerline,
            "trafo": gm.reactivate_trafo,
            "gen": gm.reactivate_gen,
            "load": gm.reactivate_load,
        }
        for element, idx in old - new:
            pos = self._pos[element][idx]
            if element == "gen" and not self._base_gen_in_service[pos]:
                continue
            react[element](pos)
            if element == "load":
                self._applied_load_in[pos] = True
        for element, idx in new - old:
            pos = self._pos[element][idx]
            act[element](pos)
            if element == "load":
                self._applied_load_in[pos] = False
        self._v_warm = self._v_init.copy()
        if new not in self._island_cache:
            self._island_cache[new] = self._is_islanded(new)
        self._islanded = self._island_cache[new]

    def _is_islanded(self, outages: frozenset[tuple[str, int]]) -> bool:
        """Does this outage set split the network into several energized islands?"""
        if not any(e in ("line", "trafo") for e, _ in outages):
            return False
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        net = self.case.net
        rows, cols = [], []
        for table, a, b in (("line", "from_bus", "to_bus"), ("trafo", "hv_bus", "lv_bus")):
            t = net[table]
            on = t.in_service.to_numpy(dtype=bool).copy()
            for element, idx in outages:
                if element == table:
                    on[self._pos[table][idx]] = False
            rows += t[a].to_numpy()[on].tolist()
            cols += t[b].to_numpy()[on].tolist()
        n = len(net.bus)
        graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
        n_comp, _ = connected_components(graph, directed=False)
        return bool(n_comp > 1)

    # -- solving -------------------------------------------------------------------------
    def solve(self, sp: Setpoints) -> PowerFlowResult:
        """Apply ``sp`` and solve; a non-converged solve returns ``converged=False``.

        Raises:
            InputError: invalid setpoints (only when ``validate`` is on).
        """
        if self.validate:
            validate_setpoints(self.case, sp)
        self._apply(sp)
        if self._islanded:
            return self._diverged(sp, islanded=True)
        v = self.newton()
        if v is None:
            return self._diverged(sp)
        return self._result(v, sp)

    def solve_lean(
        self,
        tap_pos: list[int],
        cap_on: list[bool] | list[int],
        battery_p_mw: list[float],
        battery_q_mvar: list[float],
        load_p_mw: list[float],
        load_q_mvar: list[float],
        gen_p_mw: list[float],
        outages: frozenset[tuple[str, int]] = frozenset(),
        sgen_p_mw: list[float] | None = None,
    ) -> tuple[npt.NDArray[np.float64] | None, float]:
        """The hot-loop solve: plain lists in, bus voltages and losses out (no validation).

        Same model, warm start and loss formula as :meth:`solve` (the two can be interleaved
        freely); it only skips building :class:`Setpoints` and :class:`PowerFlowResult`.
        Arguments are the fields of :class:`Setpoints` as Python lists, same units and order;
        the caller must not mutate them afterwards.

        Returns:
            ``(vm_pu, losses_mw)``: (n_bus,) voltage magnitudes in p.u. and total branch
            losses in MW, or ``(None, nan)`` when the solve diverged (or the grid islanded).
        """
        self._apply_lists(
            tap_pos,
            cap_on,
            battery_p_mw,
            battery_q_mvar,
            load_p_mw,
            load_q_mvar,
            gen_p_mw,
            outages,
            sgen_p_mw,
        )
        v = self.newton()
        if v is None:
            return None, float("nan")
        return np.abs(v), self.balance_losses_mw()

    def balance_losses_mw(self) -> float:
        """Branch losses after :meth:`newton` from the power balance, MW.

        ``gens (slack included) + sgens + batteries (+ discharge) - in-service loads -
        resistive shunts (p_mw * vm²)``, each as applied (float32); equal to the branches'
        summed ``p_from + p_to`` within the solver's tolerance.
        :class:`~gridresponder.grid.batch.BatchPowerFlow` uses the same formula on arrays.
        """
        sgen = float(self._sgen_buf.sum(dtype=np.float64))
        bat = -float(self._bat_buf.sum(dtype=np.float64))
        shunt = 0.0
        if len(self.resistive_shunt_p_mw):
            vm = np.abs(self._v_warm[self.resistive_shunt_bus])
            shunt = float(self.resistive_shunt_p_mw @ vm**2)
        return float(self.gen_p_mw().sum()) + sgen + bat - self.load_mw() - shunt

    def load_mw(self) -> float:
        """Total active demand of the in-service loads last applied (as applied, float32), MW."""
        p = self._lp_applied
        if self._a_out:
            return float(p[self._applied_load_in].sum(dtype=np.float64))
        return float(p.sum(dtype=np.float64))

    def _diverged(self, sp: Setpoints, *, islanded: bool = False) -> PowerFlowResult:
        nb = len(self.bus_numbers)
        nan_v = np.full(nb, np.nan + 0j)
        return PowerFlowResult(
            False,
            nan_v,
            np.full(nb, np.nan),
            float("nan"),
            self._load_mw(sp),
            self.branches,
            self.bus_numbers,
            islanded=islanded,
        )

    def _load_mw(self, sp: Setpoints) -> float:
        if not sp.outages:
            return float(sp.load_p_mw.sum())
        return float(sp.load_p_mw[self._applied_load_in].sum())

    def _result(self, v: npt.NDArray[np.complex128], sp: Setpoints) -> PowerFlowResult:
        gm = self._gm
        lp1, lq1, _, la1 = gm.get_line_res1()
        lp2, _, _, la2 = gm.get_line_res2()
        tp1, tq1, _, ta1 = gm.get_trafo_res1()
        tp2, _, _, ta2 = gm.get_trafo_res2()
        p1 = np.concatenate([lp1, tp1])
        p2 = np.concatenate([lp2, tp2])
        raw = BranchRaw(
            p1,
            np.concatenate([lq1, tq1]),
            np.concatenate([la1, ta1]),
            p2,
            np.concatenate([la2, ta2]),
            self._n_line,
            self._line_rating_ka,
            self._trafo_sn_mva,
            self._trafo_vn_hv,
            self._trafo_vn_lv,
        )
        losses = float((p1 + p2).sum())
        return PowerFlowResult(
            True, v, np.abs(v), losses, self._load_mw(sp), self.branches, self.bus_numbers, raw
        )

    @staticmethod
    def branch_names(case: Case) -> dict[tuple[str, int], str]:
        """``(element, pandapower index)`` → branch name, for every line and transformer."""
        info = branch_info(case)
        return {(k, int(i)): n for k, i, n in zip(info.kind, info.index, info.names, strict=True)}

    def reset_warm_start(self) -> None:
        """Forget the last solution (the next solve starts flat)."""
        self._v_warm = self._v_init.copy()
