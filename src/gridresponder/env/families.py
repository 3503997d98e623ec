"""Seeded scenario generator: named scenario families, train and eval splits, a held-out family.

:func:`generate` draws ``n`` :class:`~gridresponder.cases.scenarios.Scenario` objects of one
family for a case; :func:`training_mixture` draws from all training families at once. Every
scenario uses the typed events of :mod:`gridresponder.cases.scenarios` (never a
``MeasurementInjection``), resolves on its case, and has a unique, file-name-safe ``name``
(``[a-z0-9-]``) and a one-line ``description``.

Families (hours are 0–23, an event is active for ``start_hour <= h < end_hour``):

============= =====================================================================================
family        what each scenario is
============= =====================================================================================
normal        no events
dos           DoS (``DeviceUnreachable``) on one device: onset 0–23, ends at 24:00 (p = 0.5) or
              after a uniform 2..(24 - onset) hours (at least 2 h; onset 23 lasts 1 h)
dos2          DoS on two distinct devices, a common onset (p = 0.5) or two independent ones,
              each duration drawn as for ``dos``
line-outage   N-1 ``Outage`` of a line, transformer or generator of the *outage pool*: onset
              0–23, to 24:00 (p = 0.8) or for at least 2 h
breaker-trip  the same elements and hours as a ``BreakerTrip`` (a malicious DIRECT_OPERATE)
injection     ``SetpointInjection`` on any device with a harmful value: capacitor on or off; tap
              at an extreme (p = 0.5) or a random non-neutral position; battery at +/- p_max_mw;
              onset 0–23, hours as for ``line-outage``
load-loss     ``LoadLoss`` at a load bus, fraction 0.20–0.80 (two decimals), hours as for
              ``line-outage``
held-out      one of the case's held-out choices (below), never produced by a train split
============= =====================================================================================

**The outage pool** of a case is the :data:`OUTAGE_POOL_SIZE` most severe single-element
contingencies of :func:`gridresponder.grid.screening.screen` at nominal load (devices at neutral)
that converge without islanding (so they are restorable), addressable by their buses (of two
parallel lines only the first is), plus the held-out elements. For wscc9 that is every
converging outage (Line 9-4, Gen 2, Line 6-7, Line 5-6, Line 8-9: the other lines diverge, the
generator transformers island); for ieee24 the ten worst from Line 6-10 to Line 3-9 (Line 7-8
islands). Some diverge at the profile's peak with devices at neutral (wscc9 Gen 2 and Line 9-4
at 1.6×, ieee24 Line 6-10 at 1.3×): restoring them is the policy's job.

**Held-out design** (:func:`held_out_design`). Three kinds of choices no train split makes:

* DoS of a *held-out device*: no training ``dos``/``dos2`` draw DoSes it (injections on it are
  still trained: the held-out kind is the DoS);
* an outage or breaker trip of a *held-out element*: no training ``line-outage``/``breaker-trip``
  draw takes it out;
* a DoS (of any other device) *starting* in the held-out onset window: no training DoS starts in
  those hours (other event kinds still start there).

============ ========================== ============== ==============
case         held-out DoS devices       held-out lines DoS onset window
============ ========================== ============== ==============
wscc9        OLTC 3-6                   Line 8-9       18–23
ieee24       OLTC 11-10, Battery 21     Line 14-16     18–23
ieee24-rid   OLTC 11-10, Battery 21     Line 14-16     18–23
other cases  the last device (if >= 2)  the pool's     18–23
                                        last (if >= 2)
============ ========================== ============== ==============

The paper's scenarios stay in training: wscc9's ``dos-battery1`` and ``line-outage`` (Line 6-7),
ieee24's ``uc1``/``uc2`` (OLTC 24-3, Gen 22) and ``line-outage`` (Line 3-9). A ``held-out``
scenario is one of the three kinds, picked uniformly: a DoS of a held-out device (any onset), an
outage or trip (p = 0.5 each) of a held-out element (any onset), or a DoS of a training device
with an onset in the window.

**Splits.** ``split="train"`` excludes every held-out choice (what a policy trains on);
``split="eval"`` draws from the full family ("any single-device DoS at any onset"); the
``held-out`` family has only an eval split, its held-out choices.

**Seed contract.** :func:`generate` is a pure function of (case name, family, n, seed, split)
and :func:`training_mixture` of (case name, n, seed), for a given NumPy version: each call seeds
its own ``np.random.default_rng(SeedSequence([seed, crc32(case), crc32(family), crc32(split)]))``
(global random state is neither read nor touched), and scenario ``k`` is drawn after scenarios
``0..k-1`` only, so a draw of ``n`` is a prefix of a draw of ``n + m``. Names end in
``-{split}-s{seed}-{k}`` (``-mix-s{seed}-{k}`` for the mixture), e.g.
``gen-dos-oltc-1-4-h07-15-train-s3-0``, so they are unique within a call and across seeds and
splits.
"""

