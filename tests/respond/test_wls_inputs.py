"""pandapower's WLS input kept per measurement structure: refilled, it is pandapower's own.

Expected answers come from pandapower itself: ``pp2eppci`` on the same measurement table (the
conversion the cache skips) and ``pandapower.estimation.estimate`` (its whole estimator), and
from a fresh estimator, which has met no structure before.
"""

from __future__ import annotations

import warnings

import numpy as np
import pandapower as pp
import pandas as pd
import pytest
from pandapower.estimation import estimate as pp_estimate
from pandapower.estimation.ppc_conversion import pp2eppci
from respond_truth import plant_truth
from test_estimation import settings_of, telemetry

from gridresponder.cases import load_case
from gridresponder.respond import wls_inputs
from gridresponder.respond.estimate_types import DeviceSettings, Measurement
from gridresponder.respond.estimation import StateEstimator
from gridresponder.respond.wls_inputs import WlsInputs


def _table(net: pp.pandapowerNet, rng: np.random.Generator) -> None:
    """Every kind of reading pandapower converts: bus v/va/p/q, both ends of lines and trafos."""
    net.measurement = net.measurement.iloc[0:0].copy()
    res = net.res_bus
    for b in net.bus.index:
        pp.create_measurement(net, "v", "bus", res.vm_pu[b] + rng.normal(0, 0.002), 0.002, b)
        pp.create_measurement(net, "va", "bus", res.va_degree[b] + rng.normal(0, 0.1), 0.1, b)
    for b in net.load.bus.unique():
        pp.create_measurement(net, "p", "bus", res.p_mw[b] + rng.normal(0, 0.5), 0.5, b)
        pp.create_measurement(net, "q", "bus", res.q_mvar[b] + rng.normal(0, 0.5), 0.5, b)
    for kind, sides in (("line", ("from", "to")), ("trafo", ("hv", "lv"))):
        for i in net[kind].index:
            for side in sides:
                for mt in ("p", "q"):
                    col = f"{mt}_{side}_{'mw' if mt == 'p' else 'mvar'}"
                    v = net[f"res_{kind}"].at[i, col] + rng.normal(0, 0.5)
                    pp.create_measurement(net, mt, kind, v, 0.5, i, side=side)


def _identities(table: pd.DataFrame) -> list[tuple[object, ...]]:
    """Each row's identity (what the measurement is, without its reading); index = position."""
    assert list(table.index) == list(range(len(table)))
    cols = ["measurement_type", "element_type", "element", "side", "std_dev"]
    return [tuple(r) for r in table[cols].itertuples(index=False)]


def _converted(net: pp.pandapowerNet, zero: list[int]):  # noqa: ANN202 (pandapower's type)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return pp2eppci(net, zero_injection=zero, algorithm="wls")[2]


def test_a_refilled_input_is_pandapowers_conversion_of_the_hour() -> None:
    case = load_case("ieee24")
    net = plant_truth(case, settings_of(case), load_scale=1.05)
    rng = np.random.default_rng(3)
    inputs = WlsInputs()
    n_bus = len(net.bus)
    hours = []
    for _ in range(3):  # the same structure, three hours of readings
        _table(net, rng)
        readings = net.measurement.value.to_numpy(dtype=float)
        vm0, va0 = rng.uniform(0.95, 1.05, n_bus), rng.uniform(-20, 20, n_bus)
        table = net.measurement.copy()
        got = inputs.get("s", net, lambda t=table: (t, _identities(t)), [], readings, vm0, va0)
        hours.append((table, vm0, va0, got))
    assert (inputs.misses, inputs.hits) == (1, 2)
    slack = net.ext_grid.bus.iloc[0]
    for table, vm0, va0, got in hours:
        net.measurement = table
        want = _converted(net, [])
        e = got.eppci
        np.testing.assert_array_equal(e.pp_meas_indices, want.pp_meas_indices)
        np.testing.assert_allclose(e.z, want.z, rtol=1e-13, atol=1e-16)
        np.testing.assert_array_equal(e.r_cov, want.r_cov)
        # the start: each bus at the hour's start, the slack at the model's reference angle
        np.testing.assert_array_equal(e.v_init[got.bus_lookup], vm0)
        va = np.radians(va0)
        va[slack] = np.radians(net.ext_grid.va_degree.iloc[0])
        np.testing.assert_allclose(e.delta_init[got.bus_lookup], va, rtol=0, atol=1e-15)
    first, later = hours[0][3].eppci, hours[1][3].eppci
    assert later.E is not first.E and later.r_cov is not first.r_cov  # what the WLS mutates
    assert later.delta is not first.delta


