"""The inner-loop AC power-flow engine, on a lightsim2grid ``GridModel``.

Built once per case, then ``solve(setpoints)`` changes only what differs from the last solve
and runs a warm-started Newton-Raphson (8 µs on case9, 15 µs on case24 for the solve itself).

lightsim2grid 1.2 quirks handled here:

* it ignores a pandapower shunt's ``step`` and drops out-of-service shunts from their bus, so
  the model is converted with every capacitor in service and then switched with
  ``deactivate_shunt`` / ``reactivate_shunt``;
* it ignores a transformer's off-nominal ``vn_hv_kv / vn_lv_kv`` and the pandapower tap, so every
  transformer ratio is computed here (pandapower's formula) and set with ``change_ratio_trafo``;
* a pandapower-created transformer needs ``tap_phase_shifter = False`` (the augmentation sets it);
* it raises on some infeasible topologies (an islanded bus): that is a diverged solve here.
"""

from __future__ import annotations

import cmath
import logging
import warnings
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case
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
    """(n_trafo,) off-nominal ratio of every transformer at tap position 0 (HV side)."""
    net = case.net
    t = net.trafo
    vn = net.bus.vn_kv
    return np.asarray(
        (t.vn_hv_kv.to_numpy() / vn.loc[t.hv_bus].to_numpy())
        / (t.vn_lv_kv.to_numpy() / vn.loc[t.lv_bus].to_numpy()),
        dtype=float,
    )


class PowerFlow:
    """Warm-started AC power flow of one case.

    Args:
        case: the augmented case; its network is converted once.
        tol_pu: Newton-Raphson mismatch tolerance, p.u.
        max_iter: iteration cap; not converging within it is a diverged solve.
        validate: check every setpoint against the case (shapes, tap ranges); switch off only
            in a hot loop whose inputs are already validated.
    """

    def __init__(
        self, case: Case, *, tol_pu: float = 1e-10, max_iter: int = 30, validate: bool = True
    ) -> None:
        from lightsim2grid.gridmodel import init_from_pandapower

        self.case = case
        self.tol_pu = tol_pu
        self.max_iter = max_iter
        self.validate = validate
        net = case.copy_net()
        net.shunt["in_service"] = True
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
        v = np.ones(self._gm.total_bus(), dtype=np.complex128)
        net = self.case.net
        for table in ("gen", "ext_grid"):
            t = net[table]
            on = t.in_service.to_numpy(dtype=bool)
            v[t.bus.to_numpy()[on]] = t.vm_pu.to_numpy()[on]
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
        self._load_pos_l: list[int] = list(range(len(self._a_lp)))
        self._gen_pos_l: list[int] = list(range(len(self._a_gp)))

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

        A group that differs is written whole through ``map`` (the per-element loop runs in
        C); rewriting an unchanged element sets the same value, so results are unaffected.
        """
        gm = self._gm
        if tap != self._a_tap:
            r0, step_l, pos_l = self._ratio0_l, self._oltc_step_l, self._oltc_pos_l
            ratios = [
                r0[p] * (1.0 + float(t) * s) for p, t, s in zip(pos_l, tap, step_l, strict=True)
            ]
            _consume(map(gm.change_ratio_trafo, pos_l, ratios))
            self._a_tap = list(tap)
        if cap != self._a_cap:
            pos_c = self._cap_pos_l
            for k, (a, b) in enumerate(zip(cap, self._a_cap, strict=True)):
                if a != b:
                    (gm.reactivate_shunt if a else gm.deactivate_shunt)(pos_c[k])
            self._a_cap = list(cap)
        if bp != self._a_bp:
            _consume(map(gm.change_p_storage, self._bat_pos_l, [-float(x) for x in bp]))
            self._a_bp = list(bp)
        if bq != self._a_bq:
            _consume(map(gm.change_q_storage, self._bat_pos_l, [-float(x) for x in bq]))
            self._a_bq = list(bq)
        if lp != self._a_lp:
            _consume(map(gm.change_p_load, self._load_pos_l, lp))
            self._a_lp = list(lp)
        if lq != self._a_lq:
            _consume(map(gm.change_q_load, self._load_pos_l, lq))
            self._a_lq = list(lq)
        if gp != self._a_gp:
            _consume(map(gm.change_p_gen, self._gen_pos_l, [float(x) for x in gp]))
            self._a_gp = list(gp)
        if sg is not None and sg != self._a_sg:
            _consume(map(gm.change_p_sgen, range(len(sg)), [float(x) for x in sg]))
            self._a_sg = list(sg)
        if outages != self._a_out:
            self._apply_outages(self._a_out, outages)
            self._a_out = outages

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
        try:
            v = self._gm.ac_pf(self._v_warm, self.max_iter, self.tol_pu)
        except Exception as exc:  # lightsim2grid raises on e.g. an islanded bus
            logger.debug("power flow failed: %s", exc)
            v = np.empty(0, dtype=np.complex128)
        if v.size == 0 or not np.all(np.isfinite(v)):
            self._v_warm = self._v_init.copy()
            return self._diverged(sp)
        self._v_warm = v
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
        if self._islanded:
            return None, float("nan")
        try:
            v = self._gm.ac_pf(self._v_warm, self.max_iter, self.tol_pu)
        except Exception as exc:  # lightsim2grid raises on e.g. an islanded bus
            logger.debug("power flow failed: %s", exc)
            v = np.empty(0, dtype=np.complex128)
        if v.size == 0 or not cmath.isfinite(v.sum()):  # one reduction: NaN/inf propagate
            self._v_warm = self._v_init.copy()
            return None, float("nan")
        self._v_warm = v
        gm = self._gm
        p1 = np.concatenate([gm.get_line_res1()[0], gm.get_trafo_res1()[0]])
        p2 = np.concatenate([gm.get_line_res2()[0], gm.get_trafo_res2()[0]])
        return np.abs(v), float((p1 + p2).sum())

    def load_mw(self) -> float:
        """Total active demand of the in-service loads last applied, MW."""
        if not self._a_out:
            return sum(self._a_lp)
        on = self._applied_load_in.tolist()
        return sum(p for p, k in zip(self._a_lp, on, strict=True) if k)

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