from __future__ import annotations

import functools
import re
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

import numpy as np

from gridresponder.cases.calendar import HOURS
from gridresponder.cases.registry import Case
from gridresponder.cases.scenarios import (
    BreakerTrip,
    DeviceUnreachable,
    Event,
    LoadLoss,
    Outage,
    Scenario,
    SetpointInjection,
    resolve,
)
from gridresponder.errors import InputError
from gridresponder.grid.screening import screen

__all__ = [
    "FAMILY_NAMES",
    "MIN_DOS_HOURS",
    "MIXTURE_WEIGHTS",
    "OUTAGE_POOL_SIZE",
    "SPLITS",
    "Family",
    "HeldOutDesign",
    "PoolElement",
    "family_names",
    "families",
    "generate",
    "held_out_design",
    "outage_pool",
    "training_mixture",
]

GenSplit = Literal["train", "eval"]
#: The splits of :func:`generate`.
SPLITS: tuple[GenSplit, ...] = ("train", "eval")
#: Every family, in listing order (the held-out one last).
FAMILY_NAMES: tuple[str, ...] = (
    "normal",
    "dos",
    "dos2",
    "line-outage",
    "breaker-trip",
    "injection",
    "load-loss",
    "held-out",
)
#: Share of each training family in :func:`training_mixture` (sums to 1).
MIXTURE_WEIGHTS: Mapping[str, float] = MappingProxyType(
    {
        "normal": 0.20,
        "dos": 0.30,
        "dos2": 0.10,
        "line-outage": 0.15,
        "breaker-trip": 0.05,
        "injection": 0.10,
        "load-loss": 0.10,
    }
)
#: Shortest DoS, hours (shorter only when the day ends first: onset 23 lasts 1 h).
MIN_DOS_HOURS = 2
#: Shortest outage, injection or load loss that does not last to the end of the day, hours.
MIN_EVENT_HOURS = 2
#: Chance a DoS lasts to the end of the day.
P_DOS_TO_END_OF_DAY = 0.5
#: Chance an outage, trip, injection or load loss lasts to the end of the day.
P_EVENT_TO_END_OF_DAY = 0.8
#: Lost load fraction range of ``load-loss``.
LOAD_LOSS_FRACTION_RANGE = (0.2, 0.8)
#: How many of the most severe restorable contingencies form a case's outage pool.
OUTAGE_POOL_SIZE = 10
#: The default held-out DoS onset window (hours a training DoS never starts in).
HELD_OUT_ONSET_HOURS: tuple[int, ...] = tuple(range(18, HOURS))

_DESCRIPTIONS: Mapping[str, str] = MappingProxyType(
    {
        "normal": "no events",
        "dos": "DoS on one device, onset 0-23, at least 2 h (often to the end of the day)",
        "dos2": "DoS on two devices, common or independent onsets",
        "line-outage": "N-1 outage of a line, transformer or generator of the screened pool",
        "breaker-trip": "malicious breaker trip of an element of the screened pool",
        "injection": "malicious set-point: capacitor on/off, tap extreme or random, battery +/-max",
        "load-loss": "20-80 % of the load at one bus lost",
    }
)
_SAFE_NAME = re.compile(r"[a-z0-9][a-z0-9-]*")


