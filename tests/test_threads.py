"""One BLAS thread inside the engine's, the plant's and the data generators' work."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

from threadpoolctl import threadpool_info

from gridresponder.threads import BLAS_THREADS, limit_blas_threads, one_blas_thread


def _blas_threads() -> list[int]:
    return [int(i["num_threads"]) for i in threadpool_info() if i["user_api"] == "blas"]


def test_the_block_runs_on_one_blas_thread_and_restores_the_setting() -> None:
    before = _blas_threads()
    assert before, "numpy and scipy load a BLAS"
    with one_blas_thread():
        assert _blas_threads() == [BLAS_THREADS] * len(before)
    assert _blas_threads() == before


def test_a_pool_initialised_with_it_runs_its_jobs_on_one_blas_thread() -> None:
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, ctx, initializer=limit_blas_threads) as pool:
        got = pool.submit(_blas_threads).result()
    assert got and set(got) == {BLAS_THREADS}
