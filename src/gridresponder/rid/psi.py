r"""Assemble Ψ for given controllers and states (RID.md §2.5).

Default **decoupled**: ``Ψ = blockdiag(Ψ_PF, Ψ_VQ)``; flow rows × P channels (DC GSF, or AC
∂P_f/∂P) and voltage rows × Q / tap / V-set channels (AC, from the sparse J). **Coupled**
(option): every entry from the AC linearisation ``C J⁻¹ B + D``.

Units: P columns per MW, Q columns per MVAr, tap columns per unit ratio (× ``step``), V-set
columns per p.u.; flow rows in MW (from end, signed), voltage rows in p.u.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from gridresponder.rid.sensitivity import (
    FloatArray,
    IntArray,
    JacobianFactor,
    OperatingPoint,
    dsbr_dv,
    dybus_dtap,
    factorize,
    injection_rhs,
    pf_rows,
    ptdf_dc,
    sandwich,
    tap_rhs,
    vm_rows,
    vset_rhs,
)

logger = logging.getLogger(__name__)

CONTROLLER_KINDS = ("q", "p", "tap", "vset")
STATE_KINDS = ("v", "flow")


@dataclass(frozen=True)
class Controller:
    """One control channel.

    Attributes:
        name: unique name, e.g. ``"C7"``, ``"B3:Q"`` (device ``B3``), ``"T2"``.
        kind: ``"q"`` (MVAr injection), ``"p"`` (MW injection), ``"tap"`` (ratio of a branch)
            or ``"vset"`` (voltage set-point of a PV/REF unit, p.u.).
        index: internal bus index (q, p, vset) or internal branch index (tap).
        step: column multiplier (e.g. a tap step 0.00625 ratio, a shunt step in MVAr).
        device: device name for multi-channel aggregation (default: ``name`` before ``:``).
    """

    name: str
    kind: str
    index: int
    step: float = 1.0
    device: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in CONTROLLER_KINDS:
            raise ValueError(f"controller {self.name!r}: unknown kind {self.kind!r}")

    @property
    def device_name(self) -> str:
        """The device this channel belongs to."""
        return self.device if self.device is not None else self.name.split(":")[0]


@dataclass(frozen=True)
class State:
    """One monitored state.

    Attributes:
        name: e.g. ``"V5"`` or ``"F14-16"``.
        kind: ``"v"`` (|V| of a bus, p.u.) or ``"flow"`` (from-end MW flow of a branch).
        index: internal bus index (v) or internal branch index (flow).
    """

    name: str
    kind: str
    index: int

    def __post_init__(self) -> None:
        if self.kind not in STATE_KINDS:
            raise ValueError(f"state {self.name!r}: unknown kind {self.kind!r}")


@dataclass(frozen=True)
class PsiMatrix:
    """Ψ with its labels.

    Attributes:
        psi: shape (m states, n controllers), Δx = Ψ Δu.
        controllers: the n controllers (column order).
        states: the m states (row order).
        coupled: True for the coupled AC Ψ.
        flow_model: ``"dc"`` or ``"ac"`` (flow rows × P columns in the decoupled Ψ).
        slack: single DC slack bus used (internal index), or -1 for a distributed slack.
    """

    psi: FloatArray = field(repr=False)
    controllers: tuple[Controller, ...]
    states: tuple[State, ...]
    coupled: bool = False
    flow_model: str = "dc"
    slack: int = -1

    @property
    def controller_names(self) -> tuple[str, ...]:
        """Column names."""
        return tuple(c.name for c in self.controllers)

    @property
    def state_names(self) -> tuple[str, ...]:
        """Row names."""
        return tuple(s.name for s in self.states)

    @property
    def devices(self) -> dict[str, str]:
        """Channel name -> device name."""
        return {c.name: c.device_name for c in self.controllers}


def violated_buses(op: OperatingPoint, vmin_pu: float = 0.95, vmax_pu: float = 1.05) -> IntArray:
    """PQ buses with |V| < vmin or > vmax (internal indices, ascending)."""
    vm = np.abs(op.v[op.pq])
    return np.sort(op.pq[(vm < vmin_pu) | (vm > vmax_pu)]).astype(np.int64)


def branch_loading(op: OperatingPoint) -> FloatArray:
    """max(|S_f|, |S_t|) / rate_A per branch (0 when unrated or out of service), shape (nl,)."""
    *_, sf, st = dsbr_dv(op)
    s_mva = np.maximum(np.abs(sf), np.abs(st)) * op.sn_mva
    out = np.zeros(op.nl)
    ok = (op.rate_a_mva > 0) & op.in_service
    out[ok] = s_mva[ok] / op.rate_a_mva[ok]
    return out


def overloaded_branches(op: OperatingPoint, threshold: float = 1.0) -> IntArray:
    """Branches with loading > threshold (internal indices, ascending)."""
    return np.flatnonzero(branch_loading(op) > threshold).astype(np.int64)


def _rhs(fac: JacobianFactor, ctrls: list[Controller]) -> sp.csc_matrix:
    cols = []
    for c in ctrls:
        idx = np.array([c.index], dtype=np.int64)
        if c.kind == "p":
            col = injection_rhs(fac, idx, "p") / fac.op.sn_mva
        elif c.kind == "q":
            col = injection_rhs(fac, idx, "q") / fac.op.sn_mva
        elif c.kind == "tap":
            col = tap_rhs(fac, idx)
        else:
            col = vset_rhs(fac, idx)
        cols.append(col * c.step)
    return sp.csc_matrix(sp.hstack(cols)) if cols else sp.csc_matrix((fac.nx, 0))


def _rows(fac: JacobianFactor, sts: list[State]) -> sp.csr_matrix:
    rows = []
    for s in sts:
        idx = np.array([s.index], dtype=np.int64)
        if s.kind == "v":
            rows.append(vm_rows(fac, idx))
        else:
            rows.append(pf_rows(fac, idx) * fac.op.sn_mva)
    return sp.csr_matrix(sp.vstack(rows)) if rows else sp.csr_matrix((0, fac.nx))


def _direct(op: OperatingPoint, sts: list[State], ctrls: list[Controller]) -> FloatArray:
    """Direct terms D: a flow's own tap, a V-set on a flow, a V-set bus's own |V|."""
    D = np.zeros((len(sts), len(ctrls)))
    need_flow = any(s.kind == "flow" for s in sts)
    dsf_dvm = dsbr_dv(op)[1] if need_flow else None
    yf = op.yf_yt()[0] if need_flow else None
    for i, s in enumerate(sts):
        for j, c in enumerate(ctrls):
            if s.kind == "v" and c.kind == "vset" and s.index == c.index:
                D[i, j] = c.step
            elif s.kind == "flow" and c.kind == "vset" and dsf_dvm is not None:
                D[i, j] = dsf_dvm[s.index, c.index].real * op.sn_mva * c.step
            elif s.kind == "flow" and c.kind == "tap" and s.index == c.index and yf is not None:
                dy = dybus_dtap(op, c.index)
                f = int(op.f_bus[s.index])
                dsf = op.v[f] * np.conj((dy[f] @ op.v)[0])
                D[i, j] = float(np.real(dsf)) * op.sn_mva * c.step
    return D


def build_psi(
    op: OperatingPoint,
    controllers: list[Controller] | tuple[Controller, ...],
    states: list[State] | tuple[State, ...],
    *,
    coupled: bool = False,
    flow_model: str = "dc",
    slack: int | None = None,
    slack_weights: NDArray[np.float64] | None = None,
    fac: JacobianFactor | None = None,
) -> PsiMatrix:
    """Assemble Ψ (m states × n controllers) at ``op``.

    Args:
        op: the solved post-event operating point (bus types after Q-limit enforcement).
        controllers: the n control channels (column order).
        states: the m monitored states (row order).
        coupled: use the coupled AC Ψ instead of blockdiag(Ψ_PF, Ψ_VQ).
        flow_model: ``"dc"`` (GSF/PTDF, default) or ``"ac"`` for flow rows × P columns.
        slack: DC single slack bus (internal index; default the first reference bus).
        slack_weights: DC distributed slack weights, shape (nb,).
        fac: a reusable Jacobian factorisation of ``op``.

    Returns:
        The labelled Ψ.
    """
    ctrls, sts = list(controllers), list(states)
    names = [c.name for c in ctrls]
    if len(set(names)) != len(names):
        raise ValueError("controller names must be unique")
    if flow_model not in ("dc", "ac"):
        raise ValueError(f"unknown flow_model {flow_model!r}")
    m, n = len(sts), len(ctrls)
    psi = np.zeros((m, n))
    s_used = -1 if slack_weights is not None else int(op.ref[0] if slack is None else slack)
    need_ac = coupled or flow_model == "ac" or any(c.kind != "p" for c in ctrls)
    fac = fac if fac is not None else (factorize(op) if need_ac and m and n else None)
    if coupled:
        if fac is not None:
            psi = sandwich(fac, _rows(fac, sts), _rhs(fac, ctrls)) + _direct(op, sts, ctrls)
    else:
        fi = [i for i, s in enumerate(sts) if s.kind == "flow"]
        vi = [i for i, s in enumerate(sts) if s.kind == "v"]
        pj = [j for j, c in enumerate(ctrls) if c.kind == "p"]
        qj = [j for j, c in enumerate(ctrls) if c.kind != "p"]
        if fi and pj:
            br = np.array([sts[i].index for i in fi], dtype=np.int64)
            bu = np.array([ctrls[j].index for j in pj], dtype=np.int64)
            step = np.array([ctrls[j].step for j in pj])
            if flow_model == "dc":
                blk = ptdf_dc(op, br, bu, slack=slack, slack_weights=slack_weights)
            else:
                assert fac is not None
                blk = sandwich(fac, _rows(fac, [sts[i] for i in fi]),
                               _rhs(fac, [ctrls[j] for j in pj]))  # fmt: skip
                step = np.ones(len(pj))
            psi[np.ix_(fi, pj)] = blk * step[None, :]
        if vi and qj:
            assert fac is not None
            vs, qs = [sts[i] for i in vi], [ctrls[j] for j in qj]
            blk = sandwich(fac, _rows(fac, vs), _rhs(fac, qs)) + _direct(op, vs, qs)
            psi[np.ix_(vi, qj)] = blk
    logger.debug("built Ψ %dx%d (coupled=%s, flow=%s)", m, n, coupled, flow_model)
    return PsiMatrix(psi, tuple(ctrls), tuple(sts), coupled, flow_model, s_used)