@dataclass(frozen=True, slots=True)
class Family:
    """A scenario family of a case.

    Attributes:
        name: the family name (``dos``, ``held-out``, ...).
        description: one line: what a scenario of the family is.
        held_out: the family holds the choices training never sees (only ``held-out``).
    """

    name: str
    description: str
    held_out: bool


@dataclass(frozen=True, slots=True)
class HeldOutDesign:
    """The choices of a case that no train split makes.

    Attributes:
        dos_devices: devices never under DoS in training.
        outage_elements: screening ids (``"Line 8-9"``) never out (outage or trip) in training.
        dos_onset_hours: hours no training DoS starts in.
    """

    dos_devices: tuple[str, ...]
    outage_elements: tuple[str, ...]
    dos_onset_hours: tuple[int, ...]


_DESIGNS: Mapping[str, HeldOutDesign] = MappingProxyType(
    {
        "wscc9": HeldOutDesign(("OLTC 3-6",), ("Line 8-9",), HELD_OUT_ONSET_HOURS),
        "ieee24": HeldOutDesign(
            ("OLTC 11-10", "Battery 21"), ("Line 14-16",), HELD_OUT_ONSET_HOURS
        ),
        "ieee24-rid": HeldOutDesign(
            ("OLTC 11-10", "Battery 21"), ("Line 14-16",), HELD_OUT_ONSET_HOURS
        ),
    }
)


@dataclass(frozen=True, slots=True)
class PoolElement:
    """An element of the outage pool.

    Attributes:
        id: the screening id (``"Line 6-7"``, ``"OLTC 24-3"``, ``"Gen 22"``).
        element: ``line``, ``trafo`` or ``gen``.
        buses: the branch's two bus numbers (from, to) or the generator's bus.
    """

    id: str
    element: Literal["line", "trafo", "gen"]
    buses: tuple[int, ...]

    @property
    def slug(self) -> str:
        """File-name-safe tag: ``line-6-7``, ``trafo-24-3``, ``gen-22``."""
        return "-".join((self.element, *map(str, self.buses)))


def _element_kind(kind: str) -> Literal["line", "trafo", "gen"]:
    if kind == "line":
        return "line"
    if kind == "trafo":
        return "trafo"
    return "gen"


def _pool_element(case: Case, kind: str, index: int, eid: str) -> PoolElement:
    net = case.net
    if kind == "gen":
        buses: tuple[int, ...] = (int(net.gen.bus.at[index]) + 1,)
    elif kind == "line":
        buses = (int(net.line.from_bus.at[index]) + 1, int(net.line.to_bus.at[index]) + 1)
    else:
        buses = (int(net.trafo.hv_bus.at[index]) + 1, int(net.trafo.lv_bus.at[index]) + 1)
    return PoolElement(eid, _element_kind(kind), buses)


@functools.lru_cache(maxsize=16)
def _pool(case: Case) -> tuple[tuple[PoolElement, ...], tuple[PoolElement, ...]]:
    """(the ranked pool without forced additions, every restorable element by rank)."""
    restorable: list[PoolElement] = []
    seen: set[tuple[str, tuple[int, ...]]] = set()
    for r in screen(case, order=1, load_scale=1.0):
        if not r.converged or r.islanded or len(r.elements) != 1:
            continue
        e = r.elements[0]
        pe = _pool_element(case, e.element, e.index, e.id)
        probe = Scenario("probe", "", (Outage(pe.element, pe.buses),))
        if (pe.element, e.index) not in resolve(probe, case).outages[0]:
            continue  # a parallel branch its buses cannot address
        if (pe.element, pe.buses) in seen:
            continue
        seen.add((pe.element, pe.buses))
        restorable.append(pe)
    return tuple(restorable[:OUTAGE_POOL_SIZE]), tuple(restorable)


