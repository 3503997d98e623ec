r"""Operating point, MATPOWER derivatives and the factorised NR Jacobian (RID.md §2.2).

Pure array code: the grid layer builds an :class:`OperatingPoint` from lightsim2grid or
pandapower; :func:`factorize` builds J once (sparse LU, never a dense inverse) and
:func:`sandwich` evaluates ``C J⁻¹ B`` by forward or adjoint solves.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.linalg import SuperLU, splu

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


@dataclass(frozen=True)
class OperatingPoint:
    """A solved AC power flow, as plain arrays (internal bus numbering 0..nb-1, per unit).

    Attributes:
        ybus: bus admittance matrix, csr complex, shape (nb, nb), p.u.
        v: complex bus voltages, shape (nb,), p.u.
        ref: reference (slack) bus indices, shape (n_ref,).
        pv: PV bus indices after Q-limit enforcement, shape (n_pv,).
        pq: PQ bus indices after Q-limit enforcement, shape (n_pq,).
        sn_mva: system base S_b, MVA.
        f_bus: branch from-bus indices, shape (nl,).
        t_bus: branch to-bus indices, shape (nl,).
        y_series: branch series admittance y_s, complex, shape (nl,), p.u.
        b_charging: total line charging susceptance b_c, shape (nl,), p.u.
        tap_ratio: off-nominal tap ratio τ at the from end (1.0 for lines), shape (nl,).
        shift_rad: phase shift φ, shape (nl,), rad.
        rate_a_mva: long-term rating, shape (nl,), MVA (0 = unrated).
        in_service: branch status, shape (nl,), bool.
        g_charging: total branch shunt conductance, shape (nl,), p.u. (None = 0).
        bus_ids: external bus label of each internal bus, shape (nb,) (None = 0..nb-1).
    """

    ybus: sp.csr_matrix
    v: ComplexArray
    ref: IntArray
    pv: IntArray
    pq: IntArray
    sn_mva: float
    f_bus: IntArray
    t_bus: IntArray
    y_series: ComplexArray
    b_charging: FloatArray
    tap_ratio: FloatArray
    shift_rad: FloatArray
    rate_a_mva: FloatArray
    in_service: NDArray[np.bool_]
    g_charging: FloatArray | None = None
    bus_ids: IntArray | None = None

    @property
    def nb(self) -> int:
        """Number of buses."""
        return int(self.v.shape[0])

    @property
    def nl(self) -> int:
        """Number of branches."""
        return int(self.f_bus.shape[0])

    @property
    def pvpq(self) -> IntArray:
        """PV then PQ buses (the angle variables of x)."""
        return np.concatenate([self.pv, self.pq]).astype(np.int64)

    def branch_admittances(self) -> tuple[ComplexArray, ComplexArray, ComplexArray, ComplexArray]:
        """Return the π-model entries (Yff, Yft, Ytf, Ytt), each (nl,), 0 if out of service."""
        stat = self.in_service.astype(float)
        g = np.zeros(self.nl) if self.g_charging is None else self.g_charging
        ys = stat * self.y_series
        yc = stat * (g + 1j * self.b_charging)
        tap = self.tap_ratio * np.exp(1j * self.shift_rad)
        ytt = ys + yc / 2
        yff = ytt / (tap * np.conj(tap))
        yft = -ys / np.conj(tap)
        ytf = -ys / tap
        return yff, yft, ytf, ytt

    def yf_yt(self) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """Branch admittance matrices Yf, Yt (I_f = Yf V), each csr shape (nl, nb)."""
        yff, yft, ytf, ytt = self.branch_admittances()
        i = np.concatenate([np.arange(self.nl), np.arange(self.nl)])
        j = np.concatenate([self.f_bus, self.t_bus])
        shape = (self.nl, self.nb)
        yf = sp.csr_matrix((np.concatenate([yff, yft]), (i, j)), shape=shape)
        yt = sp.csr_matrix((np.concatenate([ytf, ytt]), (i, j)), shape=shape)
        return yf, yt


def dsbus_dv(ybus: sp.spmatrix, v: ComplexArray) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    r"""MATPOWER ``dSbus_dV`` in polar form.

    .. math::
        \partial S/\partial\theta = j\,\mathrm{diag}(V)\,
        \overline{\mathrm{diag}(I) - Y\mathrm{diag}(V)},\quad
        \partial S/\partial|V| = \mathrm{diag}(V)\,\overline{Y\mathrm{diag}(V/|V|)}
        + \overline{\mathrm{diag}(I)}\,\mathrm{diag}(V/|V|)

    Args:
        ybus: shape (nb, nb), p.u.
        v: complex voltages, shape (nb,).

    Returns:
        (dS_dVa, dS_dVm), csr complex, each shape (nb, nb), p.u. per rad / per p.u.
    """
    Y = sp.csr_matrix(ybus)
    ibus = Y @ v
    dv = sp.diags(v)
    dvn = sp.diags(v / np.abs(v))
    di = sp.diags(ibus)
    ds_dva = 1j * dv @ (di - Y @ dv).conj()
    ds_dvm = dv @ (Y @ dvn).conj() + di.conj() @ dvn
    return sp.csr_matrix(ds_dva), sp.csr_matrix(ds_dvm)


def dsbr_dv(
    op: OperatingPoint,
) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix, sp.csr_matrix, ComplexArray, ComplexArray]:
    r"""MATPOWER ``dSbr_dV`` (polar): branch-flow derivatives at both ends.

    Returns:
        (dSf_dVa, dSf_dVm, dSt_dVa, dSt_dVm, Sf, St); matrices csr complex shape (nl, nb),
        flows complex shape (nl,), all p.u.
    """
    yf, yt = op.yf_yt()
    v = op.v
    vnorm = v / np.abs(v)
    dv = sp.diags(v)
    dvn = sp.diags(vnorm)
    out = []
    flows = []
    for ybr, bus in ((yf, op.f_bus), (yt, op.t_bus)):
        ibr = ybr @ v
        cb = sp.csr_matrix((np.ones(op.nl), (np.arange(op.nl), bus)), shape=(op.nl, op.nb))
        dib = sp.diags(ibr)
        dvb = sp.diags(v[bus])
        ds_dva = 1j * (dib.conj() @ cb @ dv - dvb @ (ybr @ dv).conj())
        ds_dvm = dvb @ (ybr @ dvn).conj() + dib.conj() @ cb @ dvn
        out.extend([sp.csr_matrix(ds_dva), sp.csr_matrix(ds_dvm)])
        flows.append(v[bus] * np.conj(ibr))
    return out[0], out[1], out[2], out[3], flows[0], flows[1]


@dataclass(frozen=True)
class JacobianBlocks:
    """NR Jacobian blocks (RID.md §2.2), csr real.

    Attributes:
        j_pt: J_Pθ, shape (npvpq, npvpq).
        j_pv: J_PV, shape (npvpq, npq).
        j_qt: J_Qθ, shape (npq, npvpq).
        j_qv: J_QV, shape (npq, npq).
    """

    j_pt: sp.csr_matrix
    j_pv: sp.csr_matrix
    j_qt: sp.csr_matrix
    j_qv: sp.csr_matrix


def jacobian_blocks(op: OperatingPoint) -> JacobianBlocks:
    """The four NR Jacobian blocks of ``op`` (polar, per unit)."""
    ds_dva, ds_dvm = dsbus_dv(op.ybus, op.v)
    pvpq, pq = op.pvpq, op.pq
    re_a, im_a = ds_dva.real.tocsr(), ds_dva.imag.tocsr()
    re_m, im_m = ds_dvm.real.tocsr(), ds_dvm.imag.tocsr()
    return JacobianBlocks(
        j_pt=re_a[pvpq][:, pvpq],
        j_pv=re_m[pvpq][:, pq],
        j_qt=im_a[pq][:, pvpq],
        j_qv=im_m[pq][:, pq],
    )


def jacobian(op: OperatingPoint) -> sp.csc_matrix:
    """Full NR Jacobian ``[[J_Pθ, J_PV], [J_Qθ, J_QV]]``, csc shape (npvpq + npq,)*2."""
    b = jacobian_blocks(op)
    return sp.csc_matrix(sp.bmat([[b.j_pt, b.j_pv], [b.j_qt, b.j_qv]]))


@dataclass(frozen=True)
class JacobianFactor:
    """A sparse LU of J plus the maps from buses to positions in x.

    Attributes:
        op: the operating point.
        J: the Jacobian, csc shape (nx, nx).
        lu: its SuperLU factorisation.
        pos_theta: position of θ_k in x per bus (-1 for the reference), shape (nb,).
        pos_vm: position of |V|_k in x per bus (-1 unless PQ), shape (nb,).
    """

    op: OperatingPoint
    J: sp.csc_matrix = field(repr=False)
    lu: SuperLU = field(repr=False)
    pos_theta: IntArray = field(repr=False)
    pos_vm: IntArray = field(repr=False)

    @property
    def nx(self) -> int:
        """Dimension of x."""
        return int(self.J.shape[0])

    def solve(self, rhs: FloatArray) -> FloatArray:
        """``J⁻¹ rhs`` for rhs shape (nx,) or (nx, k)."""
        return np.asarray(self.lu.solve(np.asarray(rhs, dtype=float)))

    def solve_t(self, rhs: FloatArray) -> FloatArray:
        """``J⁻ᵀ rhs`` for rhs shape (nx,) or (nx, k)."""
        return np.asarray(self.lu.solve(np.asarray(rhs, dtype=float), trans="T"))


def factorize(op: OperatingPoint) -> JacobianFactor:
    """Build and factorise the NR Jacobian of ``op`` (once per operating point)."""
    J = jacobian(op)
    pvpq, pq = op.pvpq, op.pq
    pos_theta = -np.ones(op.nb, dtype=np.int64)
    pos_theta[pvpq] = np.arange(pvpq.size)
    pos_vm = -np.ones(op.nb, dtype=np.int64)
    pos_vm[pq] = pvpq.size + np.arange(pq.size)
    return JacobianFactor(op, J, splu(J), pos_theta, pos_vm)


def sandwich(fac: JacobianFactor, C: sp.spmatrix, B: sp.spmatrix) -> FloatArray:
    """``C J⁻¹ B`` as a dense (k, q) array, by forward or adjoint solves (whichever is fewer).

    Args:
        fac: factorised Jacobian.
        C: output rows over x, shape (k, nx).
        B: right-hand sides, shape (nx, q).
    """
    k, q = C.shape[0], B.shape[1]
    if k == 0 or q == 0:
        return np.zeros((k, q))
    if k <= q:
        Y = fac.solve_t(np.asarray(sp.csc_matrix(C).T.toarray()))
        return np.asarray((sp.csr_matrix(B).T @ Y).T)
    X = fac.solve(np.asarray(sp.csc_matrix(B).toarray()))
    return np.asarray(sp.csr_matrix(C) @ X)
