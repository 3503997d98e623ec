"""The control centre's WLS state estimator against pandapower power flows of the true grid.

Expected answers come from ``pandapower.runpp`` on a copy of the case network (the "plant"),
independently of the estimator's model and of lightsim2grid.
"""

from __future__ import annotations

import logging
import time

import numpy as np
import pandapower as pp
import pandas as pd
import pytest
from respond_truth import plant_truth

from gridresponder.cases import Case, load_case
from gridresponder.errors import InputError
from gridresponder.respond.estimate_types import (
    DeviceSettings,
    ElementType,
    Measurement,
    StateEstimate,
)
from gridresponder.respond.estimation import StateEstimator

SIGMA_V = 0.002  # pu
SIGMA_VA = 0.1  # degrees
SIGMA_PQ = 0.5  # MW / MVAr


def settings_of(
    case: Case, cap_on: dict[int, bool] | None = None, taps: dict[int, int] | None = None
) -> DeviceSettings:
    """Device settings: capacitors / taps by position, batteries idle."""
    cap_on, taps = cap_on or {}, taps or {}
    return DeviceSettings(
        cap_on=tuple(cap_on.get(k, False) for k in range(len(case.capacitors))),
        tap_pos=tuple(taps.get(k, 0) for k in range(len(case.oltcs))),
        battery_p_mw=(0.0,) * len(case.batteries),
        battery_q_mvar=(0.0,) * len(case.batteries),
    )


def telemetry(
    net: pp.pandapowerNet, rng: np.random.Generator | None, scale: float = 1.0
) -> list[Measurement]:
    """|V| and angle at every bus, P/Q at the from end of every branch (noise σ·scale)."""

    def noisy(x: float, s: float) -> float:
        return float(x + (rng.normal(0.0, s * scale) if rng is not None else 0.0))

    out = []
    for b in net.bus.index:
        n = b + 1
        out.append(
            Measurement(
                "v", "bus", b, None, noisy(net.res_bus.vm_pu[b], SIGMA_V), SIGMA_V, f"Bus {n} vm_pu"
            )
        )
        out.append(
            Measurement(
                "va",
                "bus",
                b,
                None,
                noisy(net.res_bus.va_degree[b], SIGMA_VA),
                SIGMA_VA,
                f"Bus {n} va_degree",
            )
        )
    branches: tuple[tuple[ElementType, pd.DataFrame, str, str], ...] = (
        ("line", net.res_line, "p_from_mw", "q_from_mvar"),
        ("trafo", net.res_trafo, "p_hv_mw", "q_hv_mvar"),
    )
    for kind, res, p, q in branches:
        for i in res.index:
            pv = 0.0 if np.isnan(res.at[i, p]) else res.at[i, p]
            qv = 0.0 if np.isnan(res.at[i, q]) else res.at[i, q]
            out.append(
                Measurement("p", kind, i, "from", noisy(pv, SIGMA_PQ), SIGMA_PQ, f"{kind} {i} p_mw")
            )
            out.append(
                Measurement(
                    "q", kind, i, "from", noisy(qv, SIGMA_PQ), SIGMA_PQ, f"{kind} {i} q_mvar"
                )
            )
    return out


def injections(net: pp.pandapowerNet) -> tuple[np.ndarray, np.ndarray]:
    """True net injections excluding shunts, generator convention."""
    p = -net.res_bus.p_mw.to_numpy().copy()
    q = -net.res_bus.q_mvar.to_numpy().copy()
    for b, ps, qs in zip(
        net.res_shunt.index.map(net.shunt.bus),
        net.res_shunt.p_mw,
        net.res_shunt.q_mvar,
        strict=True,
    ):
        p[b] += np.nan_to_num(ps)
        q[b] += np.nan_to_num(qs)
    return p, q


@pytest.mark.parametrize("name", ["wscc9", "ieee24"])
def test_noise_free_matches_truth(name: str) -> None:
    case = load_case(name)
    s = settings_of(case, cap_on={0: True}, taps={0: 3, 1: -2})
    truth = plant_truth(case, s, load_scale=1.1)
    est = StateEstimator(case).estimate(telemetry(truth, None), s)
    assert est.converged
    assert np.abs(est.vm_pu - truth.res_bus.vm_pu.to_numpy()).max() < 1e-4
    assert np.abs(est.va_degree - truth.res_bus.va_degree.to_numpy()).max() < 1e-3
    p, q = injections(truth)
    assert np.abs(est.bus_p_mw - p).max() < 0.05
    assert np.abs(est.bus_q_mvar - q).max() < 0.05
    assert est.flagged == ()
    assert est.chi2 < 1e-3 < est.chi2_threshold
    assert est.n_measurements == len(telemetry(truth, None))
    assert len(est.normalized_residuals) == est.n_measurements