def held_out_design(case: Case) -> HeldOutDesign:
    """The case's held-out choices (see the module docstring), limited to what the case has."""
    top, restorable = _pool(case)
    design = _DESIGNS.get(case.name)
    names = case.devices.names
    if design is None:
        design = HeldOutDesign(
            names[-1:] if len(names) >= 2 else (),
            (top[-1].id,) if len(top) >= 2 else (),
            HELD_OUT_ONSET_HOURS,
        )
    ids = {e.id for e in restorable}
    return HeldOutDesign(
        tuple(d for d in design.dos_devices if d in names),
        tuple(e for e in design.outage_elements if e in ids),
        design.dos_onset_hours,
    )


def outage_pool(case: Case) -> tuple[PoolElement, ...]:
    """The case's outage pool, most severe first (held-out elements included)."""
    top, restorable = _pool(case)
    held = set(held_out_design(case).outage_elements)
    extra = tuple(e for e in restorable if e.id in held and e not in top)
    return top + extra


# ---- what a split may draw --------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Choices:
    """What one split of one case may draw."""

    case: Case
    dos_devices: tuple[str, ...]
    dos_onsets: tuple[int, ...]
    elements: tuple[PoolElement, ...]
    load_buses: tuple[int, ...]
    design: HeldOutDesign


def _choices(case: Case, split: GenSplit) -> _Choices:
    design = held_out_design(case)
    pool = outage_pool(case)
    loads = tuple(sorted({int(b) + 1 for b in case.net.load.bus[case.net.load.in_service]}))
    if split == "eval":
        return _Choices(case, case.devices.names, tuple(range(HOURS)), pool, loads, design)
    return _Choices(
        case,
        tuple(d for d in case.devices.names if d not in design.dos_devices),
        tuple(h for h in range(HOURS) if h not in design.dos_onset_hours),
        tuple(e for e in pool if e.id not in design.outage_elements),
        loads,
        design,
    )


# ---- drawing ----------------------------------------------------------------------------------

_Rng = np.random.Generator
#: A draw: (name body, description, events).
_Drawn = tuple[str, str, tuple[Event, ...]]


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def _pick(rng: _Rng, items: tuple[str, ...] | tuple[int, ...]) -> int:
    return int(rng.integers(len(items)))


def _end_hour(rng: _Rng, onset_hour: int, p_to_end: float, min_hours: int) -> int:
    """End hour: 24 with probability ``p_to_end`` (or when fewer than ``min_hours`` remain)."""
    to_end = rng.random() < p_to_end
    if to_end or onset_hour + min_hours >= HOURS:
        return HOURS
    return int(rng.integers(onset_hour + min_hours, HOURS + 1))


def _hours_tag(start_hour: int, end_hour: int) -> str:
    return f"h{start_hour:02d}-{end_hour:02d}"


def _span(start_hour: int, end_hour: int) -> str:
    return f"{start_hour:02d}:00-{end_hour:02d}:00"


def _dos(rng: _Rng, device: str, onset_hour: int) -> DeviceUnreachable:
    end = _end_hour(rng, onset_hour, P_DOS_TO_END_OF_DAY, MIN_DOS_HOURS)
    return DeviceUnreachable(device, onset_hour, end)


def _dos_drawn(e: DeviceUnreachable) -> tuple[str, str]:
    return (
        f"{_slug(e.device)}-{_hours_tag(e.start_hour, e.end_hour)}",
        f"{e.device} {_span(e.start_hour, e.end_hour)}",
    )


def _need(items: tuple[object, ...], family: str, c: _Choices, what: str) -> None:
    if not items:
        msg = f"family '{family}' cannot be drawn for case {c.case.name}: it has no {what}"
        raise InputError(msg)


