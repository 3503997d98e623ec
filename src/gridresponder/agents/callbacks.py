"""Training logs and checkpoints: explicit records, no peeking at SB3's local variables.

* :class:`EpisodeRecorder` (a ``VecEnvWrapper``) sums every reward term of ``info`` per env
  and emits one :class:`EpisodeRecord` per finished day.
* :class:`EpisodeLogCallback` drains the recorder into ``episodes.csv`` (one row per
  episode, every reward term, violations, losses) and ``voltages.csv`` (per-bus mean
  voltage of each episode, for Fig. 9).
* :class:`CheckpointCallback` saves the model at rollout starts (after the previous update,
  so ``num_timesteps`` and the weights agree) every ``every_steps``.
* :class:`ProgressCallback`: a tqdm bar on stderr.
* :class:`AppendCsvWriter`: SB3 logger output (losses) that survives ``--resume``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import KVWriter
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn
from tqdm import tqdm

from gridresponder.env.vector import EpisodeSummary

TERMS = ("f_volt", "f_ctrl", "f_ctrl_cap", "f_ctrl_reg", "f_ctrl_dis", "f_ctrl_soc", "f_power",
         "f_diverge")  # fmt: skip


@dataclass(frozen=True)
class EpisodeRecord:
    """One finished training episode (one day), unscaled env reward and its terms.

    Attributes:
        timesteps: training steps (all envs) when it ended.
        env_index: which env copy.
        day: day of the year.
        length_h: hours played (24 unless the power flow diverged).
        reward: episode reward (sum of hourly env rewards).
        f_volt..f_diverge: sums of the hourly reward terms.
        violations: bus-hours outside the band.
        violation_hours: hours with a violation.
        max_dev_pu: largest abs(V - 1).
        losses_mwh: energy lost.
        loss_ratio: losses / total injected power over the day.
        switches: capacitor changes + tap steps.
        diverged: the episode ended on a diverged power flow.
    """

    timesteps: int
    env_index: int
    day: int
    length_h: int
    reward: float
    f_volt: float
    f_ctrl: float
    f_ctrl_cap: float
    f_ctrl_reg: float
    f_ctrl_dis: float
    f_ctrl_soc: float
    f_power: float
    f_diverge: float
    violations: float
    violation_hours: float
    max_dev_pu: float
    losses_mwh: float
    loss_ratio: float
    switches: float
    diverged: bool


EPISODE_COLUMNS = tuple(f.name for f in fields(EpisodeRecord))


class _Acc:
    """Running sums of one env's current episode."""

    def __init__(self) -> None:
        self.terms = dict.fromkeys(TERMS, 0.0)
        self.length = 0
        self.viol = self.viol_h = self.switches = self.losses = self.total = 0.0
        self.dev = 0.0
        self.vm_sum: npt.NDArray[np.float64] | None = None
        self.vm_n = 0