@pytest.mark.parametrize("name", ["wscc9", "ieee24"])
def test_noisy_within_three_sigma(name: str) -> None:
    case = load_case(name)
    s = settings_of(case)
    truth = plant_truth(case, s, load_scale=0.9)
    est = StateEstimator(case).estimate(telemetry(truth, np.random.default_rng(7)), s)
    assert est.converged
    assert np.abs(est.vm_pu - truth.res_bus.vm_pu.to_numpy()).max() < 3 * SIGMA_V
    assert est.chi2 <= est.chi2_threshold
    assert est.flagged == ()
    assert est.max_normalized_residual < 4.0
    assert 0.0 < est.median_normalized_residual < est.max_normalized_residual


@pytest.mark.parametrize(("name", "bus"), [("wscc9", 6), ("ieee24", 9)])
def test_falsified_voltage_is_flagged(name: str, bus: int) -> None:
    case = load_case(name)
    s = settings_of(case)
    truth = plant_truth(case, s)
    meas = telemetry(truth, np.random.default_rng(3))
    k = next(i for i, m in enumerate(meas) if m.kind == "v" and m.element == bus)
    m = meas[k]
    meas[k] = Measurement(
        m.kind, m.element_type, m.element, m.side, m.value + 0.04, m.std_dev, m.label
    )
    est = StateEstimator(case).estimate(meas, s)
    assert est.converged
    assert m.label in est.flagged
    assert np.abs(est.vm_pu - truth.res_bus.vm_pu.to_numpy()).max() < 3 * SIGMA_V
    assert est.chi2 <= est.chi2_threshold
    assert est.n_measurements == len(meas) - len(est.flagged)


def test_falsified_without_removal_fails_chi2() -> None:
    case = load_case("wscc9")
    s = settings_of(case)
    truth = plant_truth(case, s)
    meas = telemetry(truth, None)
    m = meas[12]
    meas[12] = Measurement(
        m.kind, m.element_type, m.element, m.side, m.value + 0.04, m.std_dev, m.label
    )
    est = StateEstimator(case, max_removals=0).estimate(meas, s)
    assert est.converged and est.flagged == ()
    assert est.chi2 > est.chi2_threshold
    worst = int(np.argmax(est.normalized_residuals))
    assert worst == 12  # every measurement kept: positions are the input positions


@pytest.mark.parametrize(("name", "line"), [("wscc9", 2), ("ieee24", 10)])
def test_open_line(name: str, line: int) -> None:
    case = load_case(name)
    s = settings_of(case)
    truth = plant_truth(case, s, open_lines=(line,))
    meas = telemetry(truth, None)
    est = StateEstimator(case).estimate(meas, s, open_branches=[("line", line)])
    assert est.converged
    assert est.out_of_service == frozenset({("line", line)})
    assert np.abs(est.vm_pu - truth.res_bus.vm_pu.to_numpy()).max() < 1e-4
    assert est.n_measurements == len(meas) - 2  # the open line's P and Q are not used
    noisy = StateEstimator(case).estimate(
        telemetry(truth, np.random.default_rng(1)), s, open_branches=[("line", line)]
    )
    assert np.abs(noisy.vm_pu - truth.res_bus.vm_pu.to_numpy()).max() < 3 * SIGMA_V


def test_wrong_tap_belief_fails_chi2() -> None:
    case = load_case("wscc9")
    true_s = settings_of(case, taps={0: 8})
    truth = plant_truth(case, true_s)
    est = StateEstimator(case, max_removals=0).estimate(telemetry(truth, None), settings_of(case))
    assert est.converged and est.chi2 > est.chi2_threshold


def test_nan_measurements_are_not_used() -> None:
    case = load_case("wscc9")
    s = settings_of(case)
    truth = plant_truth(case, s)
    meas = telemetry(truth, None)
    stale = [
        Measurement(m.kind, m.element_type, m.element, m.side, float("nan"), m.std_dev, m.label)
        if m.kind == "va" and m.element > 0
        else m
        for m in meas
    ]
    est = StateEstimator(case).estimate(stale, s)
    assert est.converged
    assert est.n_measurements == len(meas) - 8
    assert np.abs(est.vm_pu - truth.res_bus.vm_pu.to_numpy()).max() < 1e-4


