"""GridResponder assess layer: state evaluation (normal/abnormal, disturbance class, consequences).

Public API: :class:`~gridresponder.assess.state.StepEvidence`,
:class:`~gridresponder.assess.state.StateAssessment`,
:class:`~gridresponder.assess.state.AssessConfig`,
:func:`~gridresponder.assess.state.assess_step` and
:func:`~gridresponder.assess.state.bench_assess`.
"""

from gridresponder.assess.state import (
    DISTURBANCE_CLASSES,
    AlertSummary,
    AssessConfig,
    DisturbanceClass,
    StateAssessment,
    StepEvidence,
    assess_step,
    bench_assess,
)

__all__ = [
    "DISTURBANCE_CLASSES",
    "AlertSummary",
    "AssessConfig",
    "DisturbanceClass",
    "StateAssessment",
    "StepEvidence",
    "assess_step",
    "bench_assess",
]