def _draw_normal(rng: _Rng, c: _Choices) -> _Drawn:
    return "normal", "Normal day: no events.", ()


def _draw_dos(rng: _Rng, c: _Choices) -> _Drawn:
    _need(c.dos_devices, "dos", c, "device to DoS")
    device = c.dos_devices[_pick(rng, c.dos_devices)]
    e = _dos(rng, device, c.dos_onsets[_pick(rng, c.dos_onsets)])
    body, text = _dos_drawn(e)
    return f"dos-{body}", f"DoS on {text}: it holds its setpoint, telemetry stale.", (e,)


def _draw_dos2(rng: _Rng, c: _Choices) -> _Drawn:
    _need(c.dos_devices[1:], "dos2", c, "two devices to DoS")
    i, j = (int(x) for x in rng.choice(len(c.dos_devices), size=2, replace=False))
    common = rng.random() < 0.5
    first = c.dos_onsets[_pick(rng, c.dos_onsets)]
    second = first if common else c.dos_onsets[_pick(rng, c.dos_onsets)]
    e1, e2 = _dos(rng, c.dos_devices[i], first), _dos(rng, c.dos_devices[j], second)
    (b1, t1), (b2, t2) = _dos_drawn(e1), _dos_drawn(e2)
    how = "common onset" if common else "independent onsets"
    return f"dos2-{b1}-{b2}", f"DoS on {t1} and {t2} ({how}).", (e1, e2)


def _event_hours(rng: _Rng) -> tuple[int, int]:
    onset = int(rng.integers(HOURS))
    return onset, _end_hour(rng, onset, P_EVENT_TO_END_OF_DAY, MIN_EVENT_HOURS)


def _outage(rng: _Rng, c: _Choices, family: str, elements: tuple[PoolElement, ...]) -> _Drawn:
    _need(elements, family, c, "restorable outage in its screened pool")
    pe = elements[int(rng.integers(len(elements)))]
    start, end = _event_hours(rng)
    tag = _hours_tag(start, end)
    if family == "breaker-trip" or (family == "held-out" and rng.random() < 0.5):
        trip = BreakerTrip(pe.element, pe.buses, start, end)
        text = f"Malicious command trips the breaker of {pe.id}, {_span(start, end)}."
        return f"trip-{pe.slug}-{tag}", text, (trip,)
    out = Outage(pe.element, pe.buses, start, end)
    return f"outage-{pe.slug}-{tag}", f"{pe.id} out of service, {_span(start, end)}.", (out,)


def _draw_line_outage(rng: _Rng, c: _Choices) -> _Drawn:
    return _outage(rng, c, "line-outage", c.elements)


def _draw_breaker_trip(rng: _Rng, c: _Choices) -> _Drawn:
    return _outage(rng, c, "breaker-trip", c.elements)


def _mw_tag(value_mw: float) -> str:
    sign = "m" if value_mw < 0 else ""
    return f"p{sign}{abs(value_mw):g}mw".replace(".", "p")


def _draw_injection(rng: _Rng, c: _Choices) -> _Drawn:
    names = c.case.devices.names
    _need(names, "injection", c, "device")
    device = names[_pick(rng, names)]
    caps = {d.name: d for d in c.case.capacitors}
    oltcs = {d.name: d for d in c.case.oltcs}
    bats = {d.name: d for d in c.case.batteries}
    if device in caps:
        value = float(rng.integers(2))
        tag, what = ("on", "switched on") if value else ("off", "switched off")
    elif device in oltcs:
        o = oltcs[device]
        if rng.random() < 0.5:
            tap = (o.tap_min, o.tap_max)[int(rng.integers(2))]
        else:
            taps = [t for t in range(o.tap_min, o.tap_max + 1) if t != 0]
            tap = taps[int(rng.integers(len(taps)))]
        value = float(tap)
        tag, what = (f"tap{tap}" if tap >= 0 else f"tapm{-tap}"), f"forced to tap {tap}"
    else:
        b = bats[device]
        value = b.p_max_mw if rng.random() < 0.5 else -b.p_max_mw
        tag, what = _mw_tag(value), f"forced to {value:g} MW"
    start, end = _event_hours(rng)
    e = SetpointInjection(device, value, start, end)
    text = f"Malicious command: {device} {what}, {_span(start, end)}."
    return f"inj-{_slug(device)}-{tag}-{_hours_tag(start, end)}", text, (e,)


