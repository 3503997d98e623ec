"""Every training hyperparameter in one typed, documented, frozen dataclass (STYLE.md §2).

A TOML file overrides the defaults key by key (flat keys, the field names below); unknown
keys, wrong types and out-of-range values raise :class:`~gridresponder.errors.InputError`.
Command-line options override the file. The resolved config is written next to every
trained model (``config.toml``) so a run can be repeated exactly.

The defaults were measured on a 2-core CPU machine (``docs/agents.md``): eight envs in one
process (``DummyVecEnv``), short rollouts and a small network, so that an update costs about
as much as collecting its rollout.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gridresponder.cases.calendar import N_DAYS, TEST_DAYS, TRAIN_DAYS
from gridresponder.errors import InputError

ALGOS = ("ppo", "a2c", "maskable-ppo")
VEC_ENVS = ("auto", "batched", "dummy", "subproc")
COMMS = ("auto", "ideal", "dos", "dnp3", "dnp3-fast", "plant")


@dataclass(frozen=True)
class TrainConfig:
    """One training run: environment, algorithm, budget and every hyperparameter."""

    case: str = "wscc9"
    """case name (``wscc9``, ``ieee24``, ...)"""
    scenario: str = "normal"
    """scenario name (``normal``, ``dos-battery1``, ``uc1``, ``uc2``, ...); ignored when
    ``scenario_mix > 0``"""
    scenario_mix: int = 0
    """train on this many generated scenarios (:func:`gridresponder.env.families.training_mixture`:
    the case's training families, never its held-out family), each reset drawing one; 0 =
    the one ``scenario``"""
    mix_seed: int = 0
    """seed of the generated training scenarios"""
    observe_topology: bool = False
    """the observation's ``closed`` block (breaker status of every branch)"""
    bc_teacher: str = ""
    """warm start: clone this yardstick (``greedy`` or ``rule``) on ``bc_days`` training days
    before PPO/A2C (:mod:`gridresponder.agents.imitation`); empty = from scratch"""
    init_from: str = ""
    """warm start from a trained model's weights instead: a model ``.zip``, a run folder, or
    ``pretrained`` (the case's shipped policy); its network must fit this config's
    observation and action spaces (e.g. the shipped policy fine-tuned on ``comms = "plant"``);
    empty = no warm start"""
    bc_days: int = 100
    """training days (episodes) the teacher demonstrates"""
    bc_epochs: int = 20
    """passes of behaviour cloning over the demonstrations (each fit, DAgger's included)"""
    bc_dagger_rounds: int = 0
    """rounds of DAgger after the cloning (:mod:`gridresponder.agents.imitation`): each runs
    the clone on ``bc_days`` more training days, the teacher acting in an hour with
    probability ``0.5 ** round``, labels every hour with the teacher's action and re-fits on
    all the hours so far; 0 = the clone alone"""
    load_perturbation: bool = False
    """draw a load perturbation per training day (peak and valley scaled 0.9..1.1, per-load
    variation 0..0.15: :class:`~gridresponder.cases.profiles.LoadPerturbation`)"""
    algo: str = "ppo"
    """``ppo`` (SB3), ``a2c`` (SB3) or ``maskable-ppo`` (sb3-contrib, uses ``action_masks``)"""
    rid: bool = False
    """train on the RID-reduced env (:class:`~gridresponder.agents.reduction.RidReduction`)"""
    tap_delta_steps: int = 2
    """OLTC actions as relative steps in ``-k..k`` (:class:`~gridresponder.agents.envs.TapDelta`);
    0 = the env's absolute tap positions"""
    toggle_caps: bool = False
    """capacitor actions as 0 = hold / 1 = switch (:class:`~gridresponder.agents.envs.TapDelta`)
    instead of absolute on/off (wscc9/dos-battery1, 108k PPO steps: smoothed training reward
    -0.021 toggling vs -0.032 absolute, but not yet measured to the end: off by default)"""
    comms: str = "auto"
    """env channel: ``auto`` (DoS channel when the scenario has a DoS), ``ideal``, ``dos``,
    ``dnp3``"""
    seed: int = 0
    """seed of torch, of the policy's sampling and of env ``i`` (``seed + i``)"""
    total_steps: int = 200_000
    """env steps (hours) of training, summed over envs; rounded up to a whole rollout"""
    n_envs: int = 32
    """parallel env copies (grids of the batched env: 32 amortize the learner's per-step
    policy call; was 8 with SB3's DummyVecEnv)"""
    vec_env: str = "auto"
    """``auto`` (``batched`` wherever it applies, else ``dummy``; the choice is logged and in
    ``model.json``), ``batched`` (one :class:`~gridresponder.env.vector.VoltVarVecEnv`: the
    fastest; ideal or DoS channel, no RID, no env wrapper), ``dummy`` (SB3's loop over single
    envs, one process: any channel, RID, env wrappers) or ``subproc``"""
    n_steps: int = 64
    """PPO: steps per env per rollout (rollout = ``n_steps * n_envs`` = 2048; was 512)"""
    batch_size: int = 512
    """PPO: minibatch size (was 256: 40 gradient steps per 2048 samples now against 80; with
    4 epochs or 1024-sample batches the final reward fell to -0.056 and -0.038 against -0.024
    over 3 seeds; the curves are in ``docs/agents.md``)"""
    n_epochs: int = 10
    """PPO: passes over each rollout"""
    learning_rate: float = 1e-3
    """PPO: Adam step size (linearly annealed to 0 when ``anneal_lr``)"""
    anneal_lr: bool = True
    """anneal the learning rate linearly to 0 over ``total_steps``"""
    clip_range: float = 0.2
    """PPO: clipping of the probability ratio"""
    target_kl: float = 0.0
    """PPO: stop an update early above this KL (0 = never)"""
    a2c_n_steps: int = 8
    """A2C: steps per env per update"""
    a2c_learning_rate: float = 7e-4
    """A2C: RMSprop step size (annealed like PPO's when ``anneal_lr``)"""
    gamma: float = 0.95
    """discount per hour (a day is 24 steps)"""
    gae_lambda: float = 0.95
    """GAE lambda (A2C too)"""
    ent_coef: float = 0.0
    """entropy bonus"""
    vf_coef: float = 0.5
    """value loss weight"""
    max_grad_norm: float = 10.0
    """gradient clipping norm (SB3's 0.5 let the value loss starve the policy update: 200k
    PPO steps on wscc9/dos-battery1 reached -0.039 with 0.5, -0.025 with 10)"""
    net_arch: tuple[int, ...] = (64, 64)
    """hidden layers of the policy and of the value network (separate networks)"""
    reward_scale: float = 100.0
    """training reward = env reward × this (env rewards are ~1e-3 per hour); logs and
    evaluation use the unscaled reward"""
    holdout_every: int = 0
    """0 (default): train on ``cases.calendar.TRAIN_DAYS``, evaluate on ``TEST_DAYS``. A legacy
    value ``k >= 2`` (the shipped policies' sidecars hold 5) records that the model trained on
    the days ``d % k != holdout_offset``; evaluation then uses the test days it never saw"""
    holdout_offset: int = 4
    """see ``holdout_every`` (legacy)"""
    checkpoint_every_steps: int = 20_000
    """steps between checkpoints (for ``--resume``)"""
    torch_threads: int = 1
    """``torch.set_num_threads`` (1: more threads were 10-50x slower on 2 cores)"""

    def __post_init__(self) -> None:
        checks = [
            (self.algo in ALGOS, f"unknown algo '{self.algo}' (choose from {', '.join(ALGOS)})"),
            (self.vec_env in VEC_ENVS, f"vec_env must be one of {', '.join(VEC_ENVS)}"),
            (self.comms in COMMS, f"comms must be one of {', '.join(COMMS)}"),
            (0 <= self.tap_delta_steps <= 16, "tap_delta_steps must be in 0..16"),
            (self.total_steps >= 1, "total_steps must be >= 1"),
            (self.n_envs >= 1, "n_envs must be >= 1"),
            (self.scenario_mix >= 0, "scenario_mix must be >= 0"),
            (self.mix_seed >= 0, "mix_seed must be >= 0"),
            (self.bc_teacher in ("", "greedy", "rule"), "bc_teacher: '', 'greedy' or 'rule'"),
            (not (self.rid and self.observe_topology), "rid drops the topology block: choose one"),
            (not (self.rid and self.bc_teacher), "bc_teacher does not support rid yet"),
            (not (self.init_from and self.bc_teacher), "init_from and bc_teacher: choose one"),
            (self.bc_days >= 1 and self.bc_epochs >= 1, "bc_days and bc_epochs must be >= 1"),
            (self.bc_dagger_rounds >= 0, "bc_dagger_rounds must be >= 0"),
            (
                self.bc_dagger_rounds == 0 or self.bc_teacher != "",
                "bc_dagger_rounds needs a bc_teacher",
            ),
            (self.n_steps >= 2 and self.a2c_n_steps >= 1, "n_steps >= 2 and a2c_n_steps >= 1"),
            (self.batch_size >= 2, "batch_size must be >= 2"),
            (self.n_epochs >= 1, "n_epochs must be >= 1"),
            (self.learning_rate > 0 and self.a2c_learning_rate > 0, "learning rates must be > 0"),
            (0.0 < self.gamma <= 1.0 and 0.0 <= self.gae_lambda <= 1.0, "gamma, gae_lambda range"),
            (self.clip_range > 0, "clip_range must be > 0"),
            (self.target_kl >= 0, "target_kl must be >= 0"),
            (self.ent_coef >= 0 and self.vf_coef >= 0, "ent_coef and vf_coef must be >= 0"),
            (self.max_grad_norm > 0, "max_grad_norm must be > 0"),
            (len(self.net_arch) >= 1 and min(self.net_arch) >= 1, "net_arch: positive sizes"),
            (self.reward_scale > 0, "reward_scale must be > 0"),
            (self.holdout_every == 0 or self.holdout_every >= 2, "holdout_every: 0 or >= 2"),
            (
                self.holdout_every == 0 or 0 <= self.holdout_offset < self.holdout_every,
                "need 0 <= holdout_offset < holdout_every",
            ),
            (self.checkpoint_every_steps >= 1, "checkpoint_every_steps must be >= 1"),
            (self.torch_threads >= 1, "torch_threads must be >= 1"),
        ]
        for ok, msg in checks:
            if not ok:
                raise InputError(f"config: {msg}")

    # -- derived (never part of the user's config) ----------------------------------------
    @property
    def train_days(self) -> tuple[int, ...]:
        """Days the envs sample while training (the calendar's training split by default)."""
        if self.holdout_every == 0:
            return TRAIN_DAYS
        return tuple(d for d in range(N_DAYS) if d % self.holdout_every != self.holdout_offset)

    @property
    def held_out_days(self) -> tuple[int, ...]:
        """Test-split days never trained on (evaluation draws from these)."""
        seen = set(self.train_days)
        return tuple(d for d in TEST_DAYS if d not in seen)

    @property
    def rollout_steps(self) -> int:
        """Env steps per update, summed over envs."""
        per_env = self.a2c_n_steps if self.algo == "a2c" else self.n_steps
        return per_env * self.n_envs

    def to_dict(self) -> dict[str, Any]:
        """The user-settable fields (TOML-ready: tuples as lists)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    def to_toml(self) -> str:
        """The config as a flat TOML document (reads back with :func:`load_config`)."""
        lines = []
        for k, v in self.to_dict().items():
            lines.append(f"{k} = {_toml_value(v)}")
        return "\n".join(lines) + "\n"


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


_FIELDS = {f.name: f for f in dataclasses.fields(TrainConfig)}
_DEFAULT = TrainConfig()


def _coerce(name: str, value: Any) -> Any:
    """``value`` as the type of field ``name`` (ints accepted for floats, lists for tuples)."""
    default = getattr(_DEFAULT, name)
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif isinstance(default, str):
        ok = isinstance(value, str)
    else:  # tuple[int, ...]
        ok = isinstance(value, list | tuple) and all(
            isinstance(x, int) and not isinstance(x, bool) for x in value
        )
        value = tuple(value) if ok else value
    if not ok:
        msg = f"config: {name} must be {type(default).__name__}, got {value!r}"
        raise InputError(msg)
    return value


def make_config(values: Mapping[str, Any], base: TrainConfig | None = None) -> TrainConfig:
    """``base`` (default: the defaults) with ``values`` overriding it.

    Raises:
        InputError: an unknown key, a wrong type or an invalid value.
    """
    unknown = sorted(set(values) - set(_FIELDS))
    if unknown:
        msg = f"config: unknown key(s) {', '.join(unknown)} (known: {', '.join(_FIELDS)})"
        raise InputError(msg)
    clean = {k: _coerce(k, v) for k, v in values.items()}
    return dataclasses.replace(base or _DEFAULT, **clean)


def load_config(path: str | Path | None, **overrides: Any) -> TrainConfig:
    """Defaults, then the TOML file at ``path`` (if any), then ``overrides`` (None = unset).

    Raises:
        InputError: a missing or malformed file, an unknown key, a wrong type or value.
    """
    cfg = _DEFAULT
    if path is not None:
        p = Path(path)
        try:
            data = tomllib.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise InputError(f"config file not found: {p}") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            msg = f"malformed config file {p}: {' '.join(str(exc).split())}"
            raise InputError(msg) from None
        cfg = make_config(data, cfg)
    return make_config({k: v for k, v in overrides.items() if v is not None}, cfg)
