"""Action and observation layouts of :class:`~gridresponder.env.voltvar.VoltVarEnv`.

The layouts live below the env, in :mod:`gridresponder.cases.layout` (the control centre
builds observations and decodes actions without importing the env); this module re-exports
them for the env and its users, and adds the env's own battery-mode check. The block table
of the observation is in :mod:`gridresponder.cases.layout`.
"""

from __future__ import annotations

from gridresponder.cases.layout import (
    N_BATTERY_LEVELS,
    RTT_OBS_MAX_MS,
    VM_OBS_MAX_PU,
    VM_OBS_MIN_PU,
    ActionLayout,
    Decoded,
    ObservationLayout,
    age_feature,
    hold_mask,
    observation_vector,
    rtt_feature,
)
from gridresponder.errors import InputError

__all__ = [
    "N_BATTERY_LEVELS",
    "RTT_OBS_MAX_MS",
    "VM_OBS_MAX_PU",
    "VM_OBS_MIN_PU",
    "ActionLayout",
    "Decoded",
    "ObservationLayout",
    "age_feature",
    "check_battery_mode",
    "hold_mask",
    "observation_vector",
    "rtt_feature",
]


def check_battery_mode(battery: str) -> bool:
    """``True`` for ``"continuous"``, ``False`` for ``"discrete"``.

    Raises:
        InputError: any other value.
    """
    if battery not in ("discrete", "continuous"):
        msg = f"battery must be 'discrete' or 'continuous', got {battery!r}"
        raise InputError(msg)
    return battery == "continuous"
