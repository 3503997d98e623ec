"""pandapower's WLS input, converted once per measurement structure and refilled each hour.

pandapower's estimator takes its input as an ``ExtendedPPCI``: the network converted to its
internal model, the measurement table mapped onto it, and the measurement vector ``z``, its
standard deviations and the start state. ``pp2eppci`` builds all of it from the pandapower
tables on every call, and that conversion (pandas work) took about 60 % of an estimate (a
cProfile of the dataset generator on wscc9). Hour to hour only the readings and the start
change; the network the control centre believes in and the set of usable measurements rarely
do. So the conversion is kept per *structure*: the model's taps, capacitors and open branches,
and the (position, kind, element, side, σ) of each usable measurement (the zero-injection
buses follow from these). A structure met again refills a copy of its template:

* ``z``: each reading times its measurement's factor (p and q per unit of the base, with
  pandapower's sign, angles in radians). The factors are pandapower's own: when a conversion
  holds a measurement not met before, it runs a second time with every reading at 1, and its
  ``z`` is each measurement's factor. A factor is kept per measurement *identity* (kind,
  element, side, σ), not per kind: pandapower weights and unweights each reading,
  ``(w·v)·(1/w)`` with w = 1/σ², so the factor depends on σ in its last digit. Every
  conversion's own ``z`` is checked against the factors.
* the start state: each bus at this hour's start (``vm_pu``, ``va_degree``; buses of the
  internal model that no pandapower bus maps to at 1 pu, 0°).

The refill is also applied to a freshly converted input, so an estimate does not depend on
whether its structure was met before (a resumed run estimates as an uninterrupted one).
"""

from __future__ import annotations

import copy
import warnings
from collections import OrderedDict
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pandapower as pp
import pandas as pd
from pandapower.estimation.ppc_conversion import ExtendedPPCI, pp2eppci

_I64 = npt.NDArray[np.int64]
_F64 = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class WlsInput:
    """One hour's input to pandapower's WLS.

    Attributes:
        eppci: pandapower's ``ExtendedPPCI``, this hour's own (estimating it mutates it).
        bus_lookup: (n_bus_pd,) index of each pandapower bus (``net.bus.index`` order) in the
            internal model; outside ``[0, n_internal)`` for a bus the model left out.
    """

    eppci: ExtendedPPCI
    bus_lookup: _I64


@dataclass(frozen=True, slots=True)
class _Template:
    eppci: ExtendedPPCI  # never estimated on: each hour gets a copy
    rows: _I64  # (m,) input position of each z entry, -1 for a virtual measurement
    factor: _F64  # (m,) z = factor * reading on the real rows (0 on the virtual ones)
    bus_lookup: _I64
    ppci_of: _I64  # internal bus index of each pandapower bus that maps into the model
    pd_of: _I64  # the position of that bus in net.bus.index


