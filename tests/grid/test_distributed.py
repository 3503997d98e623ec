"""Ray executor: identical results to the local screen, and no process left behind."""

import subprocess
import time

import pytest

from gridresponder.cases import load_case
from gridresponder.grid.screening import screen

ray = pytest.importorskip("ray")


def _ray_processes() -> int:
    out = subprocess.run(
        ["pgrep", "-fc", "ray::|raylet|gcs_server"], capture_output=True, text=True
    )
    return int(out.stdout.strip() or 0)


def test_ray_screen_matches_local():
    from gridresponder.grid.distributed import screen_ray

    case = load_case("ieee24")
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        remote = screen_ray(case, order=2, n_batches=6)
    finally:
        ray.shutdown()
    local = screen(case, order=2)
    assert [r.to_dict() for r in remote] == [r.to_dict() for r in local]


def test_ray_started_by_the_screen_is_shut_down():
    from gridresponder.grid.distributed import screen_ray

    case = load_case("wscc9")
    assert not ray.is_initialized()
    remote = screen_ray(case, order=1)
    assert not ray.is_initialized()
    assert [r.id for r in remote] == [r.id for r in screen(case, order=1)]
    for _ in range(40):  # bounded wait for the workers to exit
        if _ray_processes() == 0:
            break
        time.sleep(0.25)
    assert _ray_processes() == 0


def test_missing_ray_is_a_one_line_error(monkeypatch):
    import sys

    from gridresponder.errors import InputError
    from gridresponder.grid.distributed import require_ray

    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(InputError, match=r"needs Ray: pip install 'gridresponder\[ray\]'"):
        require_ray()
