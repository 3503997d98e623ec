"""Cases: the paper's augmented WSCC-9 and IEEE-24 systems, load profiles and scenarios."""

from gridresponder.band import VM_TOL_PU, VoltageBand
from gridresponder.cases.augment import Battery, Capacitor, DeviceKind, Devices, Oltc, augment
from gridresponder.cases.registry import Case, case_from_spec, case_names, load_case
from gridresponder.cases.spec import CaseSpec, load_spec, parse_spec

__all__ = [
    "VM_TOL_PU",
    "Battery",
    "Capacitor",
    "Case",
    "CaseSpec",
    "DeviceKind",
    "Devices",
    "Oltc",
    "VoltageBand",
    "augment",
    "case_from_spec",
    "case_names",
    "load_case",
    "load_spec",
    "parse_spec",
]
