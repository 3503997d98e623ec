"""The control centre's predictive model against pandapower power flows of the true grid.

The truth is ``pandapower.runpp`` on the case network with the true loads and device states
(the "plant"); the model only sees a state estimate built from telemetry of that truth.
"""

from __future__ import annotations

import dataclasses
import logging
import time

import numpy as np
import pandapower as pp
import pytest
from respond_truth import plant_truth

from gridresponder.cases import Case, load_case
from gridresponder.errors import InputError
from gridresponder.respond.estimate_types import DeviceSettings, Measurement
from gridresponder.respond.estimation import StateEstimator
from gridresponder.respond.model import GridModel, Prediction


def settings_of(
    case: Case,
    cap_on: dict[int, bool] | None = None,
    taps: dict[int, int] | None = None,
    battery_p_mw: dict[int, float] | None = None,
) -> DeviceSettings:
    """Device settings by device position (unlisted: off, 0, idle)."""
    cap_on, taps, bat = cap_on or {}, taps or {}, battery_p_mw or {}
    return DeviceSettings(
        cap_on=tuple(cap_on.get(k, False) for k in range(len(case.capacitors))),
        tap_pos=tuple(taps.get(k, 0) for k in range(len(case.oltcs))),
        battery_p_mw=tuple(bat.get(k, 0.0) for k in range(len(case.batteries))),
        battery_q_mvar=(0.0,) * len(case.batteries),
    )


def telemetry(net: pp.pandapowerNet, rng: np.random.Generator | None) -> list[Measurement]:
    """|V| (σ 0.002 pu) and angle (σ 0.1°) at every bus, branch P/Q (σ 0.5) at the from end."""

    def m(kind: str, et: str, i: int, side: str | None, x: float, sd: float) -> Measurement:
        x = 0.0 if np.isnan(x) else float(x)
        noise = 0.0 if rng is None else float(rng.normal(0.0, sd))
        return Measurement(kind, et, int(i), side, x + noise, sd, f"{et} {i} {kind}")  # type: ignore[arg-type]

    out = []
    for b in net.bus.index:
        out.append(m("v", "bus", b, None, net.res_bus.vm_pu[b], 0.002))
        out.append(m("va", "bus", b, None, net.res_bus.va_degree[b], 0.1))
    for i in net.line.index:
        out.append(m("p", "line", i, "from", net.res_line.p_from_mw[i], 0.5))
        out.append(m("q", "line", i, "from", net.res_line.q_from_mvar[i], 0.5))
    for i in net.trafo.index:
        out.append(m("p", "trafo", i, "from", net.res_trafo.p_hv_mw[i], 0.5))
        out.append(m("q", "trafo", i, "from", net.res_trafo.q_hv_mvar[i], 0.5))
    return out


def model_at(
    case: Case,
    s: DeviceSettings,
    truth: pp.pandapowerNet,
    rng: np.random.Generator | None = None,
    open_lines: tuple[int, ...] = (),
) -> GridModel:
    """A model whose operating point comes from an estimate of ``truth``."""
    opened = [("line", i) for i in open_lines]
    est = StateEstimator(case).estimate(telemetry(truth, rng), s, open_branches=opened)
    assert est.converged
    model = GridModel(case)
    model.set_operating_point(est, s)
    return model


def vm_of(net: pp.pandapowerNet) -> np.ndarray:
    return net.res_bus.vm_pu.to_numpy(dtype=float)


def uneven(case: Case, seed: int) -> np.ndarray:
    """Per-load scale factors 0.8–1.2 (a profile hour the model never sees)."""
    return np.random.default_rng(seed).uniform(0.8, 1.2, len(case.net.load))


@pytest.mark.parametrize("name", ["wscc9", "ieee24"])
def test_reproduces_the_true_state(name: str) -> None:
    case = load_case(name)
    s = settings_of(case, cap_on={1: True}, taps={0: 2}, battery_p_mw={0: 15.0})
    truth = plant_truth(case, s, uneven(case, 1))
    pred = model_at(case, s, truth).predict(s)
    assert pred.converged
    assert np.abs(pred.vm_pu - vm_of(truth)).max() < 1e-3
    true_losses = truth.res_line.pl_mw.sum() + truth.res_trafo.pl_mw.sum()
    assert pred.losses_mw == pytest.approx(true_losses, abs=0.05)


