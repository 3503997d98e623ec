r"""Sensitivity kernels over a solved AC operating point (RID.md §2), pure array code.

Polar Newton–Raphson variables are :math:`x = [\theta_{pv\cup pq}; |V|_{pq}]` and mismatches
:math:`F = [P_{pv\cup pq}; Q_{pq}]` with :math:`F = S_{calc}(x) - S_{spec}`. Every AC
sensitivity is :math:`\partial y/\partial u = C\,J^{-1} B + D`: an output row block C (over x),
a right-hand side block B (one column per controller, ``J dx = B du``) and a direct term D.
J is factorised once with :func:`scipy.sparse.linalg.splu`; no dense inverse is ever formed.
When there are fewer outputs than controllers the adjoint ``Jᵀ Y = Cᵀ`` is solved instead.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from gridresponder.rid.jacobian import (
    ComplexArray,
    FloatArray,
    IntArray,
    JacobianBlocks,
    JacobianFactor,
    OperatingPoint,
    dsbr_dv,
    dsbus_dv,
    factorize,
    jacobian,
    jacobian_blocks,
    sandwich,
)

__all__ = [
    "ComplexArray",
    "FloatArray",
    "IntArray",
    "JacobianBlocks",
    "JacobianFactor",
    "OperatingPoint",
    "dpf_dp_ac",
    "dpf_dq_ac",
    "dsbr_dv",
    "dsbus_dv",
    "dvdp",
    "dvdq",
    "dvdq_schur",
    "dvdtap",
    "dvdvset",
    "dsbus_dtap",
    "dy_dtap_entries",
    "dybus_dtap",
    "factorize",
    "injection_rhs",
    "jacobian",
    "jacobian_blocks",
    "pf_rows",
    "ptdf_dc",
    "sandwich",
    "tap_rhs",
    "vm_rows",
    "vset_rhs",
]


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


def dy_dtap_entries(
    op: OperatingPoint, branches: IntArray
) -> tuple[ComplexArray, ComplexArray, ComplexArray]:
    r"""Nonzero entries of ∂Ybus/∂τ per branch: (dY_ff, dY_ft, dY_tf), each shape (k,).

    ``∂Y_ff/∂τ = −2 Y_tt/τ³``, ``∂Y_ft/∂τ = y_s/(τ² e^{−jφ})``, ``∂Y_tf/∂τ = y_s/(τ² e^{jφ})``,
    ``∂Y_tt/∂τ = 0``.
    """
    k = np.asarray(branches, dtype=np.int64)
    g = np.zeros(k.size) if op.g_charging is None else op.g_charging[k]
    stat = op.in_service[k].astype(float)
    ys = stat * op.y_series[k]
    ytt = ys + stat * (g + 1j * op.b_charging[k]) / 2
    tau, phi = op.tap_ratio[k], op.shift_rad[k]
    return -2 * ytt / tau**3, ys / (tau**2 * np.exp(-1j * phi)), ys / (tau**2 * np.exp(1j * phi))


def dybus_dtap(op: OperatingPoint, branch: int) -> sp.csr_matrix:
    """∂Ybus/∂τ for one branch, csr complex shape (nb, nb)."""
    dff, dft, dtf = dy_dtap_entries(op, np.array([branch]))
    f, t = int(op.f_bus[branch]), int(op.t_bus[branch])
    vals = np.concatenate([dff, dft, dtf])
    return sp.csr_matrix((vals, ([f, f, t], [f, t, f])), shape=(op.nb, op.nb))


def dsbus_dtap(op: OperatingPoint, branches: IntArray) -> sp.csc_matrix:
    """∂S_bus/∂τ = diag(V) conj(∂Y/∂τ V) for each branch, csc complex shape (nb, k)."""
    k = np.asarray(branches, dtype=np.int64)
    dff, dft, dtf = dy_dtap_entries(op, k)
    f, t, v = op.f_bus[k], op.t_bus[k], op.v
    ds_f = v[f] * np.conj(dff * v[f] + dft * v[t])
    ds_t = v[t] * np.conj(dtf * v[f])
    cols = np.arange(k.size)
    return sp.csc_matrix(
        (np.concatenate([ds_f, ds_t]), (np.concatenate([f, t]), np.concatenate([cols, cols]))),
        shape=(op.nb, k.size),
    )


def tap_rhs(fac: JacobianFactor, branches: IntArray) -> sp.csc_matrix:
    r"""RHS ``−∂F/∂τ = −[Re, Im] diag(V) conj(∂Y/∂τ V)`` per branch, shape (nx, k) per ratio."""
    return sp.csc_matrix(-_mismatch_rows(fac, dsbus_dtap(fac.op, branches)))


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
