import fnmatch
import re
import tomllib
from pathlib import Path

import pytest

from gridresponder.cases import load_case
from gridresponder.cases.scenario_files import (
    library_files,
    load_scenario_file,
    read_scenario_file,
    scenario_to_toml,
)
from gridresponder.cases.scenarios import (
    BreakerTrip,
    Congestion,
    DeviceUnreachable,
    LoadLoss,
    MaintenanceTraffic,
    MeasurementInjection,
    Outage,
    OutstationRestart,
    PortScan,
    Scenario,
    SetpointInjection,
    TelemetryDropout,
    UnsolicitedSpoof,
    get_scenario,
    resolve,
    scenario_names,
)
from gridresponder.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples" / "scenarios"
SHIPPED = ROOT / "src" / "gridresponder" / "cases" / "data" / "scenarios"
CASES = ("wscc9", "ieee24", "ieee24-rid")


def _write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


@pytest.mark.parametrize("case", CASES)
def test_every_shipped_scenario_round_trips(tmp_path, case):
    for name in scenario_names(case):
        s = get_scenario(case, name)
        p = _write(tmp_path, scenario_to_toml(s, (case,)), f"{name}.toml")
        assert load_scenario_file(p) == s
        assert read_scenario_file(p).cases == (case,)
        assert get_scenario(case, str(p)) == s


def test_odd_strings_and_numbers_round_trip(tmp_path):
    s = Scenario(
        'quote " back \\ tab\t nl\n del\x7f',
        "ünïcode — 10 % at 06:00 'x'",
        (
            SetpointInjection('Cap "A"', -1.5e-7, 0, 1),
            MeasurementInjection(3, 1e16, 23, 24),
            LoadLoss(2, 1.0, 5, 6),
            BreakerTrip("gen", (4,), 1),
            Outage("trafo", (8, 2), 2, 3),
            DeviceUnreachable("Battery 1", 7),
        ),
    )
    text = scenario_to_toml(s)
    assert "cases" not in tomllib.loads(text)
    assert load_scenario_file(_write(tmp_path, text)) == s


NETWORK_EVENTS = (
    PortScan(2, 5),
    UnsolicitedSpoof("Battery 1", 7),
    OutstationRestart("Bus 4", 8, 90.0),
    OutstationRestart("OLTC 2-8", 23),
    Congestion("Capacitor 1", 2, 4),
    MaintenanceTraffic("OLTC 2-8", 9, 11),
    TelemetryDropout("Battery 1", 12),
)


def test_network_event_kinds_round_trip(tmp_path):
    s = Scenario("net", "every network kind", NETWORK_EVENTS)
    text = scenario_to_toml(s, ("wscc9",))
    assert load_scenario_file(_write(tmp_path, text)) == s
    doc = tomllib.loads(text)
    assert [e["kind"] for e in doc["event"]] == [
        "port_scan", "unsolicited_spoof", "outstation_restart", "outstation_restart",
        "congestion", "maintenance_traffic", "telemetry_dropout",
    ]  # fmt: skip
    assert "end_hour" not in doc["event"][1] and "end_hour" not in doc["event"][2]
    assert doc["event"][2]["down_minutes"] == 90.0
    resolve(s, load_case("wscc9"))  # every device is a SCADA device of the case


def test_restart_without_down_minutes_takes_the_default(tmp_path):
    text = 'name = "r"\n[[event]]\nkind = "outstation_restart"\ndevice = "B"\nstart_hour = 4\n'
    (e,) = load_scenario_file(_write(tmp_path, text)).events
    assert e == OutstationRestart("B", 4, 2.0) and (e.start_hour, e.end_hour) == (4, 5)


def test_events_keep_the_file_order(tmp_path):
    p = _write(
        tmp_path,
        'name = "o"\n'
        '[[event]]\nkind = "load_loss"\nbus = 5\nfraction = 0.5\nstart_hour = 9\n'
        '[[event]]\nkind = "device_unreachable"\ndevice = "Capacitor 1"\nstart_hour = 1\n'
        '[[event]]\nkind = "outage"\nelement = "line"\nbuses = [4, 5]\nstart_hour = 3\n'
        "end_hour = 4\n",
    )
    s = load_scenario_file(p)
    assert s.description == ""
    assert s.events == (
        LoadLoss(5, 0.5, 9, 24),
        DeviceUnreachable("Capacitor 1", 1, 24),
        Outage("line", (4, 5), 3, 4),
    )


