"""Action decoding/encoding and observation layout."""

import numpy as np
import pytest

from gridresponder.cases import load_case
from gridresponder.env.spaces import ActionLayout, ObservationLayout, age_feature, rtt_feature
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
