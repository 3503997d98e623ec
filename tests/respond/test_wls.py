"""SparseWLS is pandapower's WLSAlgorithm, its final matrices sparse.

The expected answers are pandapower's own class run on a copy of the same input: the same
state bit for bit, the same iteration count and outcome, and the same H, h(x), r and gain.
"""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pandapower as pp
import pandapower.networks as pn
import pytest
from pandapower.estimation.algorithm.base import WLSAlgorithm
from pandapower.estimation.ppc_conversion import pp2eppci
from scipy.sparse import issparse

from gridresponder.respond.wls import SparseWLS


def _measured(net: pp.pandapowerNet, rng: np.random.Generator, currents: bool = False) -> None:
    """|V|, P and Q at every bus, P/Q at both ends of every line, all noisy."""
    pp.runpp(net)
    for b in net.bus.index:
        pp.create_measurement(
            net, "v", "bus", net.res_bus.vm_pu[b] + rng.normal(0, 0.004), 0.004, b
        )
    for b in net.bus.index:
        pp.create_measurement(net, "p", "bus", net.res_bus.p_mw[b] + rng.normal(0, 1), 1.0, b)
        pp.create_measurement(net, "q", "bus", net.res_bus.q_mvar[b] + rng.normal(0, 1), 1.0, b)
    for i in net.line.index:
        for side in ("from", "to"):
            for mt, unit in (("p", "mw"), ("q", "mvar")):
                v = net.res_line.at[i, f"{mt}_{side}_{unit}"] + rng.normal(0, 1)
                pp.create_measurement(net, mt, "line", v, 1.0, i, side=side)
    if currents:
        for i in net.line.index[:5]:
            v = net.res_line.at[i, "i_from_ka"]
            pp.create_measurement(
                net, "i", "line", v * 1000 + rng.normal(0, 1), 1.0, i, side="from"
            )


def _input(net: pp.pandapowerNet):  # noqa: ANN202 (pandapower's ExtendedPPCI)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return pp2eppci(net, algorithm="wls")[2]


def _both(eppci, max_iterations: int = 50):  # noqa: ANN001, ANN202
    ours, theirs = SparseWLS(1e-6, max_iterations), WLSAlgorithm(1e-6, max_iterations)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        e_ours = ours.estimate(copy.deepcopy(eppci))
        e_theirs = theirs.estimate(copy.deepcopy(eppci))
    return ours, e_ours, theirs, e_theirs


@pytest.mark.parametrize("make", [pn.case9, pn.case118], ids=["case9", "case118"])
def test_the_state_and_the_matrices_are_pandapowers(make) -> None:  # noqa: ANN001
    net = make()
    _measured(net, np.random.default_rng(1))
    ours, e_ours, theirs, e_theirs = _both(_input(net))
    assert ours.successful and theirs.successful
    assert ours.iterations == theirs.iterations
    np.testing.assert_array_equal(e_ours.E, e_theirs.E)
    np.testing.assert_array_equal(ours.hx, theirs.hx)
    np.testing.assert_array_equal(ours.r, theirs.r)
    for name in ("H", "Gm", "R_inv"):
        assert issparse(getattr(ours, name)), name
        np.testing.assert_array_equal(getattr(ours, name).toarray(), getattr(theirs, name))


def test_an_iteration_cap_fails_as_pandapowers_does() -> None:
    net = pn.case118()
    _measured(net, np.random.default_rng(2))
    ours, e_ours, theirs, e_theirs = _both(_input(net), max_iterations=1)
    assert not ours.successful and not theirs.successful
    assert ours.iterations == theirs.iterations == 1
    np.testing.assert_array_equal(e_ours.E, e_theirs.E)
    assert ours.H is None and ours.hx is None  # nothing kept for the bad-data tests


def test_too_few_measurements_is_pandapowers_unobservable_error() -> None:
    net = pn.case9()
    for b in net.bus.index[:4]:
        pp.create_measurement(net, "v", "bus", 1.0, 0.01, b)
    with pytest.raises(UserWarning, match="not observable|Measurements available"):
        SparseWLS(1e-6, 10).estimate(_input(net))


def test_current_magnitudes_are_estimated_as_pandapower_does() -> None:
    net = pn.case9()
    _measured(net, np.random.default_rng(3), currents=True)
    eppci = _input(net)
    ours, e_ours, theirs, e_theirs = _both(eppci)
    assert ours.successful and theirs.successful
    np.testing.assert_array_equal(e_ours.E, e_theirs.E)
    # pandapower drops current magnitudes at the first iteration when its flag says so (this
    # pandapower never sets it): that case is left to its own class
    eppci.any_i_meas = True
    ours, e_ours, theirs, e_theirs = _both(eppci)
    np.testing.assert_array_equal(e_ours.E, e_theirs.E)
    assert not issparse(ours.H)


def test_a_standard_deviation_below_pandapowers_floor_is_floored_as_pandapower_does() -> None:
    net = pn.case9()
    _measured(net, np.random.default_rng(4))
    net.measurement.loc[net.measurement.index[0], "std_dev"] = 1e-8  # |V| at bus 0, pu
    eppci = _input(net)
    assert np.min(eppci.r_cov) < 1e-5
    ours, e_ours, theirs, e_theirs = _both(eppci)
    assert ours.successful and theirs.successful
    np.testing.assert_array_equal(e_ours.E, e_theirs.E)
    np.testing.assert_array_equal(ours.R_inv.diagonal(), np.diag(theirs.R_inv))