def test_zero_injection_virtual_measurements() -> None:
    case = load_case("wscc9")  # buses 4, 6, 8 (indices 3, 5, 7) carry nothing
    s = settings_of(case)
    truth = plant_truth(case, s)
    est = StateEstimator(case).estimate(telemetry(truth, None), s)
    assert est.n_virtual == 6
    assert np.abs(est.bus_p_mw[[3, 5, 7]]).max() < 1e-3


def test_unobservable_is_not_converged() -> None:
    case = load_case("wscc9")
    s = settings_of(case)
    truth = plant_truth(case, s)
    meas = [m for m in telemetry(truth, None) if m.kind == "v"][:3]
    est = StateEstimator(case).estimate(meas, s)
    assert isinstance(est, StateEstimate)
    assert not est.converged
    assert np.isnan(est.vm_pu).all() and est.normalized_residuals == ()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kind": "x"}, "unknown measurement kind"),
        ({"std_dev": 0.0}, "std_dev"),
        ({"std_dev": float("nan")}, "std_dev"),
        ({"side": "from"}, "side None"),
        ({"element_type": "line", "side": None, "kind": "p"}, "side from/to"),
        ({"element_type": "line", "side": "from"}, "on a bus only"),
        ({"value": float("inf")}, "infinite"),
    ],
)
def test_bad_measurement(kwargs: dict[str, object], match: str) -> None:
    base: dict[str, object] = {
        "kind": "v",
        "element_type": "bus",
        "element": 0,
        "side": None,
        "value": 1.0,
        "std_dev": 0.01,
        "label": "Bus 1 vm_pu",
    }
    with pytest.raises(InputError, match=match):
        Measurement(**{**base, **kwargs})  # type: ignore[arg-type]


def test_bad_inputs_to_estimate() -> None:
    case = load_case("wscc9")
    est = StateEstimator(case)
    s = settings_of(case)
    good = Measurement("v", "bus", 0, None, 1.0, 0.01, "Bus 1 vm_pu")
    with pytest.raises(InputError, match="no bus with index 99"):
        est.estimate([Measurement("v", "bus", 99, None, 1.0, 0.01, "Bus 100 vm_pu")], s)
    with pytest.raises(InputError, match="duplicate measurement"):
        est.estimate([good, good], s)
    with pytest.raises(InputError, match="cap_on"):
        est.estimate([good], DeviceSettings((True,), s.tap_pos, s.battery_p_mw, s.battery_q_mvar))
    with pytest.raises(InputError, match="outside"):
        est.estimate([good], DeviceSettings(s.cap_on, (99, 0, 0), s.battery_p_mw, s.battery_q_mvar))
    with pytest.raises(InputError, match="open branch"):
        est.estimate([good], s, open_branches=[("line", 42)])
    with pytest.raises(InputError) as info:
        est.estimate([good, good], s)
    assert "\n" not in str(info.value)


def test_timing_ieee24(caplog: pytest.LogCaptureFixture) -> None:
    case = load_case("ieee24")
    s = settings_of(case)
    meas = telemetry(plant_truth(case, s), np.random.default_rng(0))
    estimator = StateEstimator(case)
    estimator.estimate(meas, s)
    t0 = time.perf_counter()
    est = estimator.estimate(meas, s)
    dt = time.perf_counter() - t0
    assert est.converged
    logging.getLogger(__name__).info("ieee24 estimate: %.1f ms", 1e3 * dt)


def test_the_sparse_residual_statistics_give_the_dense_ones(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """ieee24 (47 states) through the sparse path of respond.hat_diagonal, forced, against the
    dense one: the same normalized residuals and the same bad-data verdict."""
    from gridresponder.respond import hat_diagonal

    case = load_case("ieee24")
    s = settings_of(case)
    meas = telemetry(plant_truth(case, s, load_scale=0.9), np.random.default_rng(7))
    bad = next(i for i, m in enumerate(meas) if m.kind == "v" and m.element == 9)
    m = meas[bad]
    meas[bad] = Measurement(  # a falsified reading
        m.kind, m.element_type, m.element, m.side, m.value + 0.05, m.std_dev, m.label
    )
    dense = StateEstimator(case).estimate(meas, s)
    monkeypatch.setattr(hat_diagonal, "SPARSE_ABOVE_STATES", 0)
    sparse = StateEstimator(case).estimate(meas, s)
    assert dense.flagged == sparse.flagged and len(dense.flagged) == 1
    np.testing.assert_allclose(sparse.normalized_residuals, dense.normalized_residuals, rtol=1e-7)
