"""The case registry: named, augmented cases built on pandapower networks.

``load_case("wscc9")`` and ``load_case("ieee24")`` build the paper's augmented systems from the
TOML specs shipped in ``cases/data/``; any other name is looked up as ``<name>.toml`` there, and
:func:`case_from_spec` accepts a user's own spec file (so users can bring their own grid).
"""

from __future__ import annotations

import copy
import functools
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandapower as pp

from gridresponder.cases.augment import Battery, Capacitor, Devices, Oltc, augment, base_network
from gridresponder.cases.spec import CaseSpec, load_spec, parse_spec
from gridresponder.errors import InputError

_DATA = resources.files("gridresponder.cases") / "data"


@dataclass(frozen=True, eq=False)
class Case:
    """An augmented case: the pandapower network plus its devices and limits.

    ``net`` is the reference model; treat it as read-only (use :meth:`copy_net` to modify).
    Bus numbers everywhere are the case's own (pandapower index + 1).

    Attributes:
        spec: the spec the case was built from.
        net: the augmented pandapower network (devices at neutral: capacitors off, taps at 0,
            batteries idle).
        devices: the controllable devices placed by the spec.
    """

    spec: CaseSpec
    net: pp.pandapowerNet
    devices: Devices

    @property
    def name(self) -> str:
        """Case name (``wscc9``, ``ieee24``, ...)."""
        return self.spec.name

    @property
    def capacitors(self) -> tuple[Capacitor, ...]:
        """Capacitors in spec order."""
        return self.devices.capacitors

    @property
    def oltcs(self) -> tuple[Oltc, ...]:
        """OLTCs in spec order."""
        return self.devices.oltcs

    @property
    def batteries(self) -> tuple[Battery, ...]:
        """Batteries in spec order."""
        return self.devices.batteries

    @property
    def bus_numbers(self) -> npt.NDArray[np.int64]:
        """(n_bus,) the case's own 1-based bus numbers, in pandapower index order."""
        return np.asarray(self.net.bus.index, dtype=np.int64) + 1

    @property
    def n_bus(self) -> int:
        """Number of buses."""
        return len(self.net.bus)

    def substation_of(self, bus: int) -> str | None:
        """The substation (cyber zone) a bus belongs to, if the spec names one."""
        for sub, buses in self.spec.substations:
            if bus in buses:
                return sub
        return None

    def copy_net(self) -> pp.pandapowerNet:
        """A deep copy of the network, safe to modify."""
        return copy.deepcopy(self.net)


def case_names() -> tuple[str, ...]:
    """Names of the shipped cases."""
    return tuple(
        sorted(p.name.removesuffix(".toml") for p in _DATA.iterdir() if p.name.endswith(".toml"))
    )


def case_from_spec(spec: CaseSpec) -> Case:
    """Build a case from a spec (base network + augmentation)."""
    net, devices = augment(base_network(spec.base), spec)
    return Case(spec, net, devices)


@functools.lru_cache(maxsize=16)
def _load_cached(name: str) -> Case:
    import tomllib

    path = _DATA / f"{name}.toml"
    spec = parse_spec(tomllib.loads(path.read_text(encoding="utf-8")), f"{name}.toml")
    return case_from_spec(spec)


def is_spec_file(name: str) -> bool:
    """Whether a ``--case`` value names a spec file (a path ending in ``.toml``), not a case."""
    return name.endswith(".toml")


def load_case(name: str) -> Case:
    """The named shipped case, or a spec file path ending in ``.toml``.

    Raises:
        InputError: unknown case name or invalid spec.
    """
    if is_spec_file(name):
        return case_from_spec(load_spec(Path(name)))
    if name not in case_names():
        msg = f"unknown case '{name}' (known: {', '.join(case_names())})"
        raise InputError(msg)
    return _load_cached(name)
