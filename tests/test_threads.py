"""One thread for BLAS and torch in the processes that run the engine, the plant and data work.

Each test runs in a fresh process: the setting is for the rest of the process.
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import pytest
from threadpoolctl import threadpool_info

from gridresponder.threads import THREADS, limit_threads

_SPAWN = multiprocessing.get_context("spawn")


def _blas_threads() -> list[int]:
    return [int(i["num_threads"]) for i in threadpool_info() if i["user_api"] == "blas"]


def _torch_threads() -> int:
    import torch

    return int(torch.get_num_threads())


def _limit_and_look(torch: bool) -> tuple[list[int], int, list[int], int]:
    """(BLAS, torch) threads before and after :func:`limit_threads`, in this process."""
    before = (_blas_threads(), _torch_threads())
    limit_threads(torch=torch)
    return before[0], before[1], _blas_threads(), _torch_threads()


@pytest.fixture(scope="module")
def cores() -> int:
    with ProcessPoolExecutor(1, _SPAWN) as pool:
        blas = pool.submit(_blas_threads).result()
    if set(blas) == {THREADS}:
        pytest.skip("a fresh process already runs BLAS on one thread here (one core?)")
    return max(blas)


@pytest.mark.parametrize("torch", [True, False])
def test_the_process_runs_blas_and_torch_on_one_thread_after_it(cores: int, torch: bool) -> None:
    with ProcessPoolExecutor(1, _SPAWN) as pool:
        blas0, torch0, blas1, torch1 = pool.submit(_limit_and_look, torch).result()
    assert blas0 and set(blas0) == {cores}  # numpy's and scipy's OpenBLAS, both reached
    assert blas1 == [THREADS] * len(blas0)
    assert torch1 == (THREADS if torch else torch0)


def test_a_pool_initialised_with_it_runs_its_jobs_on_one_thread(cores: int) -> None:
    with ProcessPoolExecutor(1, _SPAWN, initializer=limit_threads) as pool:
        got = pool.submit(_blas_threads).result(), pool.submit(_torch_threads).result()
    assert set(got[0]) == {THREADS} and got[1] == THREADS
