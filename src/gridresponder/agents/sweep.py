"""Training sweeps: a grid of (case, scenario, algo, RID, seed) train + evaluate jobs.

A sweep TOML (``examples/sweep-tiny.toml``; unknown keys are an InputError)::

    [sweep]
    cases = ["wscc9"]            # crossed with scenarios, or pairs = [["wscc9", "uc1"], ...]
    scenarios = ["dos-battery1"]
    algos = ["ppo", "a2c"]       # default ["ppo"]
    rid = [false, true]          # default [false]
    seeds = [0, 1, 2]            # default [0]
    total_steps = 20000          # required: training steps per job
    eval_days = 5                # held-out days per evaluation (default 5); eval_seed = 0
    [train]                      # optional TrainConfig overrides (agents/config.py)
    n_envs = 4

Every job trains into ``OUT/jobs/<id>/run``, evaluates the agent on held-out days (the same
days and seeds for every job) and writes ``OUT/jobs/<id>/result.json`` atomically. A job id
is a slug of its dimensions plus a hash of all its parameters, so a restarted sweep reruns
only the jobs without a result. A failed job is retried once, then reported in the
``failed`` column. Outputs: ``results.csv`` (one row per job), ``aggregates.csv`` (mean and
std over seeds per configuration), ``results.md`` (both tables) and ``summary.png``.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
import logging
import math
import os
import re
import shutil
import time
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gridresponder.agents.config import TrainConfig, make_config
from gridresponder.agents.evaluate import METRICS
from gridresponder.agents.executors import Executor
from gridresponder.agents.sweep_report import (
    JOB_COLUMNS,
    JOB_DIMS,
    aggregate,
    write_outputs,
)
from gridresponder.cases.calendar import days_of
from gridresponder.errors import InputError

logger = logging.getLogger(__name__)

SWEEP_KEYS = (
    "cases", "scenarios", "pairs", "algos", "rid", "seeds", "total_steps", "eval_days",
    "eval_seed",
)  # fmt: skip


@dataclass(frozen=True)
class SweepJob:
    """One train + evaluate job of a sweep.

    Attributes:
        case: case name.
        scenario: scenario name.
        algo: ``ppo``, ``a2c`` or ``maskable-ppo``.
        rid: train on the RID-reduced env.
        seed: training seed.
        total_steps: training steps.
        eval_days: held-out days evaluated.
        eval_seed: evaluation day ``i`` is reset with ``eval_seed + i``.
        train: the ``[train]`` overrides, as sorted ``(key, value)`` pairs.
    """

    case: str
    scenario: str
    algo: str
    rid: bool
    seed: int
    total_steps: int
    eval_days: int
    eval_seed: int = 0
    train: tuple[tuple[str, Any], ...] = ()

    @property
    def id(self) -> str:
        """A stable, readable id: slug of the dimensions + hash of every parameter."""
        params = dataclasses.asdict(self)
        params["train"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.train}
        digest = hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:10]
        slug = f"{self.case}_{self.scenario}_{self.algo}_{'rid' if self.rid else 'full'}"
        return re.sub(r"[^A-Za-z0-9._-]+", "-", slug) + f"_s{self.seed}_{digest}"

    def config(self) -> TrainConfig:
        """The job's :class:`TrainConfig` (``[train]`` overrides, then the dimensions)."""
        dims = {k: getattr(self, k) for k in JOB_DIMS}
        return make_config({**dict(self.train), **dims})


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep TOML: the jobs, in a stable order."""

    jobs: tuple[SweepJob, ...]


@dataclass(frozen=True)
class JobTask:
    """What a worker gets: the job and the folder of all job folders."""

    job: SweepJob
    jobs_dir: str


@dataclass(frozen=True)
class SweepReport:
    """What a sweep did.

    Attributes:
        out_dir: the sweep folder.
        rows: one dict per job (keys :data:`JOB_COLUMNS`), in the spec's order.
        aggregates: one dict per configuration (mean and std over seeds).
        executed: jobs run now (retries not counted twice).
        skipped: jobs with a result from an earlier run.
        failed: jobs that failed twice.
        wall_s: the sweep's wall time.
    """

    out_dir: Path
    rows: tuple[dict[str, Any], ...]
    aggregates: tuple[dict[str, Any], ...]
    executed: int
    skipped: int
    failed: int
    wall_s: float


# -- the TOML --------------------------------------------------------------------------------
def _list(sweep: Mapping[str, Any], key: str, kind: type, default: list[Any] | None) -> list[Any]:
    if key not in sweep:
        if default is None:
            raise InputError(f"sweep: missing key '{key}'")
        return default
    v = sweep[key]
    ok = isinstance(v, list) and v and all(isinstance(x, kind) for x in v)
    if kind is int:
        ok = ok and not any(isinstance(x, bool) for x in v)
    if not ok:
        raise InputError(f"sweep: {key} must be a non-empty list of {kind.__name__}, got {v!r}")
    if len({json.dumps(x) for x in v}) != len(v):
        raise InputError(f"sweep: {key} has duplicates: {v!r}")
    return list(v)


def _int(sweep: Mapping[str, Any], key: str, default: int | None, low: int) -> int:
    v = sweep.get(key, default)
    if v is None:
        raise InputError(f"sweep: missing key '{key}'")
    if not isinstance(v, int) or isinstance(v, bool) or v < low:
        raise InputError(f"sweep: {key} must be an int >= {low}, got {v!r}")
    return v


def parse_sweep(data: Mapping[str, Any]) -> SweepSpec:
    """A :class:`SweepSpec` from a parsed TOML document.

    Raises:
        InputError: unknown tables or keys, wrong types, an empty grid, invalid configs.
    """
    extra = sorted(set(data) - {"sweep", "train"})
    if extra:
        raise InputError(f"sweep: unknown table(s) {', '.join(extra)} (known: sweep, train)")
    sweep, overrides = data.get("sweep"), data.get("train", {})
    if not isinstance(sweep, dict) or not isinstance(overrides, dict):
        raise InputError("sweep: needs a [sweep] table (and optionally a [train] table)")
    unknown = sorted(set(sweep) - set(SWEEP_KEYS))
    if unknown:
        known = ", ".join(SWEEP_KEYS)
        raise InputError(f"sweep: unknown key(s) {', '.join(unknown)} (known: {known})")
    clash = sorted(set(overrides) & set(JOB_DIMS))
    if clash:
        raise InputError(f"sweep: [train] may not set {', '.join(clash)} (set them in [sweep])")
    if "pairs" in sweep:
        if "cases" in sweep or "scenarios" in sweep:
            raise InputError("sweep: give either pairs or cases + scenarios, not both")
        raw = _list(sweep, "pairs", list, None)
        if not all(len(p) == 2 and all(isinstance(s, str) for s in p) for p in raw):
            raise InputError(f"sweep: pairs must be [case, scenario] lists, got {raw!r}")
        pairs = [(p[0], p[1]) for p in raw]
    else:
        cases, scenarios = _list(sweep, "cases", str, None), _list(sweep, "scenarios", str, None)
        pairs = [(c, s) for c in cases for s in scenarios]
    algos = _list(sweep, "algos", str, ["ppo"])
    rids, seeds = _list(sweep, "rid", bool, [False]), _list(sweep, "seeds", int, [0])
    steps = _int(sweep, "total_steps", None, 1)
    days, eval_seed = _int(sweep, "eval_days", 5, 1), _int(sweep, "eval_seed", 0, 0)
    base = make_config(overrides)  # unknown keys and bad values, once
    train = tuple(sorted((k, getattr(base, k)) for k in overrides))
    jobs = tuple(
        SweepJob(c, s, a, r, seed, steps, days, eval_seed, train)
        for c, s in pairs for a in algos for r in rids for seed in seeds
    )  # fmt: skip
    for job in jobs:
        job.config()  # each job's config checked (algo, values) before any training
    pool = days_of("validation")  # a sweep chooses: it is scored on validation days
    if days > len(pool):
        raise InputError(f"sweep: eval_days must be <= {len(pool)} (validation days)")
    return SweepSpec(jobs)


def load_sweep(path: str | Path) -> SweepSpec:
    """Parse the sweep TOML at ``path``.

    Raises:
        InputError: a missing or malformed file, or an invalid sweep (:func:`parse_sweep`).
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"sweep file not found: {p}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"malformed sweep file {p}: {' '.join(str(exc).split())}") from None
    return parse_sweep(data)


