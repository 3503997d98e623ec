"""Train a Volt-Var agent (PPO, A2C or MaskablePPO) on the VoltVarEnv, CleanRL-style linear.

``train(cfg, out_dir)`` reads top to bottom: threads and seeds, the run folder (fresh or
resumed), the envs, the model, the callbacks, ``learn``, the final save. Everything it
writes lives in ``out_dir``:

==========================  ==============================================================
``config.toml``             the resolved :class:`~gridresponder.agents.config.TrainConfig`
``model.zip``               the final SB3 model
``model.json``              sidecar: algo, case, scenario, RID spec, command, config, timing,
                            warm start
``episodes.csv``            one row per training episode: every reward term, violations...
``voltages.csv``            per-bus mean voltage of every training episode (Fig. 9)
``progress.csv``            SB3 logger: ``train/*`` losses, ``time/*``, ``episode/*``
``checkpoints/latest.*``    the last checkpoint (``--resume`` restarts from it)
``warm_start.json``         with ``init_from``: the model it started from (also in the sidecar)
==========================  ==============================================================
"""

from __future__ import annotations

import contextlib
import json
import logging
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import torch
from stable_baselines3 import A2C
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecEnv

from gridresponder.agents.callbacks import (
    AppendCsvWriter,
    CheckpointCallback,
    EpisodeLogCallback,
    EpisodeRecorder,
    ProgressCallback,
    truncate_csv,
)
from gridresponder.agents.config import TrainConfig, load_config
from gridresponder.agents.envs import (
    EnvWrapper,
    ReducedSpace,
    make_vec_env,
    rid_spec_for,
    training_scenarios,
    vec_env_kind,
)
from gridresponder.cases import load_case
from gridresponder.errors import InputError
from gridresponder.policy.loaded import algo_class, case_policy_path

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainResult:
    """What a finished run produced.

    Attributes:
        out_dir: the run folder.
        model_path: ``out_dir/model.zip``.
        num_timesteps: env steps trained in total (including before a resume).
        wall_time_s: training wall time in total (including before a resume).
        steps_per_s: ``num_timesteps / wall_time_s``.
        resumed_from_steps: the checkpoint's step count (0 for a fresh run).
    """

    out_dir: Path
    model_path: Path
    num_timesteps: int
    wall_time_s: float
    steps_per_s: float
    resumed_from_steps: int


@dataclass(frozen=True)
class LinearSchedule:
    """``initial`` annealed linearly to 0 (``anneal``) or held (SB3 schedule, picklable).

    Attributes:
        initial: the starting value.
        anneal: decay with the remaining progress.
    """

    initial: float
    anneal: bool

    def __call__(self, progress_remaining: float) -> float:
        """The value at ``progress_remaining`` (1 at the start, 0 at the end).

        The last rollout ends past ``total_steps`` (a run is whole rollouts), where SB3's
        progress goes negative: the value stays at 0 there. (It used to go negative: a
        ``total_steps = 1`` run after behaviour cloning stepped PPO with a learning rate of
        -0.61 and undid the cloning.)
        """
        return self.initial * max(progress_remaining, 0.0) if self.anneal else self.initial


def init_weights_path(cfg: TrainConfig) -> Path:
    """The model file ``cfg.init_from`` names (``pretrained``: the case's shipped policy).

    Raises:
        InputError: no such model file (or no shipped policy for the case).
    """
    if cfg.init_from == "pretrained":
        shipped = case_policy_path(cfg.case)
        if shipped is None:
            raise InputError(f"init_from: no pretrained policy for case {cfg.case}")
        return shipped
    p = Path(cfg.init_from)
    if p.is_dir():
        p = p / "model.zip"
    if not p.is_file():
        raise InputError(f"init_from: model file not found: {p}")
    return p


