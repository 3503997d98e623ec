"""Sweeps: the TOML, restart without redoing, retry then report, local == Ray, no leftovers."""

import csv
import json
import subprocess
import sys
import time

import pytest
import typer
from typer.testing import CliRunner

from gridresponder.agents.executors import LocalExecutor, make_executor
from gridresponder.agents.sweep import JOB_COLUMNS, load_sweep, parse_sweep, run_sweep
from gridresponder.agents.train import algo_class
from gridresponder.cli import commands_sweep
from gridresponder.errors import InputError

TRAIN = {
    "n_envs": 2,
    "n_steps": 32,
    "batch_size": 32,
    "n_epochs": 1,
    "net_arch": [16, 16],
    "checkpoint_every_steps": 128,
}
SWEEP = {
    "pairs": [["wscc9", "dos-battery1"]],
    "algos": ["ppo"],
    "rid": [False, True],
    "seeds": [0],
    "total_steps": 128,
    "eval_days": 1,
}
TIMING = {"train_wall_s", "eval_wall_s"}


def tiny(**sweep: object) -> dict:
    return {"sweep": {**SWEEP, **sweep}, "train": dict(TRAIN)}


def comparable(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def params(job_dir):
    model = algo_class("ppo").load(job_dir / "run" / "model.zip", device="cpu")
    return {k: v.detach().numpy() for k, v in model.policy.state_dict().items()}


def attempts(out, job):
    return len((out / "jobs" / job.id / "attempts.log").read_text().splitlines())


def _ray_processes() -> int:
    out = subprocess.run(
        ["pgrep", "-fc", "ray::|raylet|gcs_server"], capture_output=True, text=True
    )
    return int(out.stdout.strip() or 0)


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "local"
    spec = parse_sweep(tiny())
    with LocalExecutor(workers=2) as ex:
        report = run_sweep(spec, out, ex)
    return spec, out, report


# -- the TOML ------------------------------------------------------------------------------------
GRID = {"cases": ["wscc9", "ieee24"], "scenarios": ["normal", "uc1"], "algos": ["ppo", "a2c"],
        "rid": [False, True], "seeds": [0, 1], "total_steps": 64}  # fmt: skip


def test_grid_and_stable_ids(tmp_path):
    spec = parse_sweep({"sweep": GRID})
    assert len(spec.jobs) == 2 * 2 * 2 * 2 * 2
    ids = [j.id for j in spec.jobs]
    assert len(set(ids)) == len(ids)
    assert ids == [j.id for j in parse_sweep({"sweep": dict(GRID)}).jobs]  # stable
    assert ids[0].startswith("wscc9_normal_ppo_full_s0_")
    other = parse_sweep({"sweep": {**GRID, "eval_days": 3}})
    assert not set(ids) & {j.id for j in other.jobs}  # every parameter is in the hash
    p = tmp_path / "s.toml"
    p.write_text('[sweep]\npairs = [["wscc9", "normal"]]\ntotal_steps = 64\n[train]\nn_envs = 2\n')
    (job,) = load_sweep(p).jobs
    assert (job.config().n_envs, job.config().total_steps, job.eval_days) == (2, 64, 5)


@pytest.mark.parametrize(
    ("doc", "match"),
    [
        ({"sweep": {**SWEEP, "bogus": 1}}, "unknown key"),
        ({**tiny(), "extra": {}}, "unknown table"),
        ({"sweep": SWEEP, "train": {"n_env": 2}}, "unknown key"),
        ({"sweep": SWEEP, "train": {"seed": 2}}, "may not set seed"),
        ({"sweep": SWEEP, "train": {"n_envs": "2"}}, "n_envs must be int"),
        ({"sweep": {**SWEEP, "cases": ["wscc9"]}}, "either pairs or cases"),
        ({"sweep": {**SWEEP, "seeds": []}}, "seeds must be a non-empty list"),
        ({"sweep": {**SWEEP, "rid": [1]}}, "rid must be a non-empty list of bool"),
        ({"sweep": {**SWEEP, "algos": ["dqn"]}}, "unknown algo"),
        ({"sweep": {**SWEEP, "seeds": [0, 0]}}, "duplicates"),
        ({"sweep": {**SWEEP, "eval_days": 500}}, "eval_days must be <="),
        ({"sweep": {k: v for k, v in SWEEP.items() if k != "total_steps"}}, "total_steps"),
        ({"train": TRAIN}, "needs a \\[sweep\\] table"),
    ],
)
def test_bad_sweep_is_an_input_error(doc, match):
    with pytest.raises(InputError, match=match):
        parse_sweep(doc)


def test_bad_files_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_sweep(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[sweep\ncases = ")
    with pytest.raises(InputError, match="malformed sweep file"):
        load_sweep(bad)


# -- running -------------------------------------------------------------------------------------
def test_local_sweep_writes_the_tables(local_sweep):
    spec, out, report = local_sweep
    assert (report.executed, report.skipped, report.failed) == (2, 0, 0)
    with (out / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["id"] for r in rows] == [j.id for j in spec.jobs]
    assert tuple(rows[0]) == JOB_COLUMNS
    assert all(r["failed"] == "" and int(r["steps"]) == 128 for r in rows)
    assert all(float(r["mean_reward"]) < 0 for r in rows)
    assert len(report.aggregates) == 2 and report.aggregates[0]["n_seeds"] == 1
    assert "mean ± std over seeds" in (out / "results.md").read_text()
    assert (out / "summary.png").stat().st_size > 1000
    assert (out / "aggregates.csv").exists()


def test_restart_skips_finished_jobs(local_sweep):
    spec, out, first = local_sweep
    stamps = {j.id: (out / "jobs" / j.id / "result.json").stat().st_mtime_ns for j in spec.jobs}
    with LocalExecutor(workers=1) as ex:
        again = run_sweep(spec, out, ex)
    assert (again.executed, again.skipped) == (0, 2)
    assert all(attempts(out, j) == 1 for j in spec.jobs)  # nothing ran a second time
    assert stamps == {
        j.id: (out / "jobs" / j.id / "result.json").stat().st_mtime_ns for j in spec.jobs
    }
    assert comparable(again.rows) == comparable(first.rows)


def test_failing_job_is_retried_once_then_reported(tmp_path):
    spec = parse_sweep(tiny(pairs=[["wscc9", "no-such-scenario"]], rid=[False]))
    (job,) = spec.jobs
    with LocalExecutor(workers=1) as ex:
        report = run_sweep(spec, tmp_path, ex)
        assert report.failed == 1 and attempts(tmp_path, job) == 2
        (row,) = report.rows
        assert "no-such-scenario" in row["failed"] and "\n" not in row["failed"]
        assert row["attempts"] == 2
        assert (tmp_path / "jobs" / job.id / "error.txt").exists()
        with (tmp_path / "results.csv").open() as f:
            assert next(csv.DictReader(f))["failed"] == row["failed"]
        assert run_sweep(spec, tmp_path, ex).executed == 1  # a failed job is not "finished"
    assert attempts(tmp_path, job) == 4


def test_ray_sweep_matches_local_and_leaves_nothing(local_sweep, tmp_path):
    ray = pytest.importorskip("ray")
    spec, local_out, local = local_sweep
    assert not ray.is_initialized()
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        with make_executor("ray") as ex:
            assert ex.workers == 2
            remote = run_sweep(spec, tmp_path / "ray", ex)
        assert ray.is_initialized()  # the executor leaves a Ray it did not start alone
    finally:
        ray.shutdown()
    assert comparable(remote.rows) == comparable(local.rows)  # same seeds → same metrics
    for job in spec.jobs:  # ... because the same weights were trained
        a, b = params(local_out / "jobs" / job.id), params(tmp_path / "ray" / "jobs" / job.id)
        assert a.keys() == b.keys() and all((a[k] == b[k]).all() for k in a)
    wait_no_ray()


def test_ray_started_by_the_sweep_reports_failures_and_is_shut_down(tmp_path):
    ray = pytest.importorskip("ray")
    bad = parse_sweep(tiny(pairs=[["wscc9", "no-such-scenario"]], rid=[False]))
    assert not ray.is_initialized()
    with make_executor("ray", workers=1) as ex:
        assert ray.is_initialized() and ex.workers == 1
        failed = run_sweep(bad, tmp_path, ex)
    assert not ray.is_initialized()
    (row,) = failed.rows
    assert row["failed"].startswith("InputError: ") and "no-such-scenario" in row["failed"]
    assert row["attempts"] == 2 and "\n" not in row["failed"]
    wait_no_ray()


def wait_no_ray():
    for _ in range(40):  # bounded wait for the workers to exit
        if _ray_processes() == 0:
            break
        time.sleep(0.25)
    assert _ray_processes() == 0


def test_missing_ray_is_a_one_line_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(InputError, match=r"needs Ray: pip install 'gridresponder\[ray\]'"):
        make_executor("ray")
    with pytest.raises(InputError, match="unknown executor"):
        make_executor("dask")
    with pytest.raises(InputError, match="--address needs --executor ray"):
        make_executor("local", address="127.0.0.1:6379")


def test_cli_reuses_results_and_prints_json(local_sweep, tmp_path):
    spec, out, _ = local_sweep
    cfg = tmp_path / "s.toml"
    train = "\n".join(f"{k} = {json.dumps(v)}" for k, v in TRAIN.items())
    cfg.write_text(
        '[sweep]\npairs = [["wscc9", "dos-battery1"]]\nalgos = ["ppo"]\nrid = [false, true]\n'
        f"seeds = [0]\ntotal_steps = 128\neval_days = 1\n[train]\n{train}\n"
    )
    app = typer.Typer()
    commands_sweep.register(app)
    app.command("noop")(lambda: None)  # keep 'sweep' a sub-command
    res = CliRunner().invoke(app, ["sweep", "--config", str(cfg), "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert (summary["executed"], summary["skipped"], summary["failed"]) == (0, 2, 0)
    assert [r["id"] for r in summary["rows"]] == [j.id for j in spec.jobs]
    cfg.write_text("[sweep]\nbogus = 1\n")
    res = CliRunner().invoke(app, ["sweep", "--config", str(cfg), "--out", str(out)])
    assert isinstance(res.exception, InputError) and "unknown key" in str(res.exception)