def test_shipped_files_are_named_after_their_scenario_and_packaged():
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    globs = pyproject["tool"]["setuptools"]["package-data"]["gridresponder"]
    files = sorted(SHIPPED.rglob("*.toml"))
    assert len(files) == len(library_files()) == 16  # 8 by hand, 8 generated with their case
    for f in files:
        rel = f.relative_to(ROOT / "src" / "gridresponder").as_posix()
        assert any(fnmatch.fnmatchcase(rel, g) and g.count("/") == rel.count("/") for g in globs)
        assert load_scenario_file(f).name == f.stem
    normal = [e for e in library_files() if e.scenario.name == "normal"]
    assert len(normal) == 1 and normal[0].cases == () and normal[0].scenario.events == ()


BAD = [
    ('name = "x"\n[[event]]\nkind = "outgae"\nstart_hour = 1\n', "event 1: unknown kind 'outgae'"),
    ('name = "x"\nnmae = "y"\n', "unknown key 'nmae' (known for a scenario file: name,"),
    ('description = "x"\n', "missing key 'name'"),
    ('name = ""\n', "name must be a non-empty string"),
    ('name = "x"\ndescription = 3\n', "description must be a string"),
    ('name = "x"\ncases = []\n', "cases must be a non-empty list of case names"),
    ('name = "x"\ncases = ["a", "a"]\n', "cases lists a case twice"),
    ('name = "x"\nevent = 3\n', "event must be an array of tables"),
    ('name = "x"\nevent = [3]\n', "event 1: must be a table"),
    (
        'name = "x"\n[[event]]\nkind = "device_unreachable"\ndevice = "B"\nstart_hour = 1\n'
        '[[event]]\nkind = "device_unreachable"\ndevice = "B"\nstart_hour = 1\nbus = 3\n',
        "event 2: unknown key 'bus' (known for device_unreachable: kind, device, start_hour",
    ),
    (
        'name = "x"\n[[event]]\nkind = "device_unreachable"\ndevice = "B"\n',
        "missing key 'start_hour'",
    ),
    (
        'name = "x"\n[[event]]\nkind = "device_unreachable"\ndevice = "B"\nstart_hour = "10"\n',
        "event 1: start_hour must be an integer, got '10'",
    ),
    (
        'name = "x"\n[[event]]\nkind = "device_unreachable"\ndevice = "B"\nstart_hour = 5\n'
        "end_hour = 25\n",
        "event 1: need 0 <= start_hour < end_hour <= 24, got 5, 25",
    ),
    (
        'name = "x"\n[[event]]\nkind = "device_unreachable"\ndevice = 7\nstart_hour = 5\n',
        "device must be a non-empty string, got 7",
    ),
    (
        'name = "x"\n[[event]]\nkind = "outage"\nelement = "bus"\nbuses = [1, 2]\nstart_hour = 0\n',
        "event 1: unknown element 'bus' (known: line, trafo, gen)",
    ),
    (
        'name = "x"\n[[event]]\nkind = "breaker_trip"\nelement = "gen"\nbuses = [1, 2]\n'
        "start_hour = 0\n",
        "buses of a gen must be a list of 1 bus number(s) >= 1",
    ),
    (
        'name = "x"\n[[event]]\nkind = "outage"\nelement = "line"\nbuses = [1, true]\n'
        "start_hour = 0\n",
        "buses of a line must be a list of 2 bus number(s) >= 1",
    ),
    (
        'name = "x"\n[[event]]\nkind = "load_loss"\nbus = true\nfraction = 0.5\nstart_hour = 0\n',
        "bus must be an integer, got True",
    ),
    (
        'name = "x"\n[[event]]\nkind = "load_loss"\nbus = 0\nfraction = 0.5\nstart_hour = 0\n',
        "bus must be a bus number >= 1, got 0",
    ),
    (
        'name = "x"\n[[event]]\nkind = "load_loss"\nbus = 5\nfraction = 1.5\nstart_hour = 0\n',
        "fraction must be in (0, 1], got 1.5",
    ),
    (
        'name = "x"\n[[event]]\nkind = "measurement_injection"\nbus = 9\noffset_pu = nan\n'
        "start_hour = 0\n",
        "offset_pu must be a finite number, got nan",
    ),
    (
        'name = "x"\n[[event]]\nkind = "setpoint_injection"\ndevice = "B"\nvalue = "hi"\n'
        "start_hour = 0\n",
        "value must be a finite number, got 'hi'",
    ),
    ('name = "x\n[[event]\n', "TOML syntax error"),
    (
        'name = "x"\n[[event]]\nkind = "port_scan"\nstart_hour = 3\ndevice = "B"\n',
        "event 1: unknown key 'device' (known for port_scan: kind, start_hour, end_hour)",
    ),
    (
        'name = "x"\n[[event]]\nkind = "unsolicited_spoof"\ndevice = "B"\nstart_hour = 3\n'
        "end_hour = 5\n",
        "unknown key 'end_hour' (known for unsolicited_spoof: kind, device, start_hour)",
    ),
    (
        'name = "x"\n[[event]]\nkind = "unsolicited_spoof"\ndevice = "B"\nstart_hour = 24\n',
        "event 1: need 0 <= start_hour < 24, got 24",
    ),
    (
        'name = "x"\n[[event]]\nkind = "outstation_restart"\ndevice = "B"\nstart_hour = 3\n'
        "down_minutes = 0\n",
        "event 1: down_minutes must be > 0, got 0.0",
    ),
    (
        'name = "x"\n[[event]]\nkind = "outstation_restart"\ndevice = "B"\nstart_hour = 3\n'
        'down_minutes = "2"\n',
        "down_minutes must be a finite number, got '2'",
    ),
    (
        'name = "x"\n[[event]]\nkind = "congestion"\nstart_hour = 3\n',
        "event 1: missing key 'device'",
    ),
    (
        'name = "x"\n[[event]]\nkind = "maintenance_traffic"\ndevice = ""\nstart_hour = 3\n',
        "device must be a non-empty string, got ''",
    ),
    (
        'name = "x"\n[[event]]\nkind = "telemetry_dropout"\ndevice = "B"\nstart_hour = 6\n'
        "end_hour = 6\n",
        "event 1: need 0 <= start_hour < end_hour <= 24, got 6, 6",
    ),
]


