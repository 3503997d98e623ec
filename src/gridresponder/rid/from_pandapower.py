"""Build an :class:`OperatingPoint` from a solved pandapower net (``net._ppc["internal"]``).

Bus types are read from the internal ``ref``/``pv``/``pq`` arrays, which reflect Q-limit
enforcement when ``runpp(enforce_q_lims=True)`` was used (RID.md §2.1).
"""

from __future__ import annotations

import numpy as np
import pandapower as pp
import scipy.sparse as sp
from pandapower.pypower.idx_brch import (
    BR_B,
    BR_G,
    BR_R,
    BR_STATUS,
    BR_X,
    F_BUS,
    RATE_A,
    SHIFT,
    T_BUS,
    TAP,
)

from gridresponder.rid.sensitivity import IntArray, OperatingPoint


def solve_pandapower(net: pp.pandapowerNet, *, enforce_q_lims: bool = True) -> None:
    """Run the reference AC power flow in place (tight tolerance, Q limits by default)."""
    pp.runpp(net, enforce_q_lims=enforce_q_lims, tolerance_mva=1e-10, numba=False)


def operating_point_from_pandapower(net: pp.pandapowerNet) -> OperatingPoint:
    """Read the solved internal ppc of ``net`` into an :class:`OperatingPoint`.

    Args:
        net: a pandapower net on which ``runpp`` has converged.

    Returns:
        The operating point in pandapower's internal bus / branch numbering; ``bus_ids`` holds
        the pandapower bus index of each internal bus.

    Raises:
        ValueError: if the net has no converged power flow.
    """
    ppc = getattr(net, "_ppc", None)
    if not ppc or "internal" not in ppc or not net.converged:
        raise ValueError("the pandapower net has no converged power flow (run runpp first)")
    it = ppc["internal"]
    br = it["branch"]
    tap = np.real(br[:, TAP]).astype(float)
    tap[tap == 0] = 1.0
    lookup = np.asarray(net._pd2ppc_lookups["bus"])  # noqa: SLF001  pandapower: no public API
    nb = it["bus"].shape[0]
    bus_ids = -np.ones(nb, dtype=np.int64)
    labels = np.sort(net.bus.index.to_numpy().astype(np.int64))
    labels = labels[labels < lookup.size]
    internal = lookup[labels]
    ok = (internal >= 0) & (internal < nb)
    # several pandapower buses may merge into one internal bus: keep the lowest label
    for label, ibus in zip(labels[ok][::-1].tolist(), internal[ok][::-1].tolist(), strict=True):
        bus_ids[ibus] = label
    return OperatingPoint(
        ybus=sp.csr_matrix(it["Ybus"]),
        v=np.asarray(it["V"], dtype=np.complex128),
        ref=np.asarray(it["ref"], dtype=np.int64),
        pv=np.asarray(it["pv"], dtype=np.int64),
        pq=np.asarray(it["pq"], dtype=np.int64),
        sn_mva=float(it["baseMVA"]),
        f_bus=np.real(br[:, F_BUS]).astype(np.int64),
        t_bus=np.real(br[:, T_BUS]).astype(np.int64),
        y_series=1.0 / (np.real(br[:, BR_R]) + 1j * np.real(br[:, BR_X])),
        b_charging=np.real(br[:, BR_B]).astype(float),
        tap_ratio=tap,
        shift_rad=np.deg2rad(np.real(br[:, SHIFT]).astype(float)),
        rate_a_mva=np.real(br[:, RATE_A]).astype(float),
        in_service=np.real(br[:, BR_STATUS]) > 0,
        g_charging=np.real(br[:, BR_G]).astype(float),
        bus_ids=bus_ids,
    )


def internal_bus(net: pp.pandapowerNet, pp_bus: int | IntArray) -> IntArray:
    """Internal (ppc) bus index of pandapower bus index/indices ``pp_bus``."""
    lookup = np.asarray(net._pd2ppc_lookups["bus"])  # noqa: SLF001  pandapower: no public API
    return np.atleast_1d(lookup[np.asarray(pp_bus, dtype=np.int64)]).astype(np.int64)


def internal_branch(net: pp.pandapowerNet, element: str, idx: int | IntArray) -> IntArray:
    """Internal branch index of pandapower ``line`` / ``trafo`` row(s) ``idx``; -1 when out.

    pandapower's internal arrays (``_ppc["internal"]``, which :class:`OperatingPoint` is built
    from) keep only in-service branches, in ``_ppc["branch"]`` order: a branch's internal
    index is the number of in-service branches before it. An out-of-service branch has none.

    Args:
        net: solved net.
        element: ``"line"`` or ``"trafo"``.
        idx: pandapower element index (label) or labels.
    """
    start, _ = net._pd2ppc_lookups["branch"][element]  # noqa: SLF001  pandapower: no public API
    table = getattr(net, element)
    pos = table.index.get_indexer(np.atleast_1d(idx))
    if np.any(pos < 0):
        raise ValueError(f"unknown {element} index {idx!r}")
    status = net._ppc["branch"][:, 10].real > 0  # noqa: SLF001  BR_STATUS; pandapower's ppc
    internal = np.cumsum(status) - 1
    k = start + pos
    return np.where(status[k], internal[k], -1).astype(np.int64)


def bus_number(net: pp.pandapowerNet, pp_bus: int) -> int:
    """The case's own 1-based bus number used in names (pandapower index + 1)."""
    return int(pp_bus) + 1
