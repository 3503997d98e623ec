"""The seeded scenario families: determinism, validity, the held-out split, coverage, errors.

The held-out design is written out here from the module's documentation (not read from the
module), and every check extracts the (kind, device or element, onset) choices of a scenario
from its events on its own.
"""

from __future__ import annotations

import re

import pytest

from gridresponder.cases import load_case
from gridresponder.cases.registry import Case
from gridresponder.cases.scenario_files import parse_scenario_text, scenario_to_toml
from gridresponder.cases.scenarios import (
    BreakerTrip,
    DeviceUnreachable,
    LoadLoss,
    MeasurementInjection,
    Outage,
    Scenario,
    SetpointInjection,
    resolve,
)
from gridresponder.env import families as fam
from gridresponder.errors import InputError
from gridresponder.grid.powerflow import PowerFlow
from gridresponder.grid.setpoints import Setpoints

CASES = ("wscc9", "ieee24", "ieee24-rid")
TRAINING = ("normal", "dos", "dos2", "line-outage", "breaker-trip", "injection", "load-loss")
ALL = (*TRAINING, "held-out")
EVENING = frozenset(range(18, 24))
_IEEE24 = {
    "devices": frozenset({"OLTC 11-10", "Battery 21"}),
    "elements": frozenset({("line", frozenset({14, 16}))}),
    "window": EVENING,
}
#: The documented held-out design: devices never DoSed in training, elements never out in
#: training, hours no training DoS starts in.
HELD_OUT: dict[str, dict[str, frozenset[object]]] = {
    "wscc9": {
        "devices": frozenset({"OLTC 3-6"}),
        "elements": frozenset({("line", frozenset({8, 9}))}),
        "window": EVENING,
    },
    "ieee24": _IEEE24,
    "ieee24-rid": _IEEE24,
}
Choice = tuple[str, object, int]


@pytest.fixture(scope="module", params=CASES)
def case(request: pytest.FixtureRequest) -> Case:
    return load_case(request.param)


def choices(s: Scenario) -> set[Choice]:
    """(``dos``, device, onset) and (``outage``, (element, bus set), onset) of a scenario."""
    out: set[Choice] = set()
    for e in s.events:
        if isinstance(e, DeviceUnreachable):
            out.add(("dos", e.device, e.start_hour))
        elif isinstance(e, Outage | BreakerTrip):
            out.add(("outage", (e.element, frozenset(e.buses)), e.start_hour))
    return out


def held_out_kind(choice: Choice, case_name: str) -> str | None:
    kind, what, onset = choice
    d = HELD_OUT[case_name]
    if kind == "dos" and what in d["devices"]:
        return "device"
    if kind == "dos" and onset in d["window"]:
        return "onset"
    if kind == "outage" and what in d["elements"]:
        return "element"
    return None


def test_same_seed_same_scenarios_other_seed_or_split_differs(case: Case) -> None:
    for family in TRAINING[1:]:
        a = fam.generate(case, family, 20, 7, split="train")
        assert a == fam.generate(case, family, 20, 7, split="train")
        assert a != fam.generate(case, family, 20, 8, split="train")
        assert [s.events for s in a] != [
            s.events for s in fam.generate(case, family, 20, 7, split="eval")
        ]
        # a draw of n is the prefix of a draw of more
        assert fam.generate(case, family, 5, 7, split="train") == a[:5]
    m = fam.training_mixture(case, 50, 3)
    assert m == fam.training_mixture(case, 50, 3) != fam.training_mixture(case, 50, 4)


def test_every_scenario_resolves_with_a_safe_unique_name(case: Case) -> None:
    batches = [
        fam.generate(case, f, 30, seed, split=split)
        for f in ALL
        for split in ("train", "eval")
        if not (f == "held-out" and split == "train")
        for seed in (0, 1)
    ]
    batches.append(fam.training_mixture(case, 200, 0))
    names: set[str] = set()
    for batch in batches:
        for s in batch:
            assert re.fullmatch(r"[a-z0-9][a-z0-9-]*", s.name), s.name
            assert s.name not in names
            names.add(s.name)
            assert s.description.strip() and "\n" not in s.description
            assert not any(isinstance(e, MeasurementInjection) for e in s.events)
            r = resolve(s, case)
            assert r.scenario is s


def test_held_out_choices_never_in_any_training_draw(case: Case) -> None:
    seen: set[Choice] = set()
    for seed in range(8):
        for family in TRAINING:
            for s in fam.generate(case, family, 40, seed, split="train"):
                seen |= choices(s)
        for s in fam.training_mixture(case, 300, seed):
            seen |= choices(s)
    leaked = {c for c in seen if held_out_kind(c, case.name)}
    assert not leaked
    # training is not degenerate: every other device is DoSed, at every onset outside the window
    dos_devices = {what for kind, what, _ in seen if kind == "dos"}
    assert dos_devices == set(case.devices.names) - HELD_OUT[case.name]["devices"]
    onsets = {h for kind, _, h in seen if kind == "dos"}
    assert onsets == set(range(24)) - EVENING


def test_held_out_family_is_only_held_out_choices(case: Case) -> None:
    kinds: set[str] = set()
    for s in fam.generate(case, "held-out", 300, 0, split="eval"):
        found = {held_out_kind(c, case.name) for c in choices(s)} - {None}
        assert found, s
        kinds |= {k for k in found if k}
    assert kinds == {"device", "element", "onset"}
    (held,) = [f for f in fam.families(case) if f.held_out]
    assert held.name == "held-out"
    assert fam.family_names(case) == ALL


