"""The control centre's predictive grid model: what the grid will do after a set of commands.

The operating point of the hour comes from a :class:`~.estimate_types.StateEstimate` (its bus
injections), never from the plant; the physics is the fast lightsim2grid power flow
(:class:`~gridresponder.grid.powerflow.PowerFlow`) on the case's own network, with one
zero-valued pseudo-load added at every PQ bus that has no load of its own.

How an estimated injection becomes per-element set-points (approximations written down here):

* Each bus injection is first made net of the devices the control centre believes in under
  the ``settings`` given with the estimate (battery P/Q) and of the case's fixed static
  generation (``net.sgen`` P/Q): the rest is the bus's load (PQ bus) or generator (PV bus).
  Capacitors need no correction: the estimate's injections exclude network shunts (the
  estimator's admittance model holds them), so a capacitor's Q = q_rated·V² is recomputed by
  the power flow under each candidate setting.
* **PQ bus** (no in-service generator, not the slack): the first in-service load takes the
  whole residual demand (−P, −Q); constant-power loads, as in the plant.
* **PV bus**: the residual P goes to its first in-service generator, which holds the case's
  voltage set-point (no reactive limits, like the plant's power flow). Its loads only matter
  for ``load_mw``: they are the case's base loads scaled by the system load factor estimated at
  the PQ buses (Σ estimated demand / Σ base demand there); the generator P absorbs them, so the
  bus's net injection is exactly the estimate.
* **Slack bus**: free (its loads also scaled, for ``load_mw``).
* Topology: the branches the estimate took as open stay open in every prediction; a bus cut
  off from the slack by them makes every prediction ``converged=False`` (islanded).

With an exact estimate and the true device settings, ``predict`` reproduces the true voltages
to the power-flow tolerance; everything it cannot know (the load's voltage dependence, a unit
reaching its Q limit, a load that moves during the hour) is where it departs from the plant.
"""

from __future__ import annotations

import logging
from collections import defaultdict
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pandapower as pp

from gridresponder.cases import Case
from gridresponder.errors import InputError
from gridresponder.grid.powerflow import PowerFlow
from gridresponder.grid.reference import apply_to_net
from gridresponder.grid.setpoints import Setpoints
from gridresponder.respond.estimate_types import (
    DeviceSettings,
    StateEstimate,
    check_branches,
    check_settings,
)

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class Prediction:
    """The grid predicted after a set of commands; NaN when the power flow diverged.

    Attributes:
        converged: the power flow converged (and an operating point was available).
        vm_pu: (n_bus,) voltage magnitudes in ``case.bus_numbers`` order, pu.
        losses_mw: total branch active losses, MW.
        load_mw: total active demand of the operating point, MW.
    """

    converged: bool
    vm_pu: npt.NDArray[np.float64]
    losses_mw: float
    load_mw: float


@dataclass(frozen=True, slots=True)
class _OperatingPoint:
    """Per-element set-points of the hour, as the power flow takes them (lists, MW / MVAr)."""

    load_p_mw: list[float]
    load_q_mvar: list[float]
    gen_p_mw: list[float]
    sgen_p_mw: list[float] | None
    outages: frozenset[tuple[str, int]]


