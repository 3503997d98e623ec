"""Trained Volt-Var policies for the control centre, without the env.

:func:`load_policy` loads an SB3 model and its sidecar; :meth:`LoadedPolicy.act` turns the
full observation (:class:`~gridresponder.cases.layout.ObservationLayout`) into device
settings. The agent's view (RID reduction, relative tap steps) is applied by the pure
functions of :mod:`gridresponder.policy.transforms`, which the training wrappers share.
This package imports only ``cases`` and ``errors`` of GridResponder (plus numpy, gymnasium,
SB3 / sb3-contrib).
"""

from gridresponder.policy.loaded import (
    LoadedPolicy,
    PolicyMeta,
    algo_class,
    case_policy_path,
    load_policy,
)
from gridresponder.policy.transforms import ReducedSpace, Reduction, TapDeltaCoding

__all__ = [
    "LoadedPolicy",
    "PolicyMeta",
    "Reduction",
    "ReducedSpace",
    "TapDeltaCoding",
    "algo_class",
    "case_policy_path",
    "load_policy",
]