class WlsInputs:
    """The converted WLS inputs of one estimator's network, by measurement structure.

    Args:
        capacity: structures kept (least recently used ones dropped); the network and
            measurement conversion of an illinois200-sized case is about 1 MB.
    """

    def __init__(self, capacity: int = 16) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = capacity
        self._templates: OrderedDict[Hashable, _Template] = OrderedDict()
        self._factors: dict[Hashable, float] = {}  # by measurement identity
        #: conversions run (misses) and structures met again (hits), for tests and logs
        self.misses = 0
        self.hits = 0

    def get(
        self,
        structure: Hashable,
        net: pp.pandapowerNet,
        meas_of: Callable[[], tuple[pd.DataFrame, Sequence[Hashable]]],
        zero_injection: list[int],
        readings: _F64,
        vm_start_pu: _F64,
        va_start_degree: _F64,
    ) -> WlsInput:
        """This hour's input.

        Args:
            structure: identifies the model state and the measurements used (kind, element,
                side, σ per input position), which fix ``zero_injection``; equal keys must mean
                an equal conversion.
            net: the estimator's pandapower network, in the state ``structure`` names.
            meas_of: pandapower's measurement table of the measurements used (index = input
                position, readings in its conventions), and each input position's identity
                (what the measurement is without its reading: a reading of one identity is
                always converted by the same factor); called only to convert.
            zero_injection: pandapower bus indices that get virtual P = Q = 0 measurements.
            readings: (n_input,) every input position's reading, pandapower's conventions.
            vm_start_pu: (n_bus_pd,) start magnitudes, ``net.bus.index`` order.
            va_start_degree: (n_bus_pd,) start angles, degrees.

        Raises:
            UserWarning, ValueError, IndexError, numpy.linalg.LinAlgError: pandapower could not
                convert the input (the estimator's failures).
            RuntimeError: pandapower's conversion of a reading is not its reading times the
                conversion of a 1, or not the same for one identity (a pandapower change this
                module does not know).
        """
        template = self._templates.get(structure)
        if template is None:
            template = self._convert(net, *meas_of(), zero_injection)
            self._templates[structure] = template
            if len(self._templates) > self.capacity:
                self._templates.popitem(last=False)
            self.misses += 1
        else:
            self._templates.move_to_end(structure)
            self.hits += 1
        return self._fill(template, readings, vm_start_pu, va_start_degree)

    # -- conversion (a miss) ---------------------------------------------------------------
    def _convert(
        self,
        net: pp.pandapowerNet,
        meas: pd.DataFrame,
        identity: Sequence[Hashable],
        zero: list[int],
    ) -> _Template:
        net.measurement = meas
        eppci = _pp2eppci(net, zero)
        rows = np.asarray(eppci.pp_meas_indices, dtype=np.int64)
        real = rows >= 0
        keys = [identity[int(r)] for r in rows[real]]
        if any(k not in self._factors for k in keys):
            self._learn(net, meas, zero, rows, keys)
        factor = np.zeros(len(rows))
        factor[real] = [self._factors[k] for k in keys]
        z = np.asarray(eppci.z, dtype=float)
        readings = meas["value"].to_numpy(dtype=float)[meas.index.get_indexer(rows[real])]
        want = factor[real] * readings
        if not np.allclose(z[real], want, rtol=1e-12, atol=1e-15):
            worst = keys[int(np.argmax(np.abs(z[real] - want)))]
            raise RuntimeError(f"pandapower's conversion of {worst} is not linear")
        lookup_all = np.asarray(net._pd2ppc_lookups["bus"], dtype=np.int64)  # noqa: SLF001
        lookup = lookup_all[np.asarray(net.bus.index, dtype=np.int64)]
        n_internal = eppci["bus"].shape[0]
        inside = np.flatnonzero((lookup >= 0) & (lookup < n_internal))
        return _Template(eppci, rows, factor, lookup, lookup[inside], inside)

    def _learn(
        self,
        net: pp.pandapowerNet,
        meas: pd.DataFrame,
        zero: list[int],
        rows: _I64,
        keys: list[Hashable],
    ) -> None:
        """Each measurement's factor: pandapower's conversion of a reading of 1."""
        ones = meas.copy()
        ones["value"] = 1.0
        net.measurement = ones
        try:
            probe = _pp2eppci(net, zero)
        finally:
            net.measurement = meas
        if not np.array_equal(np.asarray(probe.pp_meas_indices), rows):
            raise RuntimeError("pandapower orders the same measurements differently")
        z = np.asarray(probe.z, dtype=float)[rows >= 0]
        for key, f in zip(keys, z.tolist(), strict=True):
            if f == 0.0:
                raise RuntimeError(f"pandapower converts a reading of 1 of {key} to 0")
            if self._factors.setdefault(key, f) != f:
                raise RuntimeError(f"pandapower converts {key} by {f}, not {self._factors[key]}")

    # -- refill (every hour) ---------------------------------------------------------------
    @staticmethod
    def _fill(t: _Template, readings: _F64, vm: _F64, va_degree: _F64) -> WlsInput:
        e = copy.copy(t.eppci)  # shares the network arrays and the admittances (read only)
        z = np.asarray(t.eppci.z, dtype=float).copy()
        real = t.rows >= 0
        z[real] = t.factor[real] * readings[t.rows[real]]
        e.z = z
        e.r_cov = np.asarray(t.eppci.r_cov, dtype=float).copy()  # the WLS floors it in place
        n = e["bus"].shape[0]
        v0, d0 = np.ones(n), np.zeros(n)
        v0[t.ppci_of] = vm[t.pd_of]
        d0[t.ppci_of] = np.radians(va_degree[t.pd_of])
        slack = ~e.non_slack_bus_mask
        d0[slack] = t.eppci.delta_init[slack]  # the reference: the model's slack angle
        e.v_init, e.delta_init = v0, d0
        e.E_init = np.r_[d0[e.non_slack_bus_mask], v0]
        e.v, e.delta, e.E = v0.copy(), d0.copy(), e.E_init.copy()
        return WlsInput(e, t.bus_lookup)


def _pp2eppci(net: pp.pandapowerNet, zero: list[int]) -> ExtendedPPCI:
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        _, _, eppci = pp2eppci(net, zero_injection=zero, algorithm="wls")
    return eppci
