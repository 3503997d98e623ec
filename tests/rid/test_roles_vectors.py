"""RID.md §7 test vectors T1–T6, T8, T10 for the Peters–Wilkinson roles."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from gridresponder.rid.matroid import matroid_cut_sets, matroid_roles
from gridresponder.rid.roles import criticality_index, minimal_cut_sets, roles


def psi_of(A: list[list[float]]) -> np.ndarray:
    """The vectors are given as A = Ψᵀ (rows = controllers)."""
    return np.asarray(A, dtype=float).T


def test_t1() -> None:
    res = roles(psi_of([[1, 2], [1, 2], [0, 1]]))
    assert res.rank == 2
    assert res.essential == (0, 2)
    assert res.redundant == (1,)
    assert res.critical == (2,)
    assert res.substitutes == {0: (1,), 2: ()}
    np.testing.assert_allclose(res.C_R, [[1.0, 0.0]], atol=1e-14)
    assert res.fully_controllable
    assert matroid_roles(psi_of([[1, 2], [1, 2], [0, 1]])).critical == (2,)


def test_t2_duplicate_pair_never_critical() -> None:
    A = [[3, 0, 0], [3, 0, 0], [0, 1, 0], [0, 0, 2]]
    res = roles(psi_of(A))
    assert res.essential == (0, 3, 2)
    assert res.redundant == (1,)
    assert res.critical == (2, 3)
    assert matroid_roles(psi_of(A)).critical == (2, 3)


def test_t3_all_critical() -> None:
    res = roles(psi_of([[2, 1], [1, 3]]))
    assert sorted(res.essential) == [0, 1]
    assert res.critical == (0, 1)
    assert res.redundant == ()


def test_t4_general_position() -> None:
    res = roles(psi_of([[1, 0.2], [0.3, 1], [1, 1]]))
    assert res.rank == 2
    assert res.critical == ()


def test_t5_dependent_states_and_ineffective() -> None:
    A = [[1, 1, 0.5], [0, 0, 0], [2, 2, 3], [4, 4, 2]]
    res = roles(psi_of(A))
    assert res.rank == 2
    assert not res.fully_controllable
    assert res.ineffective == (1,)
    assert res.critical == (2,)
    assert 1 in res.redundant
    assert len(res.pivot_states) == 2


def test_t5b_roundoff_rows_are_zero() -> None:
    A = [[1, 0], [1e-17, 1e-17], [0, 1]]
    res = roles(psi_of(A))
    assert res.ineffective == (1,)
    assert res.critical == (0, 2)
    # the round-off row must not appear as a substitute (RID.md §9 pitfall 2)
    assert all(1 not in s for s in res.substitutes.values())
    np.testing.assert_array_equal(res.C_R_normalised, np.zeros((1, 2)))


def test_t6_antiparallel_pair() -> None:
    A = [[1, -1], [-2, 2], [0, 1]]
    res = roles(psi_of(A))
    assert res.critical == (2,)
    pair_e = [e for e in res.essential if e in (0, 1)]
    assert len(pair_e) == 1
    other = 1 - pair_e[0]
    assert res.substitutes[pair_e[0]] == (other,)


def test_t8_minimal_cut_sets() -> None:
    A = [[1, 0], [2, 0], [0, 1]]
    assert minimal_cut_sets(psi_of(A), kmax=2) == [(2,), (0, 1)]
    assert matroid_cut_sets(psi_of(A), kmax=2) == [(2,), (0, 1)]


def test_t10_partial_pivoting_is_scipy_lu_basis() -> None:
    rng = np.random.default_rng(10)
    for _ in range(20):
        n, m = rng.integers(3, 9), rng.integers(1, 4)
        A = rng.standard_normal((n, m))
        res = roles(A.T, pivoting="partial")
        P, _, _ = scipy.linalg.lu(A)
        order = np.argmax(P, axis=0)  # row of A at position k of Pᵀ A
        assert res.essential == tuple(int(i) for i in order[:m])


def test_t10_kappa() -> None:
    A = np.array([[1.0, 0.0], [2.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    kappa = criticality_index(A.T)
    assert kappa[2] == pytest.approx(0.0, abs=1e-12)
    assert kappa[0] > 0.1 and kappa[1] > 0.1
    assert kappa[3] == 1.0
    # nearly critical: a tiny substitute gives a tiny κ
    B = np.array([[1.0, 0.0], [0.0, 1.0], [1e-5, 1.0]])
    assert criticality_index(B.T)[0] < 1e-4


def test_practical_mode_drops_small_couplings() -> None:
    A = [[1, 0], [0, 1], [5e-4, 1]]
    assert roles(psi_of(A)).critical == ()
    prac = roles(psi_of(A), mode="practical")
    assert prac.critical == (0,)
    assert prac.mode == "practical"
    assert prac.tolerances.ztol == 1e-3


def test_bad_input() -> None:
    with pytest.raises(ValueError):
        roles(np.array([1.0, 2.0]))  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        roles(np.array([[np.nan, 1.0]]))
    with pytest.raises(ValueError):
        roles(np.eye(2), mode="fuzzy")


def test_empty_and_zero() -> None:
    res = roles(np.zeros((2, 3)))
    assert res.rank == 0
    assert res.ineffective == (0, 1, 2)
    assert res.critical == ()
    assert res.essential == ()


def test_scaling_rows_same_critical() -> None:
    A = [[1, 2], [1, 2], [0, 1]]
    assert roles(psi_of(A), scaling="rows").critical == (2,)
