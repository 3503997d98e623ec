"""The benchmark runs both envs with identical semantics (speed targets are not tested here)."""

import pytest

from gridresponder.env.bench import bench_env
from gridresponder.errors import InputError


def test_bench_env_reports_speed_and_agreement_with_the_reference():
    out = bench_env("wscc9", n_steps=100, seed=0, n_reference_steps=6, repeats=1)
    assert set(out) >= {"steps_per_s", "reference_steps_per_s", "ratio"}
    assert out["ratio"] == pytest.approx(out["steps_per_s"] / out["reference_steps_per_s"])
    assert out["max_reward_diff"] < 1e-6 and out["max_obs_diff"] < 1e-5


def test_bench_env_rejects_bad_counts():
    with pytest.raises(InputError, match="n_steps"):
        bench_env("wscc9", n_steps=0)
