"""RID.md §7 'csg' vector and §3 grouping rules."""

from __future__ import annotations

import numpy as np
import pytest

from gridresponder.rid.groups import control_support_groups, coupling_index
from gridresponder.rid.roles import roles

PSI = np.array([[1, 2, -1, 0, 0], [1, 2.1, -1, 1, 0]], dtype=float)


def test_csg_default() -> None:
    assert control_support_groups(PSI, 0.9) == [(0, 1, 2), (3,), (4,)]


def test_csg_signed() -> None:
    assert control_support_groups(PSI, 0.9, signed=True) == [(0, 1), (2,), (3,), (4,)]


def test_zero_vector_ci() -> None:
    ci = coupling_index(PSI)
    assert ci[4, 4] == 1.0
    assert np.all(ci[4, :4] == 0.0)
    assert ci[0, 2] == pytest.approx(1.0)


def _chain() -> np.ndarray:
    ang = np.deg2rad([0.0, 20.0, 40.0])
    return np.vstack([np.cos(ang), np.sin(ang)])


def test_chain_single_vs_complete() -> None:
    psi = _chain()
    assert control_support_groups(psi, 0.9, method="single") == [(0, 1, 2)]
    comp = control_support_groups(psi, 0.9, method="complete")
    assert len(comp) == 2
    avg = control_support_groups(psi, 0.9, method="average")
    assert len(avg) in (1, 2)


def test_states_axis_equivalent_states() -> None:
    psi = np.array([[1.0, 2.0, 0.0], [2.0, 4.0, 0.0], [0.0, 0.0, 1.0]])
    assert control_support_groups(psi, axis="states") == [(0, 1), (2,)]


def test_parallel_group_members_never_critical() -> None:
    psi = np.array([[1.0, 2.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    groups = control_support_groups(psi)
    res = roles(psi)
    for g in groups:
        if len(g) >= 2:
            assert not set(g) & set(res.critical)
            assert len(set(g) & set(res.essential)) <= 1