def test_eval_dos_covers_every_device_and_hour(case: Case) -> None:
    drawn = [c for s in fam.generate(case, "dos", 2000, 0, split="eval") for c in choices(s)]
    assert {what for _, what, _ in drawn} == set(case.devices.names)
    assert {h for _, _, h in drawn} == set(range(24))
    # the eval outage families take the held-out elements out too
    outs = fam.generate(case, "line-outage", 300, 0, split="eval")
    assert HELD_OUT[case.name]["elements"] <= {c[1] for s in outs for c in choices(s)}


def test_hours_durations_and_values_in_range(case: Case) -> None:
    caps = {d.name for d in case.capacitors}
    oltcs = {d.name: d for d in case.oltcs}
    bats = {d.name: d.p_max_mw for d in case.batteries}
    loads = {int(b) + 1 for b in case.net.load.bus}
    n_events = {"normal": 0, "dos": 1, "dos2": 2}
    for family in TRAINING:
        for s in fam.generate(case, family, 300, 1, split="eval"):
            assert len(s.events) == n_events.get(family, 1)
            if family == "dos2":
                assert len({e.device for e in s.events}) == 2  # type: ignore[union-attr]
            for e in s.events:
                assert 0 <= e.start_hour <= 23 and e.start_hour < e.end_hour <= 24
                if isinstance(e, DeviceUnreachable):
                    assert e.end_hour - e.start_hour >= min(2, 24 - e.start_hour)
                elif isinstance(e, SetpointInjection):
                    if e.device in caps:
                        assert e.value in (0.0, 1.0)
                    elif e.device in oltcs:
                        o = oltcs[e.device]
                        assert o.tap_min <= e.value <= o.tap_max and e.value != 0
                        assert e.value == int(e.value)
                    else:
                        assert abs(e.value) == bats[e.device]
                elif isinstance(e, LoadLoss):
                    assert e.bus in loads and 0.2 <= e.fraction <= 0.8
                    assert e.fraction == round(e.fraction, 2)
                else:
                    assert isinstance(e, Outage if family == "line-outage" else BreakerTrip)


def test_outage_pool_is_restorable_at_nominal_load(case: Case) -> None:
    drawn = {
        (e.element, e.buses)
        for f in ("line-outage", "breaker-trip")
        for s in fam.generate(case, f, 300, 2, split="eval")
        for e in s.events
        if isinstance(e, Outage | BreakerTrip)
    }
    assert 5 <= len(drawn) <= 11
    pf = PowerFlow(case, validate=False)
    neutral = Setpoints.neutral(case)
    for element, buses in drawn:
        r = resolve(Scenario("x", "", (Outage(element, buses),)), case)
        result = pf.solve(neutral.with_(outages=r.outages[0]))
        assert result.converged and not result.islanded, (element, buses)
    if case.name == "wscc9":  # lines 4-5, 7-8 diverge, the generator transformers island
        assert not {b for el, b in drawn if el == "trafo"}
        assert not {frozenset(b) for _, b in drawn} & {frozenset({4, 5}), frozenset({7, 8})}


def test_mixture_follows_the_weights(case: Case) -> None:
    mix = fam.training_mixture(case, 2000, 5)
    prefix = {
        "normal": "gen-normal-",
        "dos": "gen-dos-",
        "dos2": "gen-dos2-",
        "line-outage": "gen-outage-",
        "breaker-trip": "gen-trip-",
        "injection": "gen-inj-",
        "load-loss": "gen-loadloss-",
    }
    for family, weight in fam.MIXTURE_WEIGHTS.items():
        share = sum(s.name.startswith(prefix[family]) for s in mix) / len(mix)
        assert abs(share - weight) < 0.04, (family, share)
    assert sum(fam.MIXTURE_WEIGHTS.values()) == pytest.approx(1.0)


def test_toml_round_trip(case: Case) -> None:
    for family in ALL:
        for s in fam.generate(case, family, 10, 0, split="eval"):
            text = scenario_to_toml(s, (case.name,))
            back = parse_scenario_text(text, "x.toml")
            assert back.scenario == s and back.cases == (case.name,)


@pytest.mark.parametrize(
    ("args", "split", "message"),
    [
        (("nope", 3, 0), "train", "unknown scenario family 'nope'"),
        (("dos", 0, 0), "train", "n must be an integer >= 1"),
        (("dos", -2, 0), "eval", "n must be an integer >= 1"),
        (("dos", 3, -1), "train", "seed must be an integer >= 0"),
        (("dos", 3, 0), "test", "unknown split 'test'"),
        (("held-out", 3, 0), "train", "no train split"),
    ],
)
def test_bad_input_is_a_one_line_input_error(
    args: tuple[str, int, int], split: str, message: str
) -> None:
    c = load_case("wscc9")
    with pytest.raises(InputError) as exc:
        fam.generate(c, *args, split=split)  # type: ignore[arg-type]
    text = str(exc.value)
    assert message in text and "\n" not in text
    if "family" in message:
        assert all(f in text for f in ALL)
    with pytest.raises(InputError, match="n must be"):
        fam.training_mixture(c, 0, 0)
