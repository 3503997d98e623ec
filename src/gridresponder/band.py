"""The normal voltage band: its limits, its one tolerance and the counts over it.

A case's band is ``case.spec.band`` (:attr:`~gridresponder.cases.spec.CaseSpec.band`). Every
layer that asks "is this bus voltage outside the band?" asks a :class:`VoltageBand`,
so the limits and the tolerance live here once:

* A voltage is **violated** when it lies below ``vm_min_pu - tol_pu`` or above
  ``vm_max_pu + tol_pu``. The tolerance (:data:`VM_TOL_PU`, 1e-6 pu, the same as the
  power-flow results and the env) keeps a PV bus held exactly at 1.05 pu in band.
* A NaN voltage is **not** a violation by default (every comparison with NaN is false, which
  is what the power-flow results, the env and the assessment have always done). Callers that
  treat an unknown voltage as a violation pass ``nan_violates=True``.
* The **excess** (:meth:`VoltageBand.excess_pu`, the reward's F_volt) is measured from the
  limits themselves, not from the widened ones, and NaN adds nothing to it.

This module sits beside :mod:`gridresponder.errors`, outside the layers, and imports only
numpy: the light modules (reward, assessment, HMI) use it without loading pandapower (which
``import gridresponder.cases`` does, ~4.5 s), and the fusion package, which works on arrays
only, may use :func:`band_violated` too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gridresponder.errors import InputError

#: The project's one voltage-band tolerance, p.u.
VM_TOL_PU = 1e-6


@dataclass(frozen=True, slots=True)
class VoltageBand:
    """The allowed bus-voltage band ``[vm_min_pu, vm_max_pu]`` with its tolerance.

    Attributes:
        vm_min_pu: lowest normal bus voltage, per unit.
        vm_max_pu: highest normal bus voltage, per unit.
        tol_pu: how far beyond a limit a voltage may lie and still count as in band, p.u.

    Raises:
        InputError: unless ``0 < vm_min_pu < vm_max_pu`` and ``tol_pu >= 0``.
    """

    vm_min_pu: float = 0.95
    vm_max_pu: float = 1.05
    tol_pu: float = VM_TOL_PU

    def __post_init__(self) -> None:
        """Check the limits and the tolerance."""
        if not 0.0 < self.vm_min_pu < self.vm_max_pu:
            msg = f"need 0 < vm_min_pu < vm_max_pu, got {self.vm_min_pu}, {self.vm_max_pu}"
            raise InputError(msg)
        if not self.tol_pu >= 0.0:
            msg = f"tol_pu must be >= 0, got {self.tol_pu}"
            raise InputError(msg)

    @property
    def lo_pu(self) -> float:
        """Lowest voltage still in band, tolerance included, p.u."""
        return self.vm_min_pu - self.tol_pu

    @property
    def hi_pu(self) -> float:
        """Highest voltage still in band, tolerance included, p.u."""
        return self.vm_max_pu + self.tol_pu

    def below(self, vm_pu: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """Elementwise: the voltage is under the band (NaN is not).

        Args:
            vm_pu: bus voltage magnitudes, p.u. (any shape).
        """
        return np.asarray(vm_pu, dtype=float) < self.lo_pu

    def above(self, vm_pu: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """Elementwise: the voltage is over the band (NaN is not).

        Args:
            vm_pu: bus voltage magnitudes, p.u. (any shape).
        """
        return np.asarray(vm_pu, dtype=float) > self.hi_pu

    def violated(
        self, vm_pu: npt.ArrayLike, *, nan_violates: bool = False
    ) -> npt.NDArray[np.bool_]:
        """Elementwise: the voltage is outside the band.

        Args:
            vm_pu: bus voltage magnitudes, p.u. (any shape).
            nan_violates: count a non-finite voltage (NaN, ±inf) as outside the band; by
                default NaN is in band and ±inf follow the comparisons.

        Returns:
            A boolean array of ``vm_pu``'s shape.
        """
        return band_violated(
            vm_pu, self.vm_min_pu, self.vm_max_pu, self.tol_pu, nan_violates=nan_violates
        )

    def violations(self, vm_pu: npt.ArrayLike, *, nan_violates: bool = False) -> int:
        """Number of voltages outside the band (see :meth:`violated` for ``nan_violates``).

        Args:
            vm_pu: bus voltage magnitudes, p.u. (any shape).
            nan_violates: count a non-finite voltage as outside the band.
        """
        return int(np.count_nonzero(self.violated(vm_pu, nan_violates=nan_violates)))

    def excess_pu(self, vm_pu: Sequence[float] | npt.NDArray[np.float64]) -> float:
        r"""Sum of the band excesses :math:`\sum_n (V_n - \bar V)_+ + (\underline V - V_n)_+`, p.u.

        Measured from ``vm_min_pu`` / ``vm_max_pu`` themselves (the tolerance only decides
        what :meth:`violations` counts); a NaN voltage adds nothing. The arithmetic is the
        reward's F_volt, bit for bit: over-voltages summed, then under-voltages, in order.

        Args:
            vm_pu: (n_bus,) bus voltage magnitudes, p.u. (a list is fastest).
        """
        return band_excess_pu(vm_pu, self.vm_min_pu, self.vm_max_pu)


def band_excess_pu(
    vm_pu: Sequence[float] | npt.NDArray[np.float64], vm_min_pu: float, vm_max_pu: float
) -> float:
    r"""Sum of the band excesses :math:`\sum_n (V_n - \bar V)_+ + (\underline V - V_n)_+`, p.u.

    The one implementation behind :meth:`VoltageBand.excess_pu` and the reward's F_volt, for
    hot loops that hold the limits as floats. NaN adds nothing.

    Args:
        vm_pu: (n_bus,) bus voltage magnitudes, p.u. (a list is fastest).
        vm_min_pu: lower limit, p.u.
        vm_max_pu: upper limit, p.u.
    """
    vm: Sequence[float] = vm_pu.tolist() if isinstance(vm_pu, np.ndarray) else vm_pu
    over = sum(v - vm_max_pu for v in vm if v > vm_max_pu)
    under = sum(vm_min_pu - v for v in vm if v < vm_min_pu)
    return float(over + under)


def band_violated(
    vm_pu: npt.ArrayLike,
    vm_min_pu: float,
    vm_max_pu: float,
    tol_pu: float = VM_TOL_PU,
    *,
    nan_violates: bool = False,
) -> npt.NDArray[np.bool_]:
    """Elementwise: the voltage lies outside ``[vm_min_pu - tol_pu, vm_max_pu + tol_pu]``.

    The one implementation behind :meth:`VoltageBand.violated`, for code that holds the
    limits as floats (the fusion package, which may not import the cases).

    Args:
        vm_pu: bus voltage magnitudes, p.u. (any shape).
        vm_min_pu: lower limit, p.u.
        vm_max_pu: upper limit, p.u.
        tol_pu: band tolerance, p.u.
        nan_violates: count a non-finite voltage (NaN, ±inf) as outside the band; by
            default NaN is in band and ±inf follow the comparisons.

    Returns:
        A boolean array of ``vm_pu``'s shape.
    """
    vm = np.asarray(vm_pu, dtype=float)
    bad = (vm < vm_min_pu - tol_pu) | (vm > vm_max_pu + tol_pu)
    return bad | ~np.isfinite(vm) if nan_violates else bad