# -- one job (runs in a worker process) ------------------------------------------------------
def _write_json_atomic(path: Path, obj: Any) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj, indent=2, allow_nan=True), encoding="utf-8")
    os.replace(tmp, path)


def _last_train_reward(episodes_csv: Path, n: int = 8) -> float:
    if not episodes_csv.exists():
        return math.nan
    with episodes_csv.open(newline="", encoding="utf-8") as f:
        rewards = [float(r["reward"]) for r in csv.DictReader(f)]
    tail = rewards[-n:]
    return sum(tail) / len(tail) if tail else math.nan


def run_job(task: JobTask) -> dict[str, Any]:
    """Train and evaluate one job; write ``jobs/<id>/result.json`` atomically.

    Runs in a worker (process pool or Ray task): one torch thread, its own folder. An
    unfinished run folder left by an earlier attempt is removed first.

    Returns:
        The job's row (keys :data:`JOB_COLUMNS` except ``attempts`` and ``failed``).
    """
    import torch

    from gridresponder.agents.evaluate_agent import evaluate_agent
    from gridresponder.agents.train import train

    torch.set_num_threads(1)
    job = task.job
    folder = Path(task.jobs_dir) / job.id
    folder.mkdir(parents=True, exist_ok=True)
    with (folder / "attempts.log").open("a", encoding="utf-8") as f:
        f.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} pid {os.getpid()}\n")
    run_dir = folder / "run"
    if run_dir.exists():
        shutil.rmtree(run_dir)
    cfg = dataclasses.replace(job.config(), torch_threads=1)
    trained = train(cfg, run_dir, command=f"gridresponder sweep (job {job.id})")
    t0 = time.perf_counter()
    ev = evaluate_agent(trained.model_path, job.case, scenario=job.scenario,
                        days=job.eval_days, split="validation", seed=job.eval_seed,
                        yardsticks=())  # fmt: skip
    row: dict[str, Any] = {"id": job.id, **{k: getattr(job, k) for k in JOB_DIMS}}
    row.update(
        eval_days=job.eval_days,
        steps=trained.num_timesteps,
        train_wall_s=round(trained.wall_time_s, 3),
        eval_wall_s=round(time.perf_counter() - t0, 3),
        train_reward_last=_last_train_reward(run_dir / "episodes.csv"),
        **{k: float(ev["policies"]["agent"][k]) for k in METRICS},
    )
    _write_json_atomic(folder / "result.json", {"row": row, "days": ev["days"]})
    return row


