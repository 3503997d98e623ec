"""N independent copies of one case's power flow, solved row by row from (N, n) arrays.

lightsim2grid solves one grid model per call, so a batch is N :class:`PowerFlow` copies
(:meth:`PowerFlow.clone`) and one loop. Everything around the loop is array work done once
for all rows: which rows changed taps or capacitors, the float32 casts lightsim2grid's array
setters take, the voltages (one ``abs`` of the stacked complex solutions) and the losses (one
reduction of the power balance, :meth:`PowerFlow.balance_losses_mw`'s formula). Per row the
loop pushes only what that row changed (a tap ratio or a shunt per changed element: these
have no array setter), the hour's injections through the array setters, and runs Newton.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from time import perf_counter

import numpy as np
import numpy.typing as npt

from gridresponder.cases import Case
from gridresponder.grid.powerflow import PowerFlow

_F64 = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class BatchSolution:
    """What one batch solve gives, row ``i`` for grid ``i``.

    Attributes:
        vm_pu: (N, n_bus) voltage magnitudes, p.u. (NaN in a row that diverged).
        converged: (N,) the row's Newton-Raphson converged.
        losses_mw: (N,) branch losses, MW (NaN where diverged).
        load_mw: (N,) in-service active demand as applied, MW.
    """

    vm_pu: _F64
    converged: npt.NDArray[np.bool_]
    losses_mw: _F64
    load_mw: _F64


class BatchPowerFlow:
    """``n`` independent warm-started power flows of ``case``.

    Args:
        case: the augmented case.
        n: number of grids (rows).
        tol_pu: Newton-Raphson mismatch tolerance, p.u. (default as :class:`PowerFlow`).
        max_iter: iteration cap.
    """

    def __init__(
        self, case: Case, n: int, *, tol_pu: float | None = None, max_iter: int = 30
    ) -> None:
        if n < 1:
            raise ValueError(f"a batch needs n >= 1 grids, got {n}")
        base = PowerFlow(case, tol_pu=tol_pu, max_iter=max_iter, validate=False)
        # private: the batch records what it pushed into each model (taps, capacitors) and
        # pushes only changes, so a model solved from outside would go stale
        self._flows: tuple[PowerFlow, ...] = (base, *(base.clone() for _ in range(n - 1)))
        self.n = n
        self.n_bus = case.n_bus
        self.layout = lay = base.layout
        self._n_gen, self._n_sgen = len(case.net.gen), len(case.net.sgen)
        self._bat = np.asarray(lay.battery_storage, dtype=np.int64)
        self._n_cap = len(case.capacitors)
        self._shunt_bus, self._shunt_p_mw = base.resistive_shunt_bus, base.resistive_shunt_p_mw
        # what each model holds now (PowerFlow's neutral start: capacitors off, taps 0)
        self._switched = np.zeros((n, self._n_cap + len(case.oltcs)))
        self._gens = np.zeros((n, lay.n_gen), dtype=np.float32)
        self._all = list(range(n))
        #: wall seconds spent in Newton-Raphson calls, summed over the grids (the floor that
        #: no array work around them can beat; read by ``bench env``)
        self.newton_s = 0.0

    def _pad_sgens(self, sgen_p_mw: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        out = np.zeros((len(sgen_p_mw), self.layout.n_sgen), dtype=np.float32)
        out[:, : self._n_sgen] = sgen_p_mw
        return out

    def reset_warm_start(self, rows: Sequence[int]) -> None:
        """Forget the last solution of these rows (their next solve starts flat)."""
        for i in rows:
            self._flows[i].reset_warm_start()

    def solve(
        self,
        rows: Sequence[int] | None,
        switched: npt.NDArray[np.float64],
        battery_p_mw: _F64,
        load_p_mw: npt.NDArray[np.float32],
        load_q_mvar: npt.NDArray[np.float32],
        gen_p_mw: npt.NDArray[np.float32],
        sgen_p_mw: npt.NDArray[np.float32],
        outages: Sequence[frozenset[tuple[str, int]]],
    ) -> BatchSolution:
        """Solve ``rows`` (grid indices); array row ``k`` belongs to grid ``rows[k]``.

        Args:
            rows: (m,) grid indices, each at most once; None: every grid, in order.
            switched: (m, n_cap + n_oltc) capacitor status (0/1), then tap positions.
            battery_p_mw: (m, n_bat) battery power, generator convention, MW.
            load_p_mw: (m, n_load) active demand, MW (float32: lightsim2grid's type).
            load_q_mvar: (m, n_load) reactive demand, Mvar.
            gen_p_mw: (m, n_gen) dispatch of ``net.gen``, MW.
            sgen_p_mw: (m, n_sgen) output of ``net.sgen``, MW.
            outages: (m,) the elements out of service.

        Returns:
            The (m, ...) :class:`BatchSolution`.
        """
        lay, nc = self.layout, self._n_cap
        if rows is None:
            rows, m = self._all, self.n
            diff = switched != self._switched
            self._switched[:] = switched
        else:
            m = len(rows)
            diff = switched != self._switched[rows]
            self._switched[rows] = switched
        ratios = lay.ratios(switched[:, nc:].astype(np.int64)).tolist()
        sw = switched.astype(np.int64).tolist()
        changed = diff.tolist()
        bat32 = battery_p_mw.astype(np.float32)
        storage = np.zeros((m, lay.n_storage), dtype=np.float32)
        storage[:, self._bat] = -bat32  # the model's storages take load convention
        gens = self._gens[:m]  # the slack's column stays 0 (not used)
        gens[:, : self._n_gen] = gen_p_mw
        sgens = sgen_p_mw if self._n_sgen == lay.n_sgen else self._pad_sgens(sgen_p_mw)
        load_in: npt.NDArray[np.bool_] | None = None
        v_rows: list[npt.NDArray[np.complex128]] = []
        gen_rows: list[npt.NDArray[np.float64]] = []
        nan_v = np.full(self.n_bus, np.nan + 0j)
        nan_g = np.full(lay.n_gen, np.nan)
        for k, i in enumerate(rows):
            f = self._flows[i]
            if outages[k] != f.outages:
                f.set_outages(outages[k])
            if f.outages:
                if load_in is None:
                    load_in = np.ones(load_p_mw.shape, dtype=bool)
                load_in[k] = f.load_in_service
            ch = changed[k]
            if any(ch):
                cc = [j for j in range(nc) if ch[j]]
                tc = [j - nc for j in range(nc, len(ch)) if ch[j]]
                f.push_row(sw[k][nc:], tc, [ratios[k][j] for j in tc], sw[k][:nc], cc,
                           storage[k], load_p_mw[k], load_q_mvar[k], gens[k], sgens[k])  # fmt: skip
            else:
                f.push_row(sw[k][nc:], [], [], sw[k][:nc], [], storage[k], load_p_mw[k],
                           load_q_mvar[k], gens[k], sgens[k])  # fmt: skip
            t0 = perf_counter()
            v = f.newton_raw()
            self.newton_s += perf_counter() - t0
            if v is None:
                v_rows.append(nan_v)
                gen_rows.append(nan_g)
            else:
                v_rows.append(v)
                gen_rows.append(f.gen_p_mw())
        v_all = v_rows[0][None] if m == 1 else np.stack(v_rows)
        ok: npt.NDArray[np.bool_] = np.asarray(np.isfinite(v_all).all(axis=1))
        vm = np.abs(v_all)
        load = load_p_mw.sum(axis=1, dtype=np.float64) if load_in is None else (
            (load_p_mw.astype(np.float64) * load_in).sum(axis=1))  # fmt: skip
        # PowerFlow.balance_losses_mw's formula, for every row at once
        gen_sum = (gen_rows[0][None] if m == 1 else np.stack(gen_rows)).sum(axis=1)
        losses = (
            gen_sum
            + sgens.sum(axis=1, dtype=np.float64)
            + bat32.sum(axis=1, dtype=np.float64)
            - load
        )
        if len(self._shunt_p_mw):
            losses -= (vm[:, self._shunt_bus] ** 2) @ self._shunt_p_mw
        if not ok.all():
            for k in np.flatnonzero(~ok).tolist():
                self._flows[rows[k]].reset_warm_start()  # non-finite: start flat next time
            vm[~ok] = np.nan
            losses[~ok] = np.nan
        return BatchSolution(vm, ok, losses, load)
