"""RID reduction and relative tap steps as pure functions on layouts."""

import numpy as np
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.layout import ActionLayout, ObservationLayout
from gridresponder.errors import InputError
from gridresponder.policy.transforms import ReducedSpace, Reduction, TapDeltaCoding


@pytest.fixture(scope="module")
def wscc9():
    return load_case("wscc9")


def test_reduction_indices_by_hand(wscc9):
    # wscc9: 9 buses; devices Capacitor 1, Capacitor 2, 3 OLTCs, Battery 1
    lay = ActionLayout.of(wscc9)
    obs = ObservationLayout.of(wscc9, comms=True)  # 9 + 6 + 1 + 18 = 34
    oltc2 = wscc9.oltcs[1].name
    red = Reduction.of(lay, obs, ["Battery 1", "Capacitor 2", oltc2], [9, 5, 5])
    assert red.acting == ("Capacitor 2", oltc2, "Battery 1")
    assert red.acting_index == (1, 3, 5) and red.monitored_buses == (5, 9)
    # vm of buses 5, 9 -> 4, 8; cap_on starts at 9 (Capacitor 2: 10); tap at 11 (OLTC 2: 12);
    # soc at 14; hour 15; reachable 16.., rtt 22.., age 28..
    assert red.obs_index == (4, 8, 10, 12, 14, 15, 17, 19, 21, 23, 25, 27, 29, 31, 33)
    assert red.state_space_reduction_percent == pytest.approx(100 * (1 - 15 / 34))
    assert red.action_space_reduction_percent == pytest.approx(50.0)
    full_obs = np.arange(34, dtype=np.float32)
    np.testing.assert_array_equal(red.reduce_observation(full_obs), np.array(red.obs_index))
    hold = np.array([1, 0, 16, 17, 18, 16])
    assert red.full_action([1, 30, 0], hold).tolist() == [1, 1, 16, 30, 18, 0]
    # mask blocks: 2, 2, 33, 33, 33, 33
    mask = np.zeros(2 + 2 + 4 * 33, dtype=bool)
    mask[2:4] = True  # Capacitor 2 free
    mask[4 + 33 + 7] = True  # OLTC 2: only choice 7
    mask[4 + 3 * 33 + 16] = True  # Battery 1: only idle
    got = red.reduce_mask(mask, lay.nvec.tolist())
    assert got.shape == (2 + 33 + 33,)
    assert np.flatnonzero(got).tolist() == [0, 1, 2 + 7, 2 + 33 + 16]
    ident = Reduction.identity(lay, obs)
    np.testing.assert_array_equal(ident.reduce_observation(full_obs), full_obs)
    assert ident.full_action([0, 1, 2, 3, 4, 5], hold).tolist() == [0, 1, 2, 3, 4, 5]


def test_reduction_bad_input(wscc9):
    lay, obs = ActionLayout.of(wscc9), ObservationLayout.of(wscc9, comms=False)
    with pytest.raises(InputError, match="Capacitor 9"):
        Reduction.of(lay, obs, ["Capacitor 9"], [1])
    with pytest.raises(InputError, match="no bus 10"):
        Reduction.of(lay, obs, ["Capacitor 1"], [10])
    red = Reduction.of(lay, obs, ["Capacitor 1"], [1])
    with pytest.raises(InputError, match="1 devices act"):
        red.full_action([1, 0], np.zeros(6, dtype=np.int64))
    with pytest.raises(InputError, match="shape"):
        red.reduce_observation(np.zeros(5, dtype=np.float32))


def test_tap_delta_by_hand(wscc9):
    lay = ActionLayout.of(wscc9)
    # entries: Capacitor 1, OLTC 1, Battery 1 (devices 0, 2, 5)
    c = TapDeltaCoding.of(lay, [0, 2, 5], 2, toggle_caps=True)
    assert c.nvec.tolist() == [2, 5, 33] and c.tap_entries == (1,) and c.cap_entries == (0,)
    hold = [1, 31, 9]
    # cap: 1 = switch; tap: +2 from 31 clips at 32; battery unchanged
    assert c.absolute([1, 4, 20], hold).tolist() == [0, 32, 20]
    assert c.absolute([0, 0, 3], hold).tolist() == [1, 29, 3]
    assert c.absolute([0, 0, 3], [1, 1, 9]).tolist() == [1, 0, 3]  # clips at tap position 0
    inner = np.ones(2 + 33 + 33, dtype=bool)
    inner[2:35] = False
    inner[2 + 31] = True  # the OLTC may only hold
    m = c.mask(inner)
    assert m.shape == (2 + 5 + 33,)
    assert m[:2].tolist() == [True, True] and m[2:7].tolist() == [False, False, True, False, False]
    inner[0] = False  # capacitor held: only "hold" (0)
    assert c.mask(inner)[:2].tolist() == [True, False]
    plain = TapDeltaCoding.of(lay, range(6), 1, toggle_caps=False)
    assert plain.nvec.tolist() == [2, 2, 3, 3, 3, 33] and plain.cap_entries == ()
    with pytest.raises(InputError, match="MultiDiscrete"):
        TapDeltaCoding.of(ActionLayout.of(wscc9, continuous=True), [0], 2, False)


def test_rid_spec_round_trip_and_bad_input():
    spec = ReducedSpace(("Capacitor 1",), (5, 9), 83.3, 50.0, "rid")
    assert ReducedSpace.from_dict(spec.to_dict()) == spec
    old = {k: v for k, v in spec.to_dict().items() if k != "taps"}
    assert ReducedSpace.from_dict(old).taps == "excluded"
    with pytest.raises(InputError, match="malformed rid spec"):
        ReducedSpace.from_dict({"acting": ["Capacitor 1"]})
