"""Action decoding/encoding, device settings, observation layout and construction."""

import math

import numpy as np
import pytest

from gridresponder.cases import load_case
from gridresponder.env import voltvar
from gridresponder.env.spaces import ActionLayout, ObservationLayout, age_feature, rtt_feature
from gridresponder.env.transition import read_telemetry
from gridresponder.errors import InputError


def test_multidiscrete_decoding_by_hand():
    lay = ActionLayout.of(load_case("wscc9"))
    assert lay.nvec.tolist() == [2, 2, 33, 33, 33, 33]
    d = lay.decode(np.array([1, 0, 0, 16, 32, 8]))
    assert d.cap_on == [1, 0] and d.tap_pos == [-16, 0, 16] and d.battery_frac == [-0.5]
    assert lay.encode(d.cap_on, d.tap_pos, d.battery_frac).tolist() == [1, 0, 0, 16, 32, 8]
    with pytest.raises(InputError, match="entries"):
        lay.decode(np.array([1, 0]))


def test_continuous_decoding_by_hand():
    lay = ActionLayout.of(load_case("wscc9"), continuous=True)
    d = lay.decode(np.array([0.1, -0.1, -1.0, 0.0, 1.0, 0.25], dtype=np.float32))
    assert d.cap_on == [1, 0] and d.tap_pos == [-16, 0, 16]
    assert d.battery_frac == [pytest.approx(0.25)]
    again = lay.decode(lay.encode(d.cap_on, d.tap_pos, d.battery_frac))
    assert again == d
    with pytest.raises(InputError, match="non-finite"):
        lay.decode(np.array([np.nan] * 6))


def test_observation_layout_and_log_features():
    lay = ObservationLayout(9, 2, 3, 1, comms=True)
    sl = lay.slices()
    assert lay.size == 9 + 6 + 1 + 18 and sl["hour"] == slice(15, 16)
    space = lay.space()
    assert space.low[0] == np.float32(0.8) and space.low[sl["tap"]].tolist() == [-1.0] * 3
    assert rtt_feature(0.0) == 0.0 and rtt_feature(1e9) == 1.0
    assert age_feature(float("inf")) == 1.0 and age_feature(0.0) == 0.0


# -- settings: device name -> capacitor 0/1, tap position, battery MW ---------------------------


def test_settings_by_hand():
    case = load_case("wscc9")
    lay = ActionLayout.of(case)
    assert lay.names == case.devices.names
    pmax = case.batteries[0].p_max_mw
    s = lay.to_settings(np.array([1, 0, 0, 16, 32, 8]))
    assert s == {
        "Capacitor 1": 1.0,
        "Capacitor 2": 0.0,
        case.oltcs[0].name: -16.0,
        case.oltcs[1].name: 0.0,
        case.oltcs[2].name: 16.0,
        "Battery 1": -0.5 * pmax,
    }
    base = np.array([1, 0, 0, 16, 32, 8])
    moved = lay.from_settings(
        {"Capacitor 2": 1.0, case.oltcs[1].name: 3.0, "Battery 1": pmax}, base
    )
    assert moved.tolist() == [1, 1, 0, 19, 32, 32]
    assert lay.from_settings({}, base).tolist() == base.tolist()
    # a battery setting between levels rounds to the nearest one (level k is (k/16 - 1) pmax)
    assert lay.from_settings({"Battery 1": 0.26 * pmax}, base).tolist()[-1] == 20


def test_settings_continuous_round_trip():
    case = load_case("wscc9")
    lay = ActionLayout.of(case, continuous=True)
    a = np.array([0.3, -0.2, -1.0, 0.0, 0.5, -0.75], dtype=np.float32)
    s = lay.to_settings(a)
    assert s["Capacitor 1"] == 1.0 and s["Capacitor 2"] == 0.0
    assert s[case.oltcs[2].name] == -16 + round(0.75 * 32)
    assert s["Battery 1"] == pytest.approx(-0.75 * case.batteries[0].p_max_mw)
    again = lay.decode(lay.from_settings(s, np.zeros(6, dtype=np.float32)))
    d = lay.decode(a)
    assert again.cap_on == d.cap_on and again.tap_pos == d.tap_pos
    assert again.battery_frac == [pytest.approx(-0.75)]


@pytest.mark.parametrize(
    ("settings", "match"),
    [
        ({"Capacitor 9": 1.0}, "unknown device"),
        ({"Capacitor 1": 0.5}, "0 or 1"),
        ({"OLTC 1-4": 17.0}, "integer"),
        ({"OLTC 1-4": 1.5}, "integer"),
        ({"Battery 1": 1e6}, "MW"),
        ({"Battery 1": float("nan")}, "MW"),
    ],
)
def test_bad_settings(settings, match):
    lay = ActionLayout.of(load_case("wscc9"))
    base = np.array([0, 0, 16, 16, 16, 16])
    with pytest.raises(InputError, match=match) as err:
        lay.from_settings(settings, base)
    assert "\n" not in str(err.value)
    with pytest.raises(InputError, match="miss"):
        lay.encode_settings({"Capacitor 1": 1.0})


