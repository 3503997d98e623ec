"""BatchPowerFlow against PowerFlow.solve: voltages, branch-sum losses, divergence."""

import numpy as np
import pytest

from gridresponder.cases import load_case
from gridresponder.grid import PowerFlow, Setpoints
from gridresponder.grid.batch import BatchPowerFlow


@pytest.mark.parametrize("case_name", ["wscc9", "ieee24"])
def test_batch_rows_match_independent_single_solves(case_name):
    """Each row equals PowerFlow.solve on the same setpoints; losses from the power balance
    equal the summed branch losses (p_from + p_to) of the full result."""
    case = load_case(case_name)
    n = 3
    batch = BatchPowerFlow(case, n)
    rng = np.random.default_rng(7)
    base = Setpoints.neutral(case)
    nc, nb = len(case.capacitors), len(case.batteries)
    for step in range(6):
        taps = np.array(
            [[rng.integers(o.tap_min, o.tap_max + 1) for o in case.oltcs] for _ in range(n)]
        )
        caps = rng.integers(0, 2, (n, nc))
        bat = rng.uniform(-1.0, 1.0, (n, nb)) * np.array([b.p_max_mw for b in case.batteries])
        scale = rng.uniform(0.6, 1.1, (n, 1))
        lp = (base.load_p_mw * scale).astype(np.float32)
        lq = (base.load_q_mvar * scale).astype(np.float32)
        gp = np.tile(base.gen_p_mw, (n, 1)).astype(np.float32)
        sg = np.tile(base.sgen_p_mw, (n, 1)).astype(np.float32)
        rows = None if step % 2 == 0 else [2, 0, 1]  # all rows in order, or a reordering
        order = list(range(n)) if rows is None else rows
        sol = batch.solve(rows, np.hstack([caps, taps]).astype(float), bat, lp, lq, gp, sg,
                          [frozenset()] * n)  # fmt: skip
        for k, i in enumerate(order):
            ref = PowerFlow(case).solve(
                base.with_(tap_pos=taps[k], cap_on=caps[k].astype(bool),
                           battery_p_mw=bat[k].astype(np.float32).astype(float),
                           load_p_mw=lp[k].astype(float), load_q_mvar=lq[k].astype(float),
                           gen_p_mw=gp[k].astype(float), sgen_p_mw=sg[k].astype(float))
            )  # fmt: skip
            assert ref.converged and sol.converged[k], (step, i)
            np.testing.assert_allclose(sol.vm_pu[k], ref.vm_pu, rtol=0, atol=1e-9)
            assert sol.losses_mw[k] == pytest.approx(ref.losses_mw, abs=1e-6)
            assert sol.load_mw[k] == pytest.approx(ref.load_mw, abs=1e-3)


def test_an_islanding_outage_diverges_its_row_only():
    case = load_case("wscc9")
    batch = BatchPowerFlow(case, 2)
    base = Setpoints.neutral(case)
    trafo = int(case.net.trafo.index[0])
    n_sw = len(case.capacitors) + len(case.oltcs)
    args = (np.zeros((2, n_sw)), np.zeros((2, len(case.batteries))),
            np.tile(base.load_p_mw, (2, 1)).astype(np.float32),
            np.tile(base.load_q_mvar, (2, 1)).astype(np.float32),
            np.tile(base.gen_p_mw, (2, 1)).astype(np.float32),
            np.tile(base.sgen_p_mw, (2, 1)).astype(np.float32))  # fmt: skip
    sol = batch.solve(None, *args, [frozenset(), frozenset({("trafo", trafo)})])
    assert sol.converged.tolist() == [True, False]
    assert np.isnan(sol.vm_pu[1]).all() and np.isnan(sol.losses_mw[1])
    assert np.isfinite(sol.vm_pu[0]).all() and sol.losses_mw[0] > 0
    again = batch.solve(None, *args, [frozenset(), frozenset()])  # restored: converges again
    assert again.converged.all()
    np.testing.assert_allclose(again.vm_pu[1], again.vm_pu[0], rtol=0, atol=1e-9)
