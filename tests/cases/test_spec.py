import re

import pandapower as pp
import pandapower.networks as pn
import pytest

from gridresponder.cases import augment, case_from_spec, load_spec, parse_spec
from gridresponder.errors import InputError

MINIMAL = {"name": "t14", "base": "case14"}


def test_generic_augment_on_case14(tmp_path):
    spec_file = tmp_path / "g.toml"
    spec_file.write_text(
        'name = "g14"\nbase = "case14"\n'
        '[[capacitor]]\nname = "Capacitor 9"\nbus = 9\nq_mvar = 10.0\n'
        '[[oltc]]\nname = "OLTC 4-7"\nhv_bus = 4\nlv_bus = 7\n'
        '[[battery]]\nname = "Battery 3"\nbus = 3\np_max_mw = 20.0\ne_max_mwh = 80.0\n'
    )
    case = case_from_spec(load_spec(spec_file))
    net = case.net
    assert net.shunt.at[case.capacitors[0].shunt_index, "bus"] == 8
    assert net.shunt.at[case.capacitors[0].shunt_index, "q_mvar"] == -10.0
    t = net.trafo.loc[case.oltcs[0].trafo_index]
    assert (t.hv_bus, t.lv_bus) == (3, 6)
    assert (t.tap_min, t.tap_max, t.tap_step_percent) == (-16, 16, 0.625)
    assert net.storage.at[case.batteries[0].storage_index, "bus"] == 2
    # tap 0 keeps the case's own ratio: same power flow as the untouched case14
    ref = pn.case14()
    pp.runpp(ref, numba=False)
    mine = case.copy_net()
    pp.runpp(mine, numba=False)
    assert abs(mine.res_bus.vm_pu - ref.res_bus.vm_pu).max() < 1e-9


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ({"base": "case14"}, "'name' (a string) is required"),
        ({**MINIMAL, "colour": "red"}, "unknown key(s) colour"),
        (
            {**MINIMAL, "capacitor": [{"name": "C", "bus": 2, "q_mvar": 0.0}]},
            "q_mvar must be non-zero",
        ),
        ({**MINIMAL, "capacitor": [{"name": "C", "bus": 2}]}, "capacitor 1"),
        (
            {**MINIMAL, "capacitor": [{"name": "C", "bus": 2, "q_mvar": 1.0}] * 2},
            "duplicate device name(s) C",
        ),
        ({**MINIMAL, "oltc": [{"name": "T", "hv_bus": 4, "lv_bus": 7, "positions": 32}]}, "odd"),
        (
            {
                **MINIMAL,
                "battery": [
                    {"name": "B", "bus": 3, "p_max_mw": 1, "e_max_mwh": 1, "soc_init": 1.5}
                ],
            },
            "soc_min ≤ soc_init ≤ soc_max",
        ),
    ],
)
def test_malformed_spec_is_one_line_error(raw, message):
    with pytest.raises(InputError, match=re.escape(message)) as info:
        parse_spec(raw)
    assert "\n" not in str(info.value)


def test_device_on_missing_bus():
    spec = parse_spec({**MINIMAL, "capacitor": [{"name": "C", "bus": 99, "q_mvar": 1.0}]})
    with pytest.raises(
        InputError, match=re.escape("C: bus 99 does not exist (the case has buses 1..14)")
    ):
        augment(pn.case14(), spec)


def test_oltc_without_transformer():
    spec = parse_spec({**MINIMAL, "oltc": [{"name": "T", "hv_bus": 1, "lv_bus": 2}]})
    with pytest.raises(InputError, match="expected one transformer between buses 1 and 2"):
        augment(pn.case14(), spec)


def test_unknown_base_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="unknown pandapower base network 'case0'"):
        case_from_spec(parse_spec({"name": "x", "base": "case0"}))
    with pytest.raises(InputError, match="spec file not found"):
        load_spec(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = ")
    with pytest.raises(InputError, match="malformed spec bad.toml"):
        load_spec(bad)


_CAP = {"name": "C", "bus": 2, "q_mvar": 1.0}
_BAT = {"name": "B", "bus": 3, "p_max_mw": 1.0, "e_max_mwh": 1.0}


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")])
@pytest.mark.parametrize(
    ("raw", "message"),
    [
        (lambda v: {**MINIMAL, "capacitor": [{**_CAP, "q_mvar": v}]}, "q_mvar must be a finite"),
        (lambda v: {**MINIMAL, "battery": [{**_BAT, "p_max_mw": v}]}, "p_max_mw must be a finite"),
        (lambda v: {**MINIMAL, "battery": [{**_BAT, "q_max_mvar": v}]}, "q_max_mvar must be"),
        (lambda v: {**MINIMAL, "profile": {"load_max": v}}, "load_max must be a finite"),
        (lambda v: {**MINIMAL, "vm_max_pu": v}, "vm_max_pu must be a finite"),
        (lambda v: {**MINIMAL, "vm_setpoints": {"1": v}}, "finite vm_pu values"),
        (lambda v: {**MINIMAL, "rid": {"load_scale": v}}, "load_scale must be a finite"),
        (lambda v: {**MINIMAL, "rid": {"q_limit_overrides": {"1": [0.0, v]}}}, "must be finite"),
        (
            lambda v: {
                **MINIMAL,
                "oltc": [{"name": "T", "hv_bus": 4, "lv_bus": 7, "step_percent": v}],
            },
            "step_percent must be a finite",
        ),
    ],
)
def test_non_finite_numbers_are_refused(raw, message, bad):
    with pytest.raises(InputError, match=re.escape(message)) as info:
        parse_spec(raw(bad))
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ({**MINIMAL, "capacitor": [{**_CAP, "q_mvar": "4"}]}, "q_mvar must be a finite number"),
        ({**MINIMAL, "capacitor": [{**_CAP, "bus": 7.5}]}, "bus must be an integer"),
        ({**MINIMAL, "capacitor": [{**_CAP, "bus": True}]}, "bus must be an integer"),
        ({**MINIMAL, "capacitor": {"name": "C"}}, "capacitor must be an array of tables"),
        ({**MINIMAL, "capacitor": [3]}, "capacitor 1: must be a table"),
        ({**MINIMAL, "remove_gen_buses": ["x"]}, "remove_gen_buses: expected a list of bus"),
        ({**MINIMAL, "substations": {"A": [1, "x"]}}, "substation A: expected a list of bus"),
        ({**MINIMAL, "substations": [1]}, "[substations] must map names"),
        ({**MINIMAL, "vm_setpoints": {"1": 3.0}}, "vm_pu must be in 0.5..1.5, got 3.0"),
        ({**MINIMAL, "vm_setpoints": {"1": True}}, "finite vm_pu values"),
    ],
)
def test_wrong_types_and_ranges_are_refused(raw, message):
    with pytest.raises(InputError, match=re.escape(message)) as info:
        parse_spec(raw)
    assert "\n" not in str(info.value)