def test_readings_of_one_kind_with_different_sigmas_refill_as_pandapower_converts() -> None:
    """pandapower's factor for a kind depends on σ in its last digit: it is learned per row."""
    case = load_case("ieee24")
    net = plant_truth(case, settings_of(case))
    _table(net, np.random.default_rng(4))
    lines = net.measurement.index[net.measurement.element_type == "line"]
    net.measurement.loc[lines[::3], "std_dev"] = 1.7  # 0.5 elsewhere
    table = net.measurement.copy()
    readings = table.value.to_numpy(dtype=float)
    start = np.ones(len(net.bus)), np.zeros(len(net.bus))
    inputs = WlsInputs()
    for _ in range(2):  # a miss, then a hit
        got = inputs.get("s", net, lambda: (table, _identities(table)), [], readings, *start)
        np.testing.assert_allclose(got.eppci.z, _converted(net, []).z, rtol=1e-13, atol=1e-16)


def test_a_conversion_that_is_not_linear_in_its_readings_is_refused(monkeypatch) -> None:  # noqa: ANN001
    case = load_case("wscc9")
    net = plant_truth(case, settings_of(case))
    _table(net, np.random.default_rng(0))
    table = net.measurement.copy()
    real = wls_inputs._pp2eppci  # noqa: SLF001

    def offset(net, zero):  # noqa: ANN001, ANN202 (a pandapower that adds to a reading)
        e = real(net, zero)
        if not (net.measurement.value == 1.0).all():  # the conversion, not the probe
            e.z[0] += 1e-3
        return e

    monkeypatch.setattr(wls_inputs, "_pp2eppci", offset)
    start = np.ones(len(net.bus)), np.zeros(len(net.bus))
    with pytest.raises(RuntimeError, match="not linear"):
        WlsInputs().get(
            "a",
            net,
            lambda: (table, _identities(table)),
            [],
            table.value.to_numpy(dtype=float),
            *start,
        )


def test_a_factor_another_conversion_contradicts_is_refused() -> None:
    case = load_case("wscc9")
    net = plant_truth(case, settings_of(case))
    _table(net, np.random.default_rng(0))
    table = net.measurement.copy()
    readings = table.value.to_numpy(dtype=float)
    start = np.ones(len(net.bus)), np.zeros(len(net.bus))
    inputs = WlsInputs()
    inputs.get("a", net, lambda: (table, _identities(table)), [], readings, *start)
    line_p = _identities(table)[int(np.flatnonzero(table.measurement_type == "p")[-1])]
    inputs._factors[line_p] *= 1.5  # noqa: SLF001 (a pandapower that changed its conversion)
    with pytest.raises(RuntimeError, match="not linear"):  # the same measurements
        inputs.get("b", net, lambda: (table, _identities(table)), [], readings, *start)
    wider = table.copy()
    wider.loc[0, "std_dev"] *= 2  # one measurement not met before: a second conversion
    with pytest.raises(RuntimeError, match=r"converts .* by .*, not"):
        inputs.get("c", net, lambda: (wider, _identities(wider)), [], readings, *start)


def test_the_least_recently_used_structure_is_dropped() -> None:
    case = load_case("wscc9")
    net = plant_truth(case, settings_of(case))
    _table(net, np.random.default_rng(0))
    inputs = WlsInputs(capacity=2)
    readings = net.measurement.value.to_numpy(dtype=float)
    start = np.ones(len(net.bus)), np.zeros(len(net.bus))
    table = net.measurement.copy()
    for key in ("a", "b", "a", "c", "a", "b"):  # "b" is dropped by "c"
        inputs.get(key, net, lambda: (table, _identities(table)), [], readings, *start)
    assert (inputs.misses, inputs.hits) == (4, 2)
    with pytest.raises(ValueError, match="capacity"):
        WlsInputs(capacity=0)


def _stale(meas: list[Measurement], label: str) -> list[Measurement]:
    return [
        Measurement(m.kind, m.element_type, m.element, m.side, float("nan"), m.std_dev, m.label)
        if m.label == label
        else m
        for m in meas
    ]


def _falsified(meas: list[Measurement], label: str, by: float) -> list[Measurement]:
    return [
        Measurement(m.kind, m.element_type, m.element, m.side, m.value + by, m.std_dev, m.label)
        if m.label == label
        else m
        for m in meas
    ]


def _sigma(meas: list[Measurement], kind: str, by: float) -> list[Measurement]:
    """Every other reading of ``kind`` with its σ times ``by``."""
    at = [i for i, m in enumerate(meas) if m.kind == kind][::2]
    out = list(meas)
    for i in at:
        m = meas[i]
        out[i] = Measurement(
            m.kind, m.element_type, m.element, m.side, m.value, m.std_dev * by, m.label
        )
    return out


def _unmetered(meas: list[Measurement], line: int) -> list[Measurement]:
    return [m for m in meas if not (m.element_type == "line" and m.element == line)]