@pytest.mark.parametrize(("text", "message"), BAD)
def test_bad_files_get_one_line_errors_naming_file_and_field(tmp_path, text, message):
    p = _write(tmp_path, text, "bad.toml")
    with pytest.raises(InputError, match=re.escape(message)) as err:
        load_scenario_file(p)
    text_of = str(err.value)
    assert "\n" not in text_of and text_of.startswith(f"scenario file {p}")


def test_unreadable_file(tmp_path):
    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InputError, match="cannot read scenario file"):
        load_scenario_file(p)


def test_writing_an_invalid_scenario_is_refused():
    with pytest.raises(InputError, match="start_hour < end_hour"):
        scenario_to_toml(Scenario("x", "", (DeviceUnreachable("B", 5, 3),)))
    with pytest.raises(InputError, match="name must be a non-empty string"):
        scenario_to_toml(Scenario("", ""))


def _example(name: str) -> tuple[Scenario, tuple[str, ...]]:
    entry = read_scenario_file(EXAMPLES / name)
    return entry.scenario, entry.cases


def test_examples_load_and_resolve_against_their_cases():
    files = sorted(p.name for p in EXAMPLES.glob("*.toml"))
    assert files == [
        "ieee24-injection.toml",
        "wscc9-dos-capacitor2.toml",
        "wscc9-dos-oltc28.toml",
        "wscc9-measurement-injection.toml",
    ]
    for f in files:
        scenario, cases = _example(f)
        assert cases and scenario.cyber
        for c in cases:
            assert get_scenario(c, str(EXAMPLES / f)) == scenario
            resolve(scenario, load_case(c))


def test_example_contents():
    wscc9 = load_case("wscc9")
    s, _ = _example("wscc9-dos-oltc28.toml")
    r = resolve(s, wscc9)
    assert [h for h in range(24) if r.unreachable[h] == {"OLTC 2-8"}] == list(range(10, 24))
    s, _ = _example("wscc9-dos-capacitor2.toml")
    r = resolve(s, wscc9)
    assert [h for h in range(24) if r.unreachable[h] == {"Capacitor 2"}] == list(range(12))
    s, _ = _example("wscc9-measurement-injection.toml")
    r = resolve(s, wscc9)
    assert [h for h in range(24) if r.measurement_offsets[h] == {9: 0.04}] == list(range(12, 24))
    assert all(o == {} for o in r.measurement_offsets[:12])
    s, cases = _example("ieee24-injection.toml")
    ieee24 = load_case("ieee24")
    (e,) = s.events
    assert isinstance(e, SetpointInjection) and e.start_hour == 8
    oltc = next(o for o in ieee24.oltcs if o.name == e.device)
    assert e.value in (oltc.tap_min, oltc.tap_max)
    r = resolve(s, ieee24)
    assert r.injections[7] == {} and r.injections[8] == {e.device: e.value}
    assert set(cases) == {"ieee24", "ieee24-rid"}
