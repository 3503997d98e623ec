r"""Sensitivity kernels over a solved AC operating point (RID.md §2), pure array code.

Polar Newton–Raphson variables are :math:`x = [\theta_{pv\cup pq}; |V|_{pq}]` and mismatches
:math:`F = [P_{pv\cup pq}; Q_{pq}]` with :math:`F = S_{calc}(x) - S_{spec}`. Every AC
sensitivity is :math:`\partial y/\partial u = C\,J^{-1} B + D`: an output row block C (over x),
a right-hand side block B (one column per controller, ``J dx = B du``) and a direct term D.
J is factorised once with :func:`scipy.sparse.linalg.splu`; no dense inverse is ever formed.
When there are fewer outputs than controllers the adjoint ``Jᵀ Y = Cᵀ`` is solved instead.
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


# ----------------------------------------------------------------------------- blocks
def injection_rhs(fac: JacobianFactor, buses: IntArray, kind: str) -> sp.csc_matrix:
    """RHS of a 1 p.u. P (``kind='p'``) or Q (``'q'``) injection at each bus, shape (nx, k).

    A column is 0 where the bus has no such mismatch (P at the reference; Q at PV / REF).
    """
    pos = fac.pos_theta if kind == "p" else fac.pos_vm
    buses = np.asarray(buses, dtype=np.int64)
    rows = pos[buses]
    ok = rows >= 0
    return sp.csc_matrix(
        (np.ones(int(ok.sum())), (rows[ok], np.flatnonzero(ok))), shape=(fac.nx, buses.size)
    )


def _mismatch_rows(fac: JacobianFactor, ds: ComplexArray | sp.spmatrix) -> sp.csc_matrix:
    """Map a complex bus vector/matrix ΔS (nb, k) to mismatch coordinates [Re P; Im Q], (nx, k)."""
    op = fac.op
    d = sp.csr_matrix(ds.reshape(-1, 1) if isinstance(ds, np.ndarray) and ds.ndim == 1 else ds)
    return sp.csc_matrix(sp.vstack([d.real[op.pvpq], d.imag[op.pq]]))


def vset_rhs(fac: JacobianFactor, buses: IntArray) -> sp.csc_matrix:
    r"""RHS ``−∂F/∂|V_k|`` for voltage set-points at PV/REF buses, shape (nx, k) per p.u."""
    _, ds_dvm = dsbus_dv(fac.op.ybus, fac.op.v)
    return sp.csc_matrix(-_mismatch_rows(fac, ds_dvm[:, np.asarray(buses, dtype=np.int64)]))


def dybus_dtap(op: OperatingPoint, branch: int) -> sp.csr_matrix:
    r"""∂Ybus/∂τ for one branch, csr shape (nb, nb).

    ``∂Y_ff/∂τ = −2 Y_tt/τ³``, ``∂Y_ft/∂τ = y_s/(τ² e^{−jφ})``, ``∂Y_tf/∂τ = y_s/(τ² e^{jφ})``.
    """
    k = int(branch)
    g = 0.0 if op.g_charging is None else float(op.g_charging[k])
    stat = float(op.in_service[k])
    ys = stat * op.y_series[k]
    ytt = ys + stat * (g + 1j * op.b_charging[k]) / 2
    tau, phi = float(op.tap_ratio[k]), float(op.shift_rad[k])
    f, t = int(op.f_bus[k]), int(op.t_bus[k])
    vals = [-2 * ytt / tau**3, ys / (tau**2 * np.exp(-1j * phi)), ys / (tau**2 * np.exp(1j * phi))]
    return sp.csr_matrix((vals, ([f, f, t], [f, t, f])), shape=(op.nb, op.nb))


def tap_rhs(fac: JacobianFactor, branches: IntArray) -> sp.csc_matrix:
    r"""RHS ``−∂F/∂τ = −[Re, Im] diag(V) conj(∂Y/∂τ V)`` per branch, shape (nx, k) per ratio."""
    op = fac.op
    cols = []
    for k in np.asarray(branches, dtype=np.int64):
        dy = dybus_dtap(op, int(k))
        cols.append(op.v * np.conj(dy @ op.v))
    if not cols:
        return sp.csc_matrix((fac.nx, 0))
    return sp.csc_matrix(-_mismatch_rows(fac, np.column_stack(cols)))


def vm_rows(fac: JacobianFactor, buses: IntArray) -> sp.csr_matrix:
    """Selector rows for |V| at each bus, shape (k, nx) (a zero row for PV/REF buses)."""
    rows = fac.pos_vm[np.asarray(buses, dtype=np.int64)]
    ok = rows >= 0
    return sp.csr_matrix(
        (np.ones(int(ok.sum())), (np.flatnonzero(ok), rows[ok])), shape=(rows.size, fac.nx)
    )


def pf_rows(fac: JacobianFactor, branches: IntArray) -> sp.csr_matrix:
    """Rows ``Re(∂S_f/∂x)`` of the from-end MW flow of each branch, shape (k, nx), p.u."""
    op = fac.op
    dsf_dva, dsf_dvm, *_ = dsbr_dv(op)
    br = np.asarray(branches, dtype=np.int64)
    return sp.csr_matrix(sp.hstack([dsf_dva.real[br][:, op.pvpq], dsf_dvm.real[br][:, op.pq]]))


# ----------------------------------------------------------------------------- kernels
def dvdq_schur(op: OperatingPoint, q_buses: IntArray, v_buses: IntArray) -> FloatArray:
    r"""∂|V|/∂Q by the reduced Jacobian (Schur complement), p.u. per MVAr, shape (nv, nq).

    :math:`S_{VQ} = (J_{QV} - J_{Q\theta} J_{P\theta}^{-1} J_{PV})^{-1}`; only the
    requested columns are solved for. Dense in n_pq: for test-size and mid-size systems.
    """
    b = jacobian_blocks(op)
    lu = splu(sp.csc_matrix(b.j_pt))
    red = b.j_qv.toarray() - b.j_qt @ lu.solve(b.j_pv.toarray())
    pos = -np.ones(op.nb, dtype=np.int64)
    pos[op.pq] = np.arange(op.pq.size)
    qp, vp = pos[np.asarray(q_buses)], pos[np.asarray(v_buses)]
    out = np.zeros((vp.size, qp.size))
    okq, okv = qp >= 0, vp >= 0
    if okq.any() and okv.any():
        E = np.zeros((op.pq.size, int(okq.sum())))
        E[qp[okq], np.arange(int(okq.sum()))] = 1.0
        S = np.linalg.solve(red, E)
        out[np.ix_(okv, okq)] = S[vp[okv]]
    return out / op.sn_mva


def dvdq(op: OperatingPoint, q_buses: IntArray, v_buses: IntArray,
         fac: JacobianFactor | None = None) -> FloatArray:  # fmt: skip
    """∂|V|/∂Q from the full sparse J (V–Q block of J⁻¹), p.u. per MVAr, shape (nv, nq)."""
    fac = fac or factorize(op)
    return sandwich(fac, vm_rows(fac, v_buses), injection_rhs(fac, q_buses, "q")) / op.sn_mva


def dvdp(op: OperatingPoint, p_buses: IntArray, v_buses: IntArray,
         fac: JacobianFactor | None = None) -> FloatArray:  # fmt: skip
    """∂|V|/∂P (reference absorbs), p.u. per MW, shape (nv, np)."""
    fac = fac or factorize(op)
    return sandwich(fac, vm_rows(fac, v_buses), injection_rhs(fac, p_buses, "p")) / op.sn_mva


def dvdtap(op: OperatingPoint, branches: IntArray, v_buses: IntArray,
           fac: JacobianFactor | None = None) -> FloatArray:  # fmt: skip
    r"""Analytic ∂|V|/∂τ, p.u. per unit ratio, shape (nv, n_taps) (``dx/dτ = −J⁻¹ ∂F/∂τ``)."""
    fac = fac or factorize(op)
    return sandwich(fac, vm_rows(fac, v_buses), tap_rhs(fac, branches))


def dvdvset(op: OperatingPoint, gen_buses: IntArray, v_buses: IntArray,
            fac: JacobianFactor | None = None) -> FloatArray:  # fmt: skip
    """∂|V|_pq/∂V_set of PV/REF units, p.u./p.u., shape (nv, ng)."""
    fac = fac or factorize(op)
    out = sandwich(fac, vm_rows(fac, v_buses), vset_rhs(fac, gen_buses))
    vb, gb = np.asarray(v_buses), np.asarray(gen_buses)
    out[vb[:, None] == gb[None, :]] = 1.0  # a held bus follows its own set-point
    return out


def dpf_dp_ac(op: OperatingPoint, branches: IntArray, p_buses: IntArray,
              fac: JacobianFactor | None = None) -> FloatArray:  # fmt: skip
    """AC ∂P_f/∂P (reference absorbs), MW/MW, shape (nbr, np)."""
    fac = fac or factorize(op)
    return sandwich(fac, pf_rows(fac, branches), injection_rhs(fac, p_buses, "p"))


def dpf_dq_ac(op: OperatingPoint, branches: IntArray, q_buses: IntArray,
              fac: JacobianFactor | None = None) -> FloatArray:  # fmt: skip
    """AC ∂P_f/∂Q, MW/MVAr, shape (nbr, nq)."""
    fac = fac or factorize(op)
    return sandwich(fac, pf_rows(fac, branches), injection_rhs(fac, q_buses, "q"))


def ptdf_dc(
    op: OperatingPoint,
    branches: IntArray,
    buses: IntArray,
    *,
    slack: int | None = None,
    slack_weights: FloatArray | None = None,
) -> FloatArray:
    r"""DC PTDF / generation shift factors (MATPOWER ``makePTDF``), MW/MW, shape (nbr, nbus).

    ``b = 1/(x τ)``, ``B_f = diag(b) C_ft``, ``B_bus = C_ftᵀ B_f``;
    ``PTDF_s = B_f[:, ≠s] B_bus[≠s, ≠s]⁻¹`` and ``PTDF_w = PTDF_s (I − w 1ᵀ)``.

    Args:
        op: operating point (only topology, x and τ are used; r is ignored).
        branches: monitored branch indices.
        buses: injection bus indices (internal).
        slack: single slack bus (default: the first reference bus).
        slack_weights: distributed slack weights w, shape (nb,), normalised to Σw = 1.
    """
    br = np.asarray(branches, dtype=np.int64)
    bu = np.asarray(buses, dtype=np.int64)
    s = int(op.ref[0]) if slack is None else int(slack)
    on = op.in_service & (op.y_series != 0)
    x = np.zeros(op.nl)
    x[on] = np.imag(1.0 / op.y_series[on])
    b = np.zeros(op.nl)
    b[on] = 1.0 / (x[on] * op.tap_ratio[on])
    idx = np.arange(op.nl)
    cft = sp.csr_matrix(
        (np.concatenate([np.ones(op.nl), -np.ones(op.nl)]),
         (np.concatenate([idx, idx]), np.concatenate([op.f_bus, op.t_bus]))),
        shape=(op.nl, op.nb),
    )  # fmt: skip
    bf = sp.diags(b) @ cft
    bbus = sp.csc_matrix(cft.T @ bf)
    keep = np.flatnonzero(np.arange(op.nb) != s)
    lu = splu(sp.csc_matrix(bbus[keep][:, keep]))
    pos = -np.ones(op.nb, dtype=np.int64)
    pos[keep] = np.arange(keep.size)
    bf_rows = sp.csr_matrix(bf[br][:, keep])
    Y = lu.solve(np.asarray(bf_rows.T.toarray()), trans="T")  # (nb-1, nbr); B_bus symmetric
    out = np.zeros((br.size, bu.size))
    ok = pos[bu] >= 0
    out[:, ok] = Y[pos[bu[ok]]].T
    if slack_weights is not None:
        w = np.asarray(slack_weights, dtype=float)
        w = w / w.sum()
        full = np.zeros((op.nb, br.size))
        full[keep] = Y
        out = out - (w @ full)[:, None]
    return out