def _draw_load_loss(rng: _Rng, c: _Choices) -> _Drawn:
    _need(c.load_buses, "load-loss", c, "load")
    bus = c.load_buses[_pick(rng, c.load_buses)]
    lo, hi = LOAD_LOSS_FRACTION_RANGE
    fraction = round(float(rng.uniform(lo, hi)), 2)
    start, end = _event_hours(rng)
    e = LoadLoss(bus, fraction, start, end)
    pct = round(100 * fraction)
    text = f"{pct} % of the load at bus {bus} lost, {_span(start, end)}."
    return f"loadloss-b{bus}-{pct}pct-{_hours_tag(start, end)}", text, (e,)


def _held_out_kinds(c: _Choices) -> tuple[str, ...]:
    d = c.design
    training_devices = tuple(n for n in c.case.devices.names if n not in d.dos_devices)
    kinds = []
    if d.dos_devices:
        kinds.append("device")
    if d.outage_elements:
        kinds.append("element")
    if d.dos_onset_hours and training_devices:
        kinds.append("onset")
    return tuple(kinds)


def _draw_held_out(rng: _Rng, c: _Choices) -> _Drawn:
    kinds = _held_out_kinds(c)
    _need(kinds, "held-out", c, "held-out choice")
    d = c.design
    kind = kinds[int(rng.integers(len(kinds)))]
    if kind == "element":
        held = tuple(e for e in c.elements if e.id in d.outage_elements)
        body, text, events = _outage(rng, c, "held-out", held)
        return f"held-out-{body}", f"Held out: {text}", events
    if kind == "device":
        e = _dos(rng, d.dos_devices[_pick(rng, d.dos_devices)], int(rng.integers(HOURS)))
        why = "a device training never DoSes"
    else:
        devices = tuple(n for n in c.case.devices.names if n not in d.dos_devices)
        onset = d.dos_onset_hours[_pick(rng, d.dos_onset_hours)]
        e = _dos(rng, devices[_pick(rng, devices)], onset)
        why = "an onset hour training never uses for a DoS"
    body, text = _dos_drawn(e)
    return f"held-out-dos-{body}", f"Held out ({why}): DoS on {text}.", (e,)


_DRAWS: Mapping[str, Callable[[_Rng, _Choices], _Drawn]] = MappingProxyType(
    {
        "normal": _draw_normal,
        "dos": _draw_dos,
        "dos2": _draw_dos2,
        "line-outage": _draw_line_outage,
        "breaker-trip": _draw_breaker_trip,
        "injection": _draw_injection,
        "load-loss": _draw_load_loss,
        "held-out": _draw_held_out,
    }
)


# ---- the public API ---------------------------------------------------------------------------


def _drawable(c: _Choices, family: str) -> bool:
    if family == "held-out":
        return bool(_held_out_kinds(c))
    if family in ("dos", "dos2"):
        return len(c.dos_devices) >= (2 if family == "dos2" else 1)
    if family in ("line-outage", "breaker-trip"):
        return bool(c.elements)
    if family == "injection":
        return bool(c.case.devices.names)
    if family == "load-loss":
        return bool(c.load_buses)
    return True


def _held_out_description(d: HeldOutDesign) -> str:
    parts = []
    if d.dos_devices:
        parts.append(f"DoS of {', '.join(d.dos_devices)}")
    if d.outage_elements:
        parts.append(f"outage or trip of {', '.join(d.outage_elements)}")
    if d.dos_onset_hours:
        first, last = min(d.dos_onset_hours), max(d.dos_onset_hours)
        parts.append(f"DoS onsets {first:02d}:00-{last:02d}:00")
    return "choices training never sees: " + "; ".join(parts)