# -- ObservationLayout.build ---------------------------------------------------------------


def test_build_by_hand():
    lay = ObservationLayout(2, 1, 1, 1, comms=True)
    obs = lay.build([0.7, 1.05], [1], [4], [-16], [16], [1.2], 6,
                    reachable=[1, 0, 1], rtt_ms=[0.0, 1e9, 9.0],
                    age_s=[0.0, float("inf"), 3600.0])  # fmt: skip
    want = [0.8, 1.05, 1.0, 2 * 20 / 32 - 1, 1.0, 6 / 24, 1, 0, 1,
            0.0, 1.0, math.log1p(9) / math.log1p(10_000),
            0.0, 1.0, math.log1p(1) / math.log1p(24)]  # fmt: skip
    assert obs.dtype == np.float32 and obs.shape == (lay.size,)
    np.testing.assert_allclose(obs, np.array(want, dtype=np.float32), rtol=0, atol=0)
    diverged = ObservationLayout(3, 0, 0, 0, comms=False).build(None, [], [], [], [], [], 24)
    assert diverged.tolist() == [pytest.approx(0.8)] * 3 + [1.0]


def test_build_bad_input():
    lay = ObservationLayout(2, 1, 1, 1, comms=True)
    ok = dict(reachable=[1, 1, 1], rtt_ms=[0, 0, 0], age_s=[0, 0, 0])
    with pytest.raises(InputError, match="vm_pu has 3"):
        lay.build([1, 1, 1], [1], [0], [-16], [16], [0.5], 0, **ok)
    with pytest.raises(InputError, match="non-finite"):
        lay.build([1, float("nan")], [1], [0], [-16], [16], [0.5], 0, **ok)
    with pytest.raises(InputError, match="hour"):
        lay.build([1, 1], [1], [0], [-16], [16], [0.5], 25, **ok)
    with pytest.raises(InputError, match="observes comms"):
        lay.build([1, 1], [1], [0], [-16], [16], [0.5], 0)
    with pytest.raises(InputError, match="reachable has 2"):
        lay.build([1, 1], [1], [0], [-16], [16], [0.5], 0, [1, 1], [0, 0, 0], [0, 0, 0])
    with pytest.raises(InputError, match="no comms"):
        ObservationLayout(2, 1, 1, 1, comms=False).build(
            [1, 1], [1], [0], [-16], [16], [0.5], 0, **ok
        )


@pytest.mark.parametrize(("scenario", "comms"), [("normal", "ideal"), ("dos-battery1", "dnp3")])
def test_build_matches_env_observations(monkeypatch, scenario, comms):
    """``build`` from what the control centre holds gives the env's own observation."""
    seen: list[tuple[list[int], list[int], list[float]]] = []

    def spy(*args, **kwargs):
        out = read_telemetry(*args, **kwargs)
        seen.append(out)
        return out

    monkeypatch.setattr(voltvar, "read_telemetry", spy)
    env = voltvar.VoltVarEnv("wscc9", scenario, comms=comms)
    lay, case = env.obs_layout, env.case
    assert lay == ObservationLayout.of(case, comms=(comms != "ideal"))
    tmin, tmax = [o.tap_min for o in case.oltcs], [o.tap_max for o in case.oltcs]
    rng = np.random.default_rng(0)
    obs, info = env.reset(seed=3, options={"day": 9})
    truth = env.device_state()
    cap, tap, soc = truth.cap_on, truth.tap_pos, list(env.soc_now())
    for _ in range(24):
        # the ideal channel is array work on the batch (no read_telemetry): the control
        # centre holds the truth; the DNP3 channel's view is what read_telemetry returned
        cap_s, tap_s, soc_s = (cap, tap, soc) if comms == "ideal" else seen[-1]
        vm = env.last_vm()
        link = env.link
        extra = (link.reachable, link.rtt_ms, link.age_s) if lay.comms else (None, None, None)
        got = lay.build(None if np.isnan(vm).any() else vm, cap_s, tap_s, tmin, tmax, soc_s,
                        env.hour, *extra)  # fmt: skip
        np.testing.assert_array_equal(got, obs)
        action = rng.integers(0, env.layout.nvec)
        obs, _, term, trunc, info = env.step(action)
        cap, tap, soc = info["cap_on"], info["tap_pos"], info["soc"]
        if term or trunc:
            break
    assert env.hour == 24