@pytest.mark.parametrize("name", ["wscc9", "ieee24"])
def test_load_with_an_even_profile(name: str) -> None:
    case = load_case(name)
    s = settings_of(case)
    truth = plant_truth(case, s, 1.15)
    pred = model_at(case, s, truth).predict(s)
    assert pred.load_mw == pytest.approx(truth.load.p_mw.sum(), abs=0.1)


@pytest.mark.parametrize(
    ("name", "change"),
    [
        ("wscc9", {"cap_on": {0: True, 1: True}}),
        ("wscc9", {"taps": {1: -6}}),
        ("wscc9", {"battery_p_mw": {0: 40.0}}),
        ("ieee24", {"cap_on": {0: True, 2: True, 3: True}}),
        ("ieee24", {"taps": {0: 8, 3: -5}}),
    ],
)
def test_predicts_a_command(name: str, change: dict[str, dict[int, object]]) -> None:
    case = load_case(name)
    before = settings_of(case)
    after = settings_of(case, **change)  # type: ignore[arg-type]
    scale = uneven(case, 2)
    model = model_at(case, before, plant_truth(case, before, scale))
    truth_after = plant_truth(case, after, scale)
    pred = model.predict(after)
    assert pred.converged
    assert np.abs(pred.vm_pu - vm_of(truth_after)).max() < 5e-3
    # the change itself is visible: the prediction moved with the plant
    moved = vm_of(truth_after) - vm_of(plant_truth(case, before, scale))
    assert np.abs(pred.vm_pu - model.predict(before).vm_pu - moved).max() < 1e-3


@pytest.mark.parametrize("name", ["wscc9", "ieee24"])
def test_from_a_noisy_estimate(name: str) -> None:
    case = load_case(name)
    before = settings_of(case)
    after = settings_of(case, cap_on={0: True}, taps={0: 4})
    scale = uneven(case, 3)
    model = model_at(case, before, plant_truth(case, before, scale), np.random.default_rng(5))
    pred = model.predict(after)
    assert np.abs(pred.vm_pu - vm_of(plant_truth(case, after, scale))).max() < 5e-3


def test_open_line_stays_open() -> None:
    case = load_case("ieee24")
    s = settings_of(case)
    after = settings_of(case, cap_on={1: True})
    truth = plant_truth(case, s, 1.0, open_lines=(10,))
    model = model_at(case, s, truth, open_lines=(10,))
    pred = model.predict(after)
    assert np.abs(pred.vm_pu - vm_of(plant_truth(case, after, 1.0, open_lines=(10,)))).max() < 5e-3


def test_diverging_case_is_data() -> None:
    case = load_case("wscc9")
    s = settings_of(case)
    est = StateEstimator(case).estimate(telemetry(plant_truth(case, s, 1.0), None), s)
    p = est.bus_p_mw.copy()
    p[4] = -6000.0  # a 6 GW load at bus 5: no power-flow solution
    heavy = dataclasses.replace(est, bus_p_mw=p)
    model = GridModel(case)
    model.set_operating_point(heavy, s)
    pred = model.predict(s)
    assert isinstance(pred, Prediction)
    assert not pred.converged and np.isnan(pred.vm_pu).all()
    model.set_operating_point(est, s)  # a sane hour again: the model recovers
    assert model.predict(s).converged


def test_non_converged_estimate_and_bad_input() -> None:
    case = load_case("wscc9")
    s = settings_of(case)
    model = GridModel(case)
    with pytest.raises(InputError, match="no operating point"):
        model.predict(s)
    failed = StateEstimator(case).estimate([], s)
    assert not failed.converged
    model.set_operating_point(failed, s)
    assert not model.predict(s).converged
    with pytest.raises(InputError, match="tap_pos"):
        model.predict(DeviceSettings(s.cap_on, (0,), s.battery_p_mw, s.battery_q_mvar))


def test_predict_timing_wscc9() -> None:
    case = load_case("wscc9")
    s = settings_of(case)
    model = model_at(case, s, plant_truth(case, s, 1.0))
    other = settings_of(case, cap_on={0: True})
    times = []
    for k in range(200):
        t0 = time.perf_counter()
        pred = model.predict(other if k % 2 else s)
        times.append(time.perf_counter() - t0)
        assert pred.converged
    logging.getLogger(__name__).info("wscc9 predict: median %.1f µs", 1e6 * np.median(times))
