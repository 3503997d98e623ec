"""RID.md §7 T7: random planted low-rank matrices, §5 acceptance criteria 1–6."""

from __future__ import annotations

import numpy as np
import pytest

from gridresponder.rid.matroid import RankOracle, matroid_roles
from gridresponder.rid.roles import roles


def planted(rng: np.random.Generator) -> np.ndarray:
    """A = C B with a sparse integer combination pattern C, dependent states, scaled rows."""
    m = int(rng.integers(1, 8))
    r = int(rng.integers(1, m + 1))
    B = rng.standard_normal((r, m))
    if m > 1 and rng.random() < 0.4:  # dependent states: copy / combine columns
        j, k = rng.choice(m, size=2, replace=False)
        B[:, j] = B[:, k] * rng.choice([-2.0, 1.0, 0.5])
    n_extra = int(rng.integers(0, 7))
    rows = [np.eye(r)[i] for i in range(r)]
    for _ in range(n_extra):
        kind = rng.random()
        c = np.zeros(r)
        if kind < 0.15:
            pass  # ineffective
        elif kind < 0.45:
            c[rng.integers(r)] = rng.choice([-3.0, -1.0, 1.0, 2.0])  # duplicate direction
        else:
            nnz = int(rng.integers(1, r + 1))
            idx = rng.choice(r, size=nnz, replace=False)
            c[idx] = rng.integers(-3, 4, size=nnz).astype(float)
        rows.append(c)
    C = np.array(rows)
    A = C @ B
    A = A[rng.permutation(A.shape[0])]
    A *= 10.0 ** rng.uniform(-1.5, 1.5, size=(A.shape[0], 1))
    return A


CASES = [planted(np.random.default_rng(seed)) for seed in range(300)]


@pytest.mark.parametrize("idx", range(0, 300, 30))
def test_block_of_planted(idx: int) -> None:
    for A in CASES[idx : idx + 30]:
        check_acceptance(A)


def check_acceptance(A: np.ndarray) -> None:
    psi = A.T
    comp = roles(psi)
    part = roles(psi, pivoting="partial")
    mat = matroid_roles(psi)
    # 1. identical critical sets
    assert comp.critical == part.critical == mat.critical, A
    assert comp.rank == part.rank == mat.rank
    assert comp.ineffective == mat.ineffective
    oracle = RankOracle(comp.A, 1e-9)
    for res in (comp, part):
        E = list(res.essential)
        # 2. E is a basis
        assert len(E) == res.rank == oracle.rank(E)
        # 3. critical ⊆ E
        assert set(res.critical) <= set(E)
        # 4. A_R = C_R A_E
        if res.redundant:
            np.testing.assert_allclose(
                res.C_R @ res.A[E], res.A[list(res.redundant)], atol=1e-9 * np.abs(A).max()
            )
        # 5. A[rp][:, cp] = L_F U_F
        lu = res.lu
        assert lu is not None
        np.testing.assert_allclose(
            lu.L_F @ lu.U_F, res.A[lu.rp][:, lu.cp], atol=1e-9 * np.abs(A).max()
        )
        # substitutes: E - i + j is a basis exactly when listed
        for i, subs in res.substitutes.items():
            for j in res.redundant:
                if j in res.ineffective:
                    assert j not in subs
                    continue
                swapped = [x for x in E if x != i] + [j]
                assert (oracle.rank(swapped) == res.rank) == (j in subs)
    # 6. invariance to positive diagonal scaling of rows and columns
    rng = np.random.default_rng(A.size)
    dr = 10.0 ** rng.uniform(-1, 1, size=A.shape[0])
    dc = 10.0 ** rng.uniform(-1, 1, size=A.shape[1])
    scaled = (dr[:, None] * A * dc[None, :]).T
    assert roles(scaled).critical == comp.critical
    assert roles(psi, scaling="rows").critical == comp.critical