class EpisodeRecorder(VecEnvWrapper):
    """Per-episode sums of every ``info`` term (see the module docstring).

    Args:
        venv: the vectorized training env (infos as VoltVarEnv writes them).
    """

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self._acc = [_Acc() for _ in range(venv.num_envs)]
        self.records: list[EpisodeRecord] = []
        self.voltages: list[tuple[int, npt.NDArray[np.float64]]] = []
        self.timesteps = 0

    def reset(self) -> Any:  # noqa: D102
        self._acc = [_Acc() for _ in range(self.num_envs)]
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:  # noqa: D102
        obs, rewards, dones, infos = self.venv.step_wait()
        self.timesteps += self.num_envs
        for i, info in enumerate(infos):
            if "summary" in info:  # a batched env summed the episode itself
                self._record(info["summary"])
                continue
            if not info:  # a batched env's step inside an episode
                continue
            self._add(i, info)
            if dones[i]:
                self._finish(i, info)
        return obs, rewards, dones, infos

    def _record(self, s: EpisodeSummary, f_ctrl: float | None = None) -> None:
        """Log one finished episode (``f_ctrl``: its summed F_ctrl, else the four terms')."""
        t = s.terms
        if f_ctrl is None:
            f_ctrl = t["f_ctrl_cap"] + t["f_ctrl_reg"] + t["f_ctrl_dis"] + t["f_ctrl_soc"]
        self.records.append(
            EpisodeRecord(
                timesteps=self.timesteps,
                env_index=s.env_index,
                day=s.day,
                length_h=s.length_h,
                reward=s.reward,
                f_ctrl=f_ctrl,
                **{k: t[k] for k in TERMS if k != "f_ctrl"},
                violations=s.violations,
                violation_hours=s.violation_hours,
                max_dev_pu=s.max_dev_pu,
                losses_mwh=s.losses_mwh,
                loss_ratio=s.losses_mwh / s.total_mwh if s.total_mwh > 0 else math.nan,
                switches=s.switches,
                diverged=s.diverged,
            )
        )
        if s.mean_vm_pu is not None:
            self.voltages.append((self.timesteps, s.mean_vm_pu))

    def _add(self, i: int, info: dict[str, Any]) -> None:
        a = self._acc[i]
        for k in TERMS:
            a.terms[k] += float(info[k])
        a.length += 1
        a.viol += info["violations"]
        a.viol_h += info["violations"] > 0
        a.switches += info["switches"]
        dev = info["max_dev_pu"]
        a.dev = max(a.dev, dev) if math.isfinite(dev) else math.inf
        if info["converged"]:
            a.losses += info["losses_mw"]
            a.total += info["total_mw"]
        vm = info.get("vm_pu")
        if vm is not None:
            a.vm_sum = vm.astype(np.float64) if a.vm_sum is None else a.vm_sum + vm
            a.vm_n += 1

    def _finish(self, i: int, info: dict[str, Any]) -> None:
        """Close env ``i``'s episode summed from per-step infos (single-env copies)."""
        a = self._acc[i]
        t = a.terms
        reward = -(t["f_volt"] + t["f_ctrl"] + t["f_power"] + t["f_diverge"])
        summary = EpisodeSummary(
            i,
            int(info["day"]),
            str(info.get("scenario", "")),
            a.length,
            reward,
            {k: t[k] for k in TERMS if k != "f_ctrl"},
            int(a.viol),
            int(a.viol_h),
            a.dev,
            a.losses,
            a.total,
            int(a.switches),
            not info["converged"],
            None if a.vm_sum is None else a.vm_sum / a.vm_n,
        )
        self._record(summary, f_ctrl=t["f_ctrl"])
        self._acc[i] = _Acc()

    def drain(self) -> tuple[list[EpisodeRecord], list[tuple[int, npt.NDArray[np.float64]]]]:
        """The records since the last call (and forget them)."""
        out = (self.records, self.voltages)
        self.records, self.voltages = [], []
        return out