def read_result(jobs_dir: Path, job: SweepJob) -> dict[str, Any] | None:
    """A finished job's row, or None (no result yet, or an unreadable one)."""
    try:
        data = json.loads((jobs_dir / job.id / "result.json").read_text(encoding="utf-8"))
        return dict(data["row"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


# -- the sweep -------------------------------------------------------------------------------
def _attempts(jobs_dir: Path, job: SweepJob) -> int:
    try:
        return len((jobs_dir / job.id / "attempts.log").read_text(encoding="utf-8").splitlines())
    except OSError:
        return 0


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    executor: Executor,
    *,
    on_job: Callable[[SweepJob, str], None] | None = None,
    job_fn: Callable[[JobTask], dict[str, Any]] = run_job,
) -> SweepReport:
    """Run the jobs without a result in ``executor``, retry failures once, write the tables.

    Args:
        spec: the sweep.
        out_dir: the sweep folder (created; an earlier sweep's results there are reused).
        executor: an entered executor (:mod:`~gridresponder.agents.executors`).
        on_job: called with ``(job, status)``, status one of ``skipped``, ``done``,
            ``retry`` and ``failed`` (progress bars).
        job_fn: the job function (picklable, top level; tests substitute one).

    Returns:
        The :class:`SweepReport` (also written as ``results.csv``, ``aggregates.csv``,
        ``results.md``, ``summary.png``).
    """
    t0 = time.perf_counter()
    out = Path(out_dir)
    jobs_dir = out / "jobs"
    jobs_dir.mkdir(parents=True, exist_ok=True)
    note = on_job or (lambda job, status: None)
    rows: dict[str, dict[str, Any]] = {}
    for job in spec.jobs:
        row = read_result(jobs_dir, job)
        if row is not None:
            rows[job.id] = {**row, "failed": ""}
            note(job, "skipped")
    todo = [j for j in spec.jobs if j.id not in rows]
    skipped = len(spec.jobs) - len(todo)
    logger.info("sweep: %d jobs, %d done before, %d to run on %s (%d workers)",
                len(spec.jobs), skipped, len(todo), executor.name, executor.workers)  # fmt: skip
    errors: dict[str, str] = {}
    for attempt in (1, 2):
        batch = [j for j in todo if j.id not in rows]
        if not batch:
            break
        for outcome in executor.map(job_fn, [JobTask(j, str(jobs_dir)) for j in batch]):
            job = batch[outcome.index]
            if outcome.error is None:
                rows[job.id] = {**outcome.value, "failed": ""}
                errors.pop(job.id, None)
                note(job, "done")
            else:
                errors[job.id] = outcome.error
                logger.warning("job %s failed (attempt %d): %s", job.id, attempt, outcome.error)
                note(job, "retry" if attempt == 1 else "failed")
    for job in spec.jobs:
        if job.id not in rows:
            (jobs_dir / job.id).mkdir(parents=True, exist_ok=True)
            (jobs_dir / job.id / "error.txt").write_text(errors[job.id] + "\n", encoding="utf-8")
            rows[job.id] = {"id": job.id, **{k: getattr(job, k) for k in JOB_DIMS},
                            "eval_days": job.eval_days, "failed": errors[job.id]}  # fmt: skip
        rows[job.id]["attempts"] = _attempts(jobs_dir, job)
    ordered = tuple({c: rows[j.id].get(c, "") for c in JOB_COLUMNS} for j in spec.jobs)
    aggs = aggregate(ordered)
    wall = time.perf_counter() - t0
    write_outputs(out, ordered, aggs)
    n_failed = sum(1 for r in ordered if r["failed"])
    return SweepReport(out, ordered, aggs, len(todo), skipped, n_failed, wall)


# -- the tables and the plot -----------------------------------------------------------------
