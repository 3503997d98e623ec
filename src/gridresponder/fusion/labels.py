"""The label rules of a fusion table, in one place: ``violating`` and the four-way ``cause``.

Re-exported by :mod:`gridresponder.fusion.features` (the table schema), which is where a
dataset generator imports them from. Two labels, deliberately separate:

* **violating** (:class:`LabelRule`, :func:`stability_labels`): the *physical truth* of an
  hour, from the plant's true voltages, loadings and power-flow convergence: any bus outside
  the band, any branch overloaded, or a diverged flow. ``use_channel_loss`` defaults to
  **False**: a lost control channel is a cyber symptom, not a violation of the grid, and a
  label that includes it copies the ``rtt_timed_out`` column into the target (the planted
  copy issue 15 is about). A v1 generator that wants the old rule passes
  ``LabelRule(use_channel_loss=True)``.
* **cause** (:func:`cause_labels`): which *kind of event* is active in an hour, from the
  plant's event timeline: ``none`` (0), ``cyber`` (1), ``physical`` (2),
  ``cyber_physical`` (3). An hour is ``cyber_physical`` when a cyber-physical event (an
  injection that trips a breaker, a DoS during a contingency) is active, or a cyber and a
  physical event are active together. Benign events (network congestion, an outstation
  restart, maintenance traffic, telemetry dropouts) are not events of any nature here, and
  a heavy-load hour that violates with no event active is cause ``none``: cause says *why*,
  violating says *whether*. The table's ``label`` (abnormal) is ``cause != none``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gridresponder.errors import InputError

#: The four causes, indexed by the ``cause`` column's integer.
CAUSES: tuple[str, ...] = ("none", "cyber", "physical", "cyber_physical")
CAUSE_NONE, CAUSE_CYBER, CAUSE_PHYSICAL, CAUSE_CYBER_PHYSICAL = 0, 1, 2, 3


@dataclass(frozen=True, slots=True)
class LabelRule:
    """The configurable ``violating`` rule (the paper's exact rule is unknown; DNP3.md §D.3).

    A state violates (label 1) if any *enabled* condition holds.

    Attributes:
        vm_min_pu: lowest allowed bus voltage, per unit.
        vm_max_pu: highest allowed bus voltage, per unit.
        loading_max_percent: a branch is overloaded above this % of its rating.
        use_voltage: enable the voltage-band condition.
        use_overload: enable the branch-overload condition.
        use_divergence: enable the diverged-power-flow condition.
        use_channel_loss: enable the lost-control-channel condition. Off by default: it is a
            cyber symptom, and with it ``violating`` would copy ``rtt_timed_out`` (module
            docstring).
        tol_pu: a voltage counts as outside the band only beyond it by more than this, pu
            (PV buses regulated at exactly 1.05 pu solve to 1.05 + 1e-12).
    """

    vm_min_pu: float = 0.95
    vm_max_pu: float = 1.05
    loading_max_percent: float = 100.0
    use_voltage: bool = True
    use_overload: bool = True
    use_divergence: bool = True
    use_channel_loss: bool = False
    tol_pu: float = 1e-6

    def __post_init__(self) -> None:
        if self.tol_pu < 0.0:
            raise InputError(f"need tol_pu >= 0, got {self.tol_pu}")
        if not 0.0 < self.vm_min_pu < self.vm_max_pu:
            msg = f"need 0 < vm_min_pu < vm_max_pu, got {self.vm_min_pu}, {self.vm_max_pu}"
            raise InputError(msg)
        if not self.loading_max_percent > 0.0:
            msg = f"need loading_max_percent > 0, got {self.loading_max_percent}"
            raise InputError(msg)


def stability_labels(
    vm_pu: npt.ArrayLike,
    i_ka: npt.ArrayLike,
    *,
    max_i_ka: npt.ArrayLike,
    converged: npt.ArrayLike,
    channel_lost: npt.ArrayLike,
    rule: LabelRule | None = None,
) -> npt.NDArray[np.int64]:
    """Label states non-violating (0) or violating (1) with :class:`LabelRule`.

    Args:
        vm_pu: (n, n_bus) true bus voltage magnitudes, per unit.
        i_ka: (n, n_branch) true branch current magnitudes, kA.
        max_i_ka: (n_branch,) branch ratings, kA (loading % = 100 * i_ka / max_i_ka).
        converged: (n,) True where the AC power flow converged.
        channel_lost: (n,) True where a control channel was lost (used only with
            ``rule.use_channel_loss``).
        rule: the rule; default :class:`LabelRule()`.

    Returns:
        (n,) int64 labels, 1 = violating.
    """
    rule = rule or LabelRule()
    vm = np.atleast_2d(np.asarray(vm_pu, dtype=float))
    cur = np.atleast_2d(np.asarray(i_ka, dtype=float))
    rating = np.asarray(max_i_ka, dtype=float).reshape(-1)
    conv = np.asarray(converged, dtype=bool).reshape(-1)
    lost = np.asarray(channel_lost, dtype=bool).reshape(-1)
    n = vm.shape[0]
    if cur.shape[0] != n or conv.shape[0] != n or lost.shape[0] != n:
        msg = f"label inputs disagree on the number of states ({n} voltage rows)"
        raise InputError(msg)
    if rating.shape[0] != cur.shape[1] or np.any(rating <= 0):
        msg = f"max_i_ka needs {cur.shape[1]} positive ratings, got shape {rating.shape}"
        raise InputError(msg)
    unstable = np.zeros(n, dtype=bool)
    if rule.use_voltage:
        lo, hi = rule.vm_min_pu - rule.tol_pu, rule.vm_max_pu + rule.tol_pu
        unstable |= np.any((vm < lo) | (vm > hi), axis=1)
    if rule.use_overload:
        unstable |= np.any(100.0 * cur / rating > rule.loading_max_percent, axis=1)
    if rule.use_divergence:
        unstable |= ~conv
    if rule.use_channel_loss:
        unstable |= lost
    return unstable.astype(np.int64)


def _flags(values: npt.ArrayLike, name: str) -> npt.NDArray[np.bool_]:
    arr = np.asarray(values).reshape(-1)
    if arr.size and not np.all(np.isin(arr, (0, 1, False, True))):
        msg = f"cause input {name!r} must hold booleans (0/1)"
        raise InputError(msg)
    return arr.astype(bool)


def cause_labels(
    cyber: npt.ArrayLike, physical: npt.ArrayLike, cyber_physical: npt.ArrayLike
) -> npt.NDArray[np.int64]:
    """The cause of each hour from which kinds of event are active in it.

    Args:
        cyber: (n,) True where a cyber event (no physical effect) is active.
        physical: (n,) True where a physical event (no cyber trace) is active.
        cyber_physical: (n,) True where a cyber-physical event is active.
            Benign events (congestion, restarts, maintenance, dropouts) belong in none of
            the three.

    Returns:
        (n,) int64 indices into :data:`CAUSES`: 3 if ``cyber_physical`` or (``cyber`` and
        ``physical``), else 1 if ``cyber``, else 2 if ``physical``, else 0.
    """
    cy = _flags(cyber, "cyber")
    ph = _flags(physical, "physical")
    cp = _flags(cyber_physical, "cyber_physical")
    if not cy.shape == ph.shape == cp.shape:
        msg = f"cause inputs differ in length ({cy.size}, {ph.size}, {cp.size})"
        raise InputError(msg)
    out = np.full(cy.shape, CAUSE_NONE, dtype=np.int64)
    out[cy] = CAUSE_CYBER
    out[ph] = CAUSE_PHYSICAL
    out[cp | (cy & ph)] = CAUSE_CYBER_PHYSICAL
    return out