def families(case: Case) -> tuple[Family, ...]:
    """The families that can be drawn for ``case`` (eval split), in :data:`FAMILY_NAMES` order."""
    c = _choices(case, "eval")
    out = []
    for name in FAMILY_NAMES:
        if not _drawable(c, name):
            continue
        if name == "held-out":
            out.append(Family(name, _held_out_description(c.design), True))
        else:
            out.append(Family(name, _DESCRIPTIONS[name], False))
    return tuple(out)


def family_names(case: Case) -> tuple[str, ...]:
    """The names of :func:`families` for ``case``."""
    return tuple(f.name for f in families(case))


def _check_count(what: str, value: int, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        msg = f"{what} must be an integer >= {minimum}, got {value!r}"
        raise InputError(msg)


def _crc(text: str) -> int:
    return zlib.crc32(text.encode("utf-8"))


def _rng(seed: int, *keys: str) -> _Rng:
    return np.random.default_rng(np.random.SeedSequence([seed, *map(_crc, keys)]))


def _scenario(drawn: _Drawn, tag: str) -> Scenario:
    body, description, events = drawn
    name = f"gen-{body}-{tag}"
    assert _SAFE_NAME.fullmatch(name), name
    return Scenario(name, description, events)


def generate(
    case: Case, family: str, n: int, seed: int, *, split: GenSplit = "train"
) -> tuple[Scenario, ...]:
    """``n`` scenarios of ``family`` for ``case``, deterministic in its arguments.

    The same (case name, family, n, seed, split) gives the same scenarios; see the module
    docstring for the families, the splits and the seed contract.

    Args:
        case: the case (its name, devices, loads and outage pool).
        family: a name of :data:`FAMILY_NAMES`.
        n: how many scenarios (>= 1).
        seed: a non-negative integer.
        split: ``train`` (held-out choices excluded) or ``eval`` (the full family).

    Raises:
        InputError: unknown family or split, ``n < 1``, a negative seed, the train split of
            ``held-out``, or a family the case cannot draw (no device, load or pool element).
    """
    if family not in FAMILY_NAMES:
        msg = f"unknown scenario family {family!r} (known: {', '.join(FAMILY_NAMES)})"
        raise InputError(msg)
    if split not in SPLITS:
        msg = f"unknown split {split!r} (known: {', '.join(SPLITS)})"
        raise InputError(msg)
    _check_count("n", n, 1)
    _check_count("seed", seed, 0)
    if family == "held-out" and split == "train":
        msg = "family 'held-out' has no train split (it is what training never sees): use eval"
        raise InputError(msg)
    c = _choices(case, split)
    rng = _rng(seed, case.name, family, split)
    draw = _DRAWS[family]
    return tuple(_scenario(draw(rng, c), f"{split}-s{seed}-{k}") for k in range(n))


def training_mixture(case: Case, n: int, seed: int) -> tuple[Scenario, ...]:
    """``n`` train-split scenarios, each of a family drawn with :data:`MIXTURE_WEIGHTS`.

    Families the case cannot draw are left out and the other weights renormalized.
    Deterministic in (case name, n, seed).

    Raises:
        InputError: ``n < 1`` or a negative seed.
    """
    _check_count("n", n, 1)
    _check_count("seed", seed, 0)
    c = _choices(case, "train")
    names = [f for f in MIXTURE_WEIGHTS if _drawable(c, f)]
    weights = np.array([MIXTURE_WEIGHTS[f] for f in names])
    rng = _rng(seed, case.name, "mixture")
    out = []
    for k in range(n):
        family = names[int(rng.choice(len(names), p=weights / weights.sum()))]
        out.append(_scenario(_DRAWS[family](rng, c), f"mix-s{seed}-{k}"))
    return tuple(out)