def test_a_reused_estimator_estimates_exactly_as_a_fresh_one() -> None:
    """Hours whose structures repeat or differ in one part only: taps, capacitors, batteries,
    a stale reading, bad data, σ, an open line with and without its meters."""
    case = load_case("ieee24")
    rng = np.random.default_rng(5)
    base = settings_of(case, cap_on={0: True}, taps={0: 2})
    moved = settings_of(case, cap_on={0: True}, taps={0: 3})
    capacitor = settings_of(case, cap_on={0: False}, taps={0: 2})
    charging = DeviceSettings(
        base.cap_on, base.tap_pos, (-5.0,) * len(case.batteries), (2.0,) * len(case.batteries)
    )
    reused = StateEstimator(case)
    hours = []
    for k, (s, edit, opened) in enumerate(
        [
            (base, None, ()),
            (base, None, ()),
            (charging, None, ()),  # batteries are not part of the structure
            (moved, None, ()),
            (base, ("stale", "Bus 3 vm_pu"), ()),
            (base, ("false", "Bus 3 vm_pu"), ()),  # removed as bad data: a second structure
            (base, ("false", "Bus 3 vm_pu"), ()),
            (base, None, (11,)),
            (base, None, ()),
            (capacitor, None, ()),  # only a capacitor differs
            (base, ("sigma", "p"), ()),  # only σ differs, of one kind, mixed
            (base, ("sigma", "p"), ()),
            (base, ("unmetered", 11), ()),
            (base, ("unmetered", 11), (11,)),  # only the open branch differs
        ]
    ):
        truth = plant_truth(case, s, load_scale=1.0 + 0.02 * k, open_lines=opened)
        meas = telemetry(truth, rng)
        if edit and edit[0] == "stale":
            meas = _stale(meas, edit[1])
        elif edit and edit[0] == "sigma":
            meas = _sigma(meas, edit[1], 1.7)
        elif edit and edit[0] == "unmetered":
            meas = _unmetered(meas, edit[1])
        elif edit:
            meas = _falsified(meas, edit[1], 0.05)
        branches = [("line", i) for i in opened]
        got = reused.estimate(meas, s, branches)
        want = StateEstimator(case).estimate(meas, s, branches)
        assert got.converged and want.converged
        for name in ("vm_pu", "va_degree", "bus_p_mw", "bus_q_mvar"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
        assert (got.chi2, got.flagged, got.iterations) == (want.chi2, want.flagged, want.iterations)
        assert got.normalized_residuals == want.normalized_residuals
        hours.append(got)
    assert hours[5].flagged == ("Bus 3 vm_pu",)
    assert reused.wls_inputs.hits >= 6  # hours 1, 2, 6 (twice), 8, 11 met theirs before


def test_the_estimate_is_pandapowers_own_estimator_s() -> None:
    """The same readings through ``pandapower.estimation.estimate`` (flat start, no cache)."""
    case = load_case("ieee24")
    s = settings_of(case, taps={0: -2})
    truth = plant_truth(case, s, load_scale=0.95)
    meas = telemetry(truth, np.random.default_rng(2))
    est = StateEstimator(case, max_removals=0)
    for _ in range(2):  # a miss, then a hit
        got = est.estimate(meas, s)
    assert est.wls_inputs.hits == 1
    net = case.copy_net()
    net.trafo.at[case.oltcs[0].trafo_index, "tap_pos"] = -2
    for c in case.capacitors:
        net.shunt.at[c.shunt_index, "in_service"] = False
    side = {"line": {"from": "from", "to": "to"}, "trafo": {"from": "hv", "to": "lv"}}
    for m in meas:
        if m.element_type == "bus":
            value = -m.value if m.kind in ("p", "q") else m.value  # pandapower: load convention
            pp.create_measurement(net, m.kind, "bus", value, m.std_dev, m.element)
        else:
            pp.create_measurement(
                net, m.kind, m.element_type, m.value, m.std_dev, m.element,
                side=side[m.element_type][m.side],
            )  # fmt: skip
    # the estimator's zero-injection buses: nothing connected that injects (no bus P/Q read)
    tables = ("load", "gen", "sgen", "storage", "ext_grid")
    injecting = {int(b) for t in tables for b in net[t].bus}
    zero = [int(b) for b in net.bus.index if int(b) not in injecting]
    assert len(zero) * 2 == got.n_virtual > 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert pp_estimate(net, algorithm="wls", init="flat", tolerance=1e-9, zero_injection=zero)
    np.testing.assert_allclose(got.vm_pu, net.res_bus_est.vm_pu.to_numpy(), rtol=0, atol=1e-7)
    np.testing.assert_allclose(
        got.va_degree, net.res_bus_est.va_degree.to_numpy(), rtol=0, atol=1e-5
    )
