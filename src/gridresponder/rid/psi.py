r"""Assemble Ψ for given controllers and states (RID.md §2.5).

Default **decoupled**: ``Ψ = blockdiag(Ψ_PF, Ψ_VQ)``; flow rows × P channels (DC GSF, or AC
∂P_f/∂P) and voltage rows × Q / tap / V-set channels (AC, from the sparse J). **Coupled**
(option): every entry from the AC linearisation ``C J⁻¹ B + D``.

Units: P columns per MW, Q columns per MVAr, tap columns per unit ratio (× ``step``), V-set
columns per p.u.; flow rows in MW (from end, signed), voltage rows in p.u.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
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
    dy_dtap_entries,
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


def _by_kind(items: Sequence[Controller | State], kinds: tuple[str, ...]) -> dict[str, IntArray]:
    return {
        k: np.array([i for i, it in enumerate(items) if it.kind == k], dtype=np.int64)
        for k in kinds
    }


def _rhs(fac: JacobianFactor, ctrls: list[Controller]) -> sp.csc_matrix:
    """RHS block B (nx, n), one batched kernel call per controller kind."""
    n = len(ctrls)
    if n == 0:
        return sp.csc_matrix((fac.nx, 0))
    idx = np.array([c.index for c in ctrls], dtype=np.int64)
    step = np.array([c.step for c in ctrls], dtype=float)
    blocks, order = [], []
    for kind, pos in _by_kind(ctrls, CONTROLLER_KINDS).items():
        if pos.size == 0:
            continue
        if kind in ("p", "q"):
            blk = injection_rhs(fac, idx[pos], kind) / fac.op.sn_mva
        elif kind == "tap":
            blk = tap_rhs(fac, idx[pos])
        else:
            blk = vset_rhs(fac, idx[pos])
        blocks.append(blk)
        order.append(pos)
    B = sp.csc_matrix(sp.hstack(blocks))
    perm = np.empty(n, dtype=np.int64)
    perm[np.concatenate(order)] = np.arange(n)
    return sp.csc_matrix(B[:, perm] @ sp.diags(step))


def _rows(fac: JacobianFactor, sts: list[State]) -> sp.csr_matrix:
    """Output block C (m, nx): |V| selectors and MW from-end flow rows."""
    m = len(sts)
    if m == 0:
        return sp.csr_matrix((0, fac.nx))
    idx = np.array([s.index for s in sts], dtype=np.int64)
    blocks, order = [], []
    for kind, pos in _by_kind(sts, STATE_KINDS).items():
        if pos.size == 0:
            continue
        blk = vm_rows(fac, idx[pos]) if kind == "v" else pf_rows(fac, idx[pos]) * fac.op.sn_mva
        blocks.append(blk)
        order.append(pos)
    C = sp.csr_matrix(sp.vstack(blocks))
    perm = np.empty(m, dtype=np.int64)
    perm[np.concatenate(order)] = np.arange(m)
    return sp.csr_matrix(C[perm])


def _direct(op: OperatingPoint, sts: list[State], ctrls: list[Controller]) -> FloatArray:
    """Direct terms D (m, n): a V-set bus's own |V|, V-set on flows, a flow's own tap."""
    D = np.zeros((len(sts), len(ctrls)))
    if not sts or not ctrls:
        return D
    sk = np.array([s.kind for s in sts])
    si = np.array([s.index for s in sts], dtype=np.int64)
    ck = np.array([c.kind for c in ctrls])
    ci = np.array([c.index for c in ctrls], dtype=np.int64)
    step = np.array([c.step for c in ctrls], dtype=float)
    vs = (sk == "v")[:, None] & (ck == "vset")[None, :] & (si[:, None] == ci[None, :])
    D[vs] = 1.0
    fl, vset, tap = np.flatnonzero(sk == "flow"), np.flatnonzero(ck == "vset"), ck == "tap"
    if fl.size and vset.size:
        dsf_dvm = dsbr_dv(op)[1]
        D[np.ix_(fl, vset)] = np.asarray(dsf_dvm[si[fl]][:, ci[vset]].real.todense()) * op.sn_mva
    own = (sk == "flow")[:, None] & tap[None, :] & (si[:, None] == ci[None, :])
    if own.any():
        rr, cc = np.nonzero(own)
        dff, dft, _ = dy_dtap_entries(op, ci[cc])
        f, t = op.f_bus[ci[cc]], op.t_bus[ci[cc]]
        dsf = op.v[f] * np.conj(dff * op.v[f] + dft * op.v[t])
        D[rr, cc] = np.real(dsf) * op.sn_mva
    return D * step[None, :]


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