class GridModel:
    """The control centre's predictive model of one case.

    Args:
        case: the augmented case; its network (never the scenario) is the model.
    """

    def __init__(self, case: Case) -> None:
        self.case = case
        net = case.copy_net()
        bus_pos = {int(b): k for k, b in enumerate(net.bus.index)}
        gen_on = net.gen.in_service.to_numpy(dtype=bool)
        slack = {int(b) for b in net.ext_grid.bus[net.ext_grid.in_service.to_numpy(dtype=bool)]}
        pv = {int(b) for b in net.gen.bus[gen_on]} - slack
        load_on = net.load.in_service.to_numpy(dtype=bool)
        have_load = {int(b) for b in net.load.bus[load_on]}
        for b in net.bus.index:
            if int(b) not in slack | pv | have_load:
                pp.create_load(net, int(b), p_mw=0.0, q_mvar=0.0, name=f"pseudo-load {b + 1}")
        self._model_case = Case(case.spec, net, case.devices)
        self._pf = PowerFlow(self._model_case, validate=False)
        self._n_bus = len(bus_pos)
        load_on = net.load.in_service.to_numpy(dtype=bool)
        self._load_bus = np.array([bus_pos[int(b)] for b in net.load.bus], dtype=np.int64)
        self._base_load_p = np.where(load_on, net.load.p_mw.to_numpy(dtype=float), 0.0)
        self._base_load_q = np.where(load_on, net.load.q_mvar.to_numpy(dtype=float), 0.0)
        self._base_gen_p = net.gen.p_mw.to_numpy(dtype=float)
        self._sgen_p = net.sgen.p_mw.to_numpy(dtype=float)
        sgen_on = net.sgen.in_service.to_numpy(dtype=bool)
        self._fixed_p = np.zeros(self._n_bus)
        self._fixed_q = np.zeros(self._n_bus)
        sgen_bus = [bus_pos[int(b)] for b in net.sgen.bus]
        np.add.at(self._fixed_p, sgen_bus, np.where(sgen_on, self._sgen_p, 0.0))
        np.add.at(self._fixed_q, sgen_bus, np.where(sgen_on, net.sgen.q_mvar.to_numpy(), 0.0))
        self._bat_bus = np.array([bus_pos[b.bus - 1] for b in case.batteries], dtype=np.int64)
        kind = np.zeros(self._n_bus, dtype=np.int8)  # 0 PQ, 1 PV, 2 slack
        kind[[bus_pos[b] for b in pv]] = 1
        kind[[bus_pos[b] for b in slack]] = 2
        self._bus_kind = kind
        first_load: dict[int, int] = {}
        for k in np.flatnonzero(load_on):
            first_load.setdefault(int(self._load_bus[k]), int(k))
        self._pq_load = first_load  # bus position -> the load row taking the residual demand
        gens: dict[int, list[int]] = defaultdict(list)
        for k in np.flatnonzero(gen_on):
            gens[bus_pos[int(net.gen.bus.iat[k])]].append(int(k))
        self._pv_gens = {b: g for b, g in gens.items() if kind[b] == 1}  # first takes the P
        self._point: _OperatingPoint | None = None
        self._branch_names = PowerFlow.branch_names(case)
        self._have_point = False

    def set_operating_point(self, estimate: StateEstimate, settings: DeviceSettings) -> None:
        """Fix the loads/generation of the hour from the estimate.

        The estimate's bus injections, net of the devices' own P/Q under ``settings`` (the
        settings in force when the telemetry was taken) and of the fixed static generation,
        become the loads of PQ buses and the generation of PV buses (see the module docstring).
        A non-converged estimate (or NaN injections on live buses) leaves no usable operating
        point: every :meth:`predict` then returns ``converged=False`` until the next call.

        Args:
            estimate: the state estimate of the hour.
            settings: the device states the estimate was made under.

        Raises:
            InputError: ``settings`` or the estimate's shapes do not fit the case.
        """
        check_settings(self.case, settings)
        outages = check_branches(self.case, estimate.out_of_service)
        if estimate.bus_p_mw.shape != (self._n_bus,) or estimate.bus_q_mvar.shape != (self._n_bus,):
            raise InputError(f"estimate: expected ({self._n_bus},) bus injections")
        self._have_point = True
        p = np.asarray(estimate.bus_p_mw, dtype=float).copy()
        q = np.asarray(estimate.bus_q_mvar, dtype=float).copy()
        if not estimate.converged or np.isnan(p).all():
            logger.warning("no operating point: the state estimate did not converge")
            self._point = None
            return
        # buses cut off from the slack (NaN) carry nothing; the power flow reports the island
        p, q = np.nan_to_num(p), np.nan_to_num(q)
        np.subtract.at(p, self._bat_bus, np.asarray(settings.battery_p_mw, dtype=float))
        np.subtract.at(q, self._bat_bus, np.asarray(settings.battery_q_mvar, dtype=float))
        p -= self._fixed_p
        q -= self._fixed_q
        kind = self._bus_kind
        load_p = np.zeros_like(self._base_load_p)
        load_q = np.zeros_like(self._base_load_q)
        for b, k in self._pq_load.items():
            if kind[b] == 0:
                load_p[k], load_q[k] = -p[b], -q[b]
        at_pq = (kind[self._load_bus] == 0) & (self._base_load_p > 0)
        base = float(self._base_load_p[at_pq].sum())
        estimated = float(sum(-p[b] for b, k in self._pq_load.items() if at_pq[k]))
        scale = estimated / base if base > 0 and estimated > 0 else 1.0
        fixed = kind[self._load_bus] != 0
        load_p[fixed] = scale * self._base_load_p[fixed]
        load_q[fixed] = scale * self._base_load_q[fixed]
        bus_load_p = np.zeros(self._n_bus)
        np.add.at(bus_load_p, self._load_bus, load_p)
        gen_p = self._base_gen_p.copy()
        for b, rows in self._pv_gens.items():
            gen_p[rows] = 0.0
            gen_p[rows[0]] = p[b] + bus_load_p[b]
        self._point = _OperatingPoint(
            load_p.tolist(),
            load_q.tolist(),
            gen_p.tolist(),
            self._sgen_p.tolist() if len(self._sgen_p) else None,
            outages,
        )

    def predict(self, settings: DeviceSettings) -> Prediction:
        """Predict the grid at the operating point after applying ``settings``.

        Args:
            settings: candidate device states (capacitors, taps, battery P/Q).

        Returns:
            The predicted voltages, losses and load; ``converged=False`` (NaN voltages) when
            the power flow diverges, the grid islands or no operating point is available.

        Raises:
            InputError: invalid settings, or no :meth:`set_operating_point` call yet.
        """
        if not self._have_point:
            raise InputError("grid model: no operating point (call set_operating_point first)")
        check_settings(self.case, settings)
        op = self._point
        if op is None:
            return Prediction(False, np.full(self._n_bus, np.nan), float("nan"), float("nan"))
        vm, losses = self._pf.solve_lean(
            list(settings.tap_pos),
            list(settings.cap_on),
            list(settings.battery_p_mw),
            list(settings.battery_q_mvar),
            op.load_p_mw,
            op.load_q_mvar,
            op.gen_p_mw,
            op.outages,
            op.sgen_p_mw,
        )
        load = self._pf.load_mw()
        if vm is None:
            return Prediction(False, np.full(self._n_bus, np.nan), float("nan"), load)
        return Prediction(True, vm, losses, load)

    # -- for state evaluation and RID --------------------------------------------------------
    @property
    def branch_names(self) -> dict[tuple[str, int], str]:
        """``(element, pandapower index)`` → branch name, every line and transformer."""
        return self._branch_names

    def _setpoints(self, settings: DeviceSettings) -> Setpoints | None:
        op = self._point
        if op is None:
            return None
        return Setpoints(
            tap_pos=np.asarray(settings.tap_pos, dtype=np.int64),
            cap_on=np.asarray(settings.cap_on, dtype=bool),
            battery_p_mw=np.asarray(settings.battery_p_mw, dtype=float),
            battery_q_mvar=np.asarray(settings.battery_q_mvar, dtype=float),
            load_p_mw=np.asarray(op.load_p_mw, dtype=float),
            load_q_mvar=np.asarray(op.load_q_mvar, dtype=float),
            gen_p_mw=np.asarray(op.gen_p_mw, dtype=float),
            outages=op.outages,
            sgen_p_mw=np.asarray(op.sgen_p_mw or [], dtype=float),
        )

    def branch_loading(
        self, settings: DeviceSettings
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """(loading %, current kA) of every branch at the operating point (NaN if diverged).

        Both (n_branch,), in :attr:`branch_names` order (lines, then transformers).
        """
        n = len(self.branch_names)
        sp = self._setpoints(settings)
        if sp is None:
            return np.full(n, np.nan), np.full(n, np.nan)
        r = self._pf.solve(sp)
        if not r.converged:
            return np.full(n, np.nan), np.full(n, np.nan)
        return np.asarray(r.loading_percent, dtype=float), np.asarray(r.i_ka, dtype=float)

    def solved_net(self, settings: DeviceSettings) -> pp.pandapowerNet | None:
        """A pandapower net of the operating point under ``settings``, solved (for RID).

        Solved with ``runpp`` (Q limits enforced, as RID's offline tables are); None when there
        is no operating point or the power flow diverges.
        """
        sp = self._setpoints(settings)
        if sp is None:
            return None
        net = apply_to_net(self._model_case, sp)
        try:
            pp.runpp(net, enforce_q_lims=True, tolerance_mva=1e-8, numba=False)
        except pp.LoadflowNotConverged:
            return None
        return net
