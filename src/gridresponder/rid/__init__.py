"""RID (Role and Interaction Discovery): sensitivities, control support groups, roles.

Public entry points (see RID.md): :func:`rid_analyze`, :func:`rid_after_loss`,
:func:`build_psi` (with :class:`Controller`, :class:`State`, :class:`OperatingPoint`),
:func:`roles`, :func:`control_support_groups`.
"""

from gridresponder.rid.analysis import DeviceRoles, RidDelta, RidResult, rid_after_loss, rid_analyze
from gridresponder.rid.groups import control_support_groups, coupling_index
from gridresponder.rid.jacobian import OperatingPoint, factorize
from gridresponder.rid.psi import (
    Controller,
    PsiMatrix,
    State,
    build_psi,
    overloaded_branches,
    violated_buses,
)
from gridresponder.rid.roles import RoleResult, criticality_index, minimal_cut_sets, roles

__all__ = [
    "Controller",
    "DeviceRoles",
    "OperatingPoint",
    "PsiMatrix",
    "RidDelta",
    "RidResult",
    "RoleResult",
    "State",
    "build_psi",
    "control_support_groups",
    "coupling_index",
    "criticality_index",
    "factorize",
    "minimal_cut_sets",
    "overloaded_branches",
    "rid_after_loss",
    "rid_analyze",
    "roles",
    "violated_buses",
]