def warm_start(model: BaseAlgorithm, path: Path) -> None:
    """Load ``path``'s network weights into ``model`` (same spaces, same architecture)."""
    try:
        model.set_parameters(str(path), exact_match=True, device="cpu")
    except (RuntimeError, ValueError, KeyError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise InputError(f"init_from {path}: its network does not fit this config ({first})") from e
    logger.info("warm start from %s", path)


def warm_start_record(path: Path) -> dict[str, Any]:
    """What a warm-started run came from, for its sidecar.

    The model, and its own sidecar's step count, channel, wall time and command (None where
    the model has no sidecar).
    """
    side = next((q for q in (path.with_suffix(".json"), path.parent / "model.json")
                 if q.is_file()), None)  # fmt: skip
    meta: dict[str, Any] = _read_json(side) if side is not None else {}
    return {
        "model": path.name if path.parent.name == "pretrained" else str(path),
        "num_timesteps": meta.get("num_timesteps"),
        "comms": meta.get("comms"),
        "wall_time_s": meta.get("wall_time_s"),
        "command": meta.get("command"),
    }


def make_model(cfg: TrainConfig, env: VecEnv) -> BaseAlgorithm:
    """A fresh model for ``cfg`` on ``env`` (every hyperparameter from ``cfg``)."""
    arch = list(cfg.net_arch)
    common: dict[str, Any] = {
        "gamma": cfg.gamma,
        "gae_lambda": cfg.gae_lambda,
        "ent_coef": cfg.ent_coef,
        "vf_coef": cfg.vf_coef,
        "max_grad_norm": cfg.max_grad_norm,
        "policy_kwargs": {"net_arch": {"pi": arch, "vf": arch}},
        "seed": cfg.seed,
        "device": "cpu",
        "verbose": 0,
    }
    if cfg.algo == "a2c":
        lr = LinearSchedule(cfg.a2c_learning_rate, cfg.anneal_lr)
        return A2C("MlpPolicy", env, n_steps=cfg.a2c_n_steps, learning_rate=lr, **common)
    cls: Any = algo_class(cfg.algo)
    return cls(  # type: ignore[no-any-return]
        "MlpPolicy",
        env,
        n_steps=cfg.n_steps,
        batch_size=cfg.batch_size,
        n_epochs=cfg.n_epochs,
        learning_rate=LinearSchedule(cfg.learning_rate, cfg.anneal_lr),
        clip_range=cfg.clip_range,
        target_kl=cfg.target_kl or None,
        **common,
    )


def _read_json(path: Path) -> dict[str, Any]:
    return dict(json.loads(path.read_text(encoding="utf-8")))


@contextlib.contextmanager
def unchecked_distributions() -> Iterator[None]:
    """``torch.distributions`` without argument checks for the duration (then as before).

    SB3 builds one ``Categorical`` per action entry at every forward pass; checking their
    logits was about a third of the learner's time (learner-only PPO on wscc9: 3,000-3,500
    against 4,400-5,100 steps/s). The logits come from the policy network, never from input.
    """
    dist = torch.distributions.Distribution
    before = bool(dist._validate_args)  # noqa: SLF001 (torch has no getter for the default)
    dist.set_default_validate_args(False)
    try:
        yield
    finally:
        dist.set_default_validate_args(before)


def train(
    cfg: TrainConfig,
    out_dir: str | Path,
    *,
    resume: bool = False,
    progress: bool = False,
    command: str = "",
    callbacks: Sequence[BaseCallback] = (),
    init_model: BaseAlgorithm | None = None,
    rid: ReducedSpace | None = None,
    env_wrapper: EnvWrapper | None = None,
    extra_meta: dict[str, Any] | None = None,
) -> TrainResult:
    """Train ``cfg.algo`` on ``cfg.case`` / ``cfg.scenario`` into ``out_dir``.

    Args:
        cfg: the run's config.
        out_dir: the run folder (module docstring).
        resume: continue from ``out_dir/checkpoints/latest.zip`` up to ``cfg.total_steps``
            (``cfg`` must equal the run's ``config.toml`` except ``total_steps``).
        progress: show a progress bar on stderr.
        command: the command line that started the run (stored in ``model.json``).
        callbacks: extra SB3 callbacks (tests use one to interrupt a run).
        init_model: start from this model's weights (fine-tuning) instead of fresh ones.
        rid: the RID spec to train on (default: :func:`rid_spec_for` when ``cfg.rid``).
        env_wrapper: wraps each env copy's agent view (e.g. the feedback penalty).
        extra_meta: extra keys for ``model.json``.

    Returns:
        The :class:`TrainResult`.

    Raises:
        InputError: a fresh run into a folder that already holds one, a resume without a
            checkpoint or with a different config, an unknown case or scenario.
    """
    # -- threads and seeds ----------------------------------------------------------------
    torch.set_num_threads(cfg.torch_threads)
    set_random_seed(cfg.seed)

    # -- run folder: fresh or resumed -----------------------------------------------------
    init_weights = init_weights_path(cfg) if cfg.init_from and not resume else None
    out = Path(out_dir)
    ckpt_dir = out / "checkpoints"
    start_steps, prior_wall_s = 0, 0.0
    imitation: dict[str, float] | None = None
    if resume:
        if not (ckpt_dir / "latest.json").exists():
            raise InputError(f"nothing to resume in {out} (no checkpoints/latest.json)")
        saved = load_config(out / "config.toml")
        if replace(saved, total_steps=cfg.total_steps) != cfg:
            raise InputError(f"config differs from {out / 'config.toml'} (only total_steps may)")
        meta = _read_json(ckpt_dir / "latest.json")
        start_steps, prior_wall_s = int(meta["num_timesteps"]), float(meta.get("wall_time_s", 0))
        for name in ("episodes.csv", "voltages.csv"):
            truncate_csv(out / name, start_steps)
        truncate_csv(out / "progress.csv", start_steps, column="time/total_timesteps")
    elif (out / "config.toml").exists():
        raise InputError(f"{out} already holds a run: use --resume or another --out")
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(cfg.to_toml(), encoding="utf-8")
    ws_file = out / "warm_start.json"  # what a warm start came from, kept across resumes
    if init_weights is not None:
        ws_file.write_text(json.dumps(warm_start_record(init_weights), indent=2), encoding="utf-8")

    # -- envs -------------------------------------------------------------------------------
    case = load_case(cfg.case)
    if rid is None and cfg.rid:
        rid = rid_spec_for(cfg.case, cfg.scenario, cfg.comms)
    recorder = EpisodeRecorder(make_vec_env(cfg, rid, env_wrapper))
    recorder.timesteps = start_steps

    # -- model ------------------------------------------------------------------------------
    if resume:
        model = algo_class(cfg.algo).load(ckpt_dir / "latest.zip", env=recorder, device="cpu")
    elif init_model is not None:
        model = init_model
        model.set_env(recorder)
    else:
        model = make_model(cfg, recorder)
        if init_weights is not None:
            warm_start(model, init_weights)
        elif cfg.bc_teacher:
            from gridresponder.agents.imitation import imitate

            t_bc = time.perf_counter()
            imitation = imitate(cfg, model)
            imitation["wall_time_s"] = round(time.perf_counter() - t_bc, 2)
            prior_wall_s += imitation["wall_time_s"]
    model.set_logger(Logger(str(out), [AppendCsvWriter(out / "progress.csv")]))

    # -- callbacks --------------------------------------------------------------------------
    checkpoint = CheckpointCallback(ckpt_dir, cfg.checkpoint_every_steps)
    cbs: list[BaseCallback] = [
        EpisodeLogCallback(recorder, out, [int(b) for b in case.bus_numbers]),
        checkpoint,
        ProgressCallback(cfg.total_steps, enabled=progress),
        *callbacks,
    ]

    # -- learn ------------------------------------------------------------------------------
    remaining = max(cfg.total_steps - start_steps, 0)
    t0 = time.perf_counter()
    checkpoint.wall_offset_s = prior_wall_s
    checkpoint.t0 = t0
    if remaining > 0:
        with unchecked_distributions():
            model.learn(
                total_timesteps=remaining,
                callback=CallbackList(cbs),
                reset_num_timesteps=not resume,
                log_interval=max(1, 2048 // cfg.rollout_steps),
            )
        model.logger.dump(model.num_timesteps)  # the last update's losses
    wall_s = prior_wall_s + time.perf_counter() - t0
    recorder.close()

    # -- final save -------------------------------------------------------------------------
    n = int(model.num_timesteps)
    mix = training_scenarios(cfg)
    mixture = None if isinstance(mix, str) else mix
    model_path = out / "model.zip"
    model.save(model_path)
    checkpoint.save()
    sidecar = {
        "algo": cfg.algo,
        "case": cfg.case,
        "scenario": "mixture" if cfg.scenario_mix else cfg.scenario,
        "comms": cfg.comms,
        "rid": rid.to_dict() if rid is not None else None,
        "vec_env_used": vec_env_kind(cfg, rid, env_wrapper),
        "num_timesteps": n,
        "wall_time_s": round(wall_s, 2),
        "steps_per_s": round(n / wall_s, 1) if wall_s > 0 else None,
        "command": command,
        "config": cfg.to_dict(),
        "training_scenarios": [s.name for s in mixture] if mixture else None,
        "imitation": imitation,
        "warm_start": _read_json(ws_file) if ws_file.is_file() else None,
        **(extra_meta or {}),
    }
    (out / "model.json").write_text(json.dumps(sidecar, indent=2), encoding="utf-8")
    logger.info("trained %s on %s/%s: %d steps in %.1f s", cfg.algo, cfg.case, cfg.scenario,
                n, wall_s)  # fmt: skip
    return TrainResult(out, model_path, n, wall_s, n / wall_s if wall_s > 0 else 0.0, start_steps)