def truncate_csv(path: Path, max_timesteps: int, column: str = "timesteps") -> None:
    """Drop the rows of ``path`` whose ``column`` exceeds ``max_timesteps`` (before a resume)."""
    if not path.exists():
        return
    with path.open(newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows:
        return
    col = rows[0].index(column) if column in rows[0] else None
    keep = [rows[0]] + [
        r for r in rows[1:] if col is None or (r[col] and float(r[col]) <= max_timesteps)
    ]
    with path.open("w", newline="", encoding="utf-8") as f:
        csv.writer(f).writerows(keep)


class EpisodeLogCallback(BaseCallback):
    """Writes the recorder's episodes to ``episodes.csv`` and ``voltages.csv``.

    Args:
        recorder: the training env's recorder.
        out_dir: run folder.
        bus_numbers: the case's bus numbers (voltage columns).
    """

    def __init__(self, recorder: EpisodeRecorder, out_dir: Path, bus_numbers: Sequence[int]):
        super().__init__()
        self.recorder = recorder
        self.ep_path = out_dir / "episodes.csv"
        self.vm_path = out_dir / "voltages.csv"
        self.vm_cols = ["timesteps"] + [f"vm_bus{b}_pu" for b in bus_numbers]

    def _on_step(self) -> bool:
        records, volts = self.recorder.drain()
        if records:
            new = not self.ep_path.exists()
            with self.ep_path.open("a", newline="", encoding="utf-8") as f:
                w = csv.DictWriter(f, fieldnames=EPISODE_COLUMNS)
                if new:
                    w.writeheader()
                for r in records:
                    w.writerow(asdict(r))
            self.logger.record("episode/reward", float(np.mean([r.reward for r in records])))
            self.logger.record(
                "episode/violations", float(np.mean([r.violations for r in records]))
            )
        if volts:
            new = not self.vm_path.exists()
            with self.vm_path.open("a", newline="", encoding="utf-8") as f:
                w2 = csv.writer(f)
                if new:
                    w2.writerow(self.vm_cols)
                for t, vm in volts:
                    w2.writerow([t, *(f"{v:.5f}" for v in vm)])
        return True


class CheckpointCallback(BaseCallback):
    """Saves ``checkpoints/latest.zip`` + ``latest.json`` every ``every_steps`` (atomically).

    Args:
        ckpt_dir: where to save.
        every_steps: steps between checkpoints.
    """

    def __init__(self, ckpt_dir: Path, every_steps: int) -> None:
        super().__init__()
        self.ckpt_dir = ckpt_dir
        self.every_steps = every_steps
        self._last = -1
        self.wall_offset_s = 0.0
        """training wall time before this process (a resumed run)"""
        self.t0 = time.perf_counter()
        """when this process started training"""

    def _on_training_start(self) -> None:
        self._last = self.num_timesteps

    def _on_rollout_start(self) -> None:
        if self.num_timesteps - self._last >= self.every_steps:
            self.save()

    def save(self) -> None:
        """Save now (the weights and step count of the last completed update)."""
        self.ckpt_dir.mkdir(parents=True, exist_ok=True)
        tmp = self.ckpt_dir / "latest.tmp.zip"
        self.model.save(tmp)
        os.replace(tmp, self.ckpt_dir / "latest.zip")
        wall_s = self.wall_offset_s + time.perf_counter() - self.t0
        meta = {"num_timesteps": int(self.num_timesteps), "wall_time_s": round(wall_s, 3)}
        (self.ckpt_dir / "latest.json").write_text(json.dumps(meta), encoding="utf-8")
        self._last = self.num_timesteps

    def _on_step(self) -> bool:
        return True


class ProgressCallback(BaseCallback):
    """A tqdm progress bar on stderr, in env steps.

    Args:
        total_steps: the run's step budget.
        enabled: False for no bar.
    """

    def __init__(self, total_steps: int, enabled: bool = True) -> None:
        super().__init__()
        self.total_steps = total_steps
        self.enabled = enabled
        self._bar: tqdm[Any] | None = None

    def _on_training_start(self) -> None:
        self._bar = tqdm(
            total=self.total_steps, initial=self.num_timesteps, file=sys.stderr,
            unit="step", disable=not self.enabled, dynamic_ncols=True,
        )  # fmt: skip

    def _on_step(self) -> bool:
        if self._bar is not None:
            self._bar.update(self.num_timesteps - self._bar.n)
        return True

    def _on_training_end(self) -> None:
        if self._bar is not None:
            self._bar.close()


class AppendCsvWriter(KVWriter):
    """SB3 logger output to a CSV that keeps earlier rows (a resumed run appends).

    The header is the union of keys seen; a new key rewrites the file once.

    Args:
        path: the CSV file.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.rows: list[dict[str, str]] = []
        if path.exists():
            with path.open(newline="", encoding="utf-8") as f:
                self.rows = list(csv.DictReader(f))
        self.keys: list[str] = list(self.rows[0].keys()) if self.rows else []

    def write(
        self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0
    ) -> None:
        """Append one row (SB3's ``dump``)."""
        row = {k: str(v) for k, v in key_values.items() if not isinstance(v, np.ndarray | dict)}
        self.rows.append(row)
        new = [k for k in row if k not in self.keys]
        if new or not self.path.exists():
            self.keys += new
            with self.path.open("w", newline="", encoding="utf-8") as f:
                w = csv.DictWriter(f, fieldnames=self.keys)
                w.writeheader()
                w.writerows(self.rows)
            return
        with self.path.open("a", newline="", encoding="utf-8") as f:
            csv.DictWriter(f, fieldnames=self.keys).writerow(row)

    def close(self) -> None:  # noqa: D102
        pass
