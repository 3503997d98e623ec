"""Training envs: the VoltVarEnv (optionally RID-reduced) as SB3 sees it.

By default (``vec_env = "batched"``) the training env is one
:class:`~gridresponder.env.vector.VoltVarVecEnv` seen through its SB3 face with the same
relative tap coding and reward scale (:func:`batched_vec_env`). Otherwise each env copy is
``VoltVarEnv → [RidReduction] → [TapDelta] → TrainingView → Monitor``:

* :class:`~gridresponder.agents.reduction.RidReduction` when the config asks for RID;
* :class:`TapDelta` (OLTC actions as relative steps) when ``tap_delta_steps > 0``; its
  arithmetic is :class:`~gridresponder.policy.transforms.TapDeltaCoding`'s, shared with the
  env-free policy loader;
* :class:`TrainingView` scales the reward for the learner (``reward_scale``) and adds the bus
  voltages (``info["vm_pu"]``) for the per-bus training logs (Fig. 9);
* SB3's ``Monitor`` (episode statistics for SB3's own ``rollout/`` logs).
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from gridresponder.agents.config import TrainConfig
from gridresponder.agents.reduction import RidReduction, monitored_buses_of
from gridresponder.cases import load_case
from gridresponder.cases.profiles import LoadPerturbation
from gridresponder.cases.scenarios import DeviceUnreachable, Scenario, get_scenario
from gridresponder.env.families import training_mixture
from gridresponder.env.vector import VoltVarVecEnv
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError
from gridresponder.policy.transforms import ReducedSpace, TapDeltaCoding

logger = logging.getLogger(__name__)

__all__ = [
    "EnvWrapper",
    "ReducedSpace",
    "TapDelta",
    "TrainingView",
    "agent_view",
    "batched_vec_env",
    "vec_env_kind",
    "env_factory",
    "make_vec_env",
    "rid_spec_for",
]

_Obs = npt.NDArray[np.float32]
_Act = npt.NDArray[Any]


@functools.lru_cache(maxsize=8)
def rid_spec_for(case: str, scenario: str, comms: str = "auto") -> ReducedSpace:
    """Case-level RID of ``case``/``scenario`` with the OLTCs as candidate controllers.

    The case specs leave taps out of RID by default (``[rid].include_taps``), which left
    every OLTC out of the reduced agent's actions: on ieee24/uc2 the RID-reduced PPO then
    converged to -1.04 vs -0.33 without RID. The agent's reduction therefore asks for
    ``include_taps=True``. Where the RID layer cannot rank the taps (on ieee24 its tap
    sensitivity raised an ``IndexError`` before rid commit 96c794f), the RID result without
    taps is kept and every OLTC is added to the acting devices (``taps = "all"``, logged);
    the monitored buses are RID's states either way (they do not depend on the controllers).
    """
    from gridresponder.rid.case_rid import rid_for_case

    full = VoltVarEnv(case, scenario, comms=comms)
    oltcs = tuple(o.name for o in full.case.oltcs)
    try:
        rid = rid_for_case(case, scenario, include_taps=True)
        acting, taps = tuple(rid.acting), "rid"
    except (IndexError, ValueError) as exc:
        logger.warning("RID with taps failed on %s/%s (%s): all OLTCs act", case, scenario, exc)
        rid = rid_for_case(case, scenario, include_taps=False)
        acting, taps = tuple(rid.acting) + tuple(o for o in oltcs if o not in rid.acting), "all"
    red = RidReduction(full, acting, monitored_buses_of(rid))
    return ReducedSpace(
        red.acting,
        red.monitored_buses,
        red.action_space_reduction_percent,
        red.state_space_reduction_percent,
        taps if oltcs else "rid",
    )


class TrainingView(gym.Wrapper[_Obs, _Act, _Obs, _Act]):
    """Scaled reward for the learner, bus voltages in ``info`` (see the module docstring).

    Args:
        env: a VoltVarEnv or its RID reduction.
        reward_scale: multiplier on the reward the learner sees.
    """

    def __init__(self, env: gym.Env[_Obs, _Act], reward_scale: float) -> None:
        super().__init__(env)
        self.reward_scale = reward_scale
        self._base: VoltVarEnv = env.unwrapped  # type: ignore[assignment]

    def step(self, action: _Act) -> tuple[_Obs, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step; the reward is scaled and ``info["vm_pu"]`` holds the solved bus voltages."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        vm = self._base.solved_vm_pu  # the env's solved voltages (None: diverged)
        info["vm_pu"] = None if vm is None else vm.astype(np.float32)
        return obs, float(reward) * self.reward_scale, terminated, truncated, info


EnvWrapper = Callable[[gym.Env[_Obs, _Act]], gym.Env[_Obs, _Act]]
"""Wraps the agent's view of one env copy (under ``TrainingView``); must be picklable."""


def env_factory(
    cfg: TrainConfig,
    rid: ReducedSpace | None,
    days: tuple[int, ...],
    wrap: EnvWrapper | None = None,
) -> Callable[[], gym.Env[_Obs, _Act]]:
    """A picklable thunk building one training env copy."""
    return functools.partial(_build_env, cfg, rid, days, wrap)


def _build_env(
    cfg: TrainConfig,
    rid: ReducedSpace | None,
    days: tuple[int, ...],
    wrap: EnvWrapper | None = None,
) -> gym.Env[_Obs, _Act]:
    scen = training_scenarios(cfg)
    perturb = LoadPerturbation() if cfg.load_perturbation else None
    base = VoltVarEnv(cfg.case, scen if isinstance(scen, str) else scen[0], days=days,
                      comms=training_comms(cfg), observe_topology=cfg.observe_topology,
                      load_perturbation=perturb)  # fmt: skip
    view = agent_view(base, rid, cfg.tap_delta_steps, cfg.toggle_caps)
    if not isinstance(scen, str):
        view = ScenarioMixture(view, scen)
    if wrap is not None:
        view = wrap(view)
    return Monitor(TrainingView(view, cfg.reward_scale))


_MIXTURE_STREAM = 0x5CE7


class ScenarioMixture(gym.Wrapper[_Obs, _Act, _Obs, _Act]):
    """Each reset draws one of ``scenarios`` (uniformly, from a generator of its own).

    Used where single env copies train on a mixture (e.g. fine-tuning with the feedback
    penalty). The draw comes from its own stream (seeded from the reset seed), so it is
    reproducible but not the batched env's order (day, then scenario, from one generator):
    the two paths train on the same distribution, not bit for bit the same episodes.
    """

    def __init__(self, env: gym.Env[_Obs, _Act], scenarios: tuple[Scenario, ...]) -> None:
        super().__init__(env)
        self.scenarios = scenarios
        self._rng = np.random.default_rng(np.random.SeedSequence([0, _MIXTURE_STREAM]))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[_Obs, dict[str, Any]]:
        """Reset on a drawn scenario (``options["scenario"]`` given wins).

        ``seed`` reseeds the draw too.
        """
        if seed is not None:  # a stream of its own, not the env's day draw
            self._rng = np.random.default_rng(np.random.SeedSequence([seed, _MIXTURE_STREAM]))
        opts = dict(options or {})
        if "scenario" not in opts:
            opts["scenario"] = self.scenarios[int(self._rng.integers(len(self.scenarios)))]
        return self.env.reset(seed=seed, options=opts)


def make_vec_env(
    cfg: TrainConfig, rid: ReducedSpace | None, wrap: EnvWrapper | None = None
) -> VecEnv:
    """``cfg.n_envs`` copies on the training days, env ``i`` seeded ``cfg.seed + i``.

    ``vec_env = "batched"`` is one :class:`~gridresponder.env.vector.VoltVarVecEnv`
    (:func:`batched_vec_env`); ``"dummy"`` and ``"subproc"`` are SB3's vector envs over
    single-env copies (needed for RID reduction, an env wrapper or the DNP3 and plant channels).

    Raises:
        InputError: ``"batched"`` with RID, a wrapper, or a channel it does not carry.
    """
    kind = vec_env_kind(cfg, rid, wrap)
    if kind == "batched":
        if rid is not None or wrap is not None or cfg.comms not in BATCHED_COMMS:
            why = ("RID" if rid is not None else "an env wrapper" if wrap is not None
                   else f"comms {cfg.comms!r}")  # fmt: skip
            msg = (
                f"config: vec_env 'batched' cannot train with {why} (it steps the ideal or "
                "DoS channel, without RID or env wrappers): use vec_env 'auto' or 'dummy'"
            )
            raise InputError(msg)
        return batched_vec_env(cfg)
    fns = [env_factory(cfg, rid, cfg.train_days, wrap) for _ in range(cfg.n_envs)]
    vec: VecEnv = DummyVecEnv(fns) if kind == "dummy" else SubprocVecEnv(fns)
    vec.seed(cfg.seed)
    return vec


#: Channels :class:`~gridresponder.env.vector.VoltVarVecEnv` carries.
BATCHED_COMMS = ("auto", "ideal", "dos")


def vec_env_kind(cfg: TrainConfig, rid: ReducedSpace | None, wrap: EnvWrapper | None = None) -> str:
    """The vector env ``cfg.vec_env`` asks for: ``"auto"`` is ``"batched"`` where it applies.

    ``batched`` applies without RID, without an env wrapper, and on the ideal or DoS channel;
    otherwise ``"auto"`` is ``"dummy"``.
    """
    if cfg.vec_env != "auto":
        return cfg.vec_env
    fits = rid is None and wrap is None and cfg.comms in BATCHED_COMMS
    kind = "batched" if fits else "dummy"
    logger.info("vec_env auto: %s", kind)
    return kind


def batched_vec_env(cfg: TrainConfig) -> VecEnv:
    """The training env as one batched env: the agent's view of ``cfg.n_envs`` grids.

    Same MDP as :func:`make_vec_env`'s copies (env ``i`` seeded ``cfg.seed + i``, the same
    relative tap coding, reward × ``reward_scale``); the episode statistics come from the
    env's own :class:`~gridresponder.env.vector.EpisodeSummary` instead of per-step infos.
    """
    perturb = LoadPerturbation() if cfg.load_perturbation else None
    venv = VoltVarVecEnv(cfg.case, training_scenarios(cfg), cfg.n_envs, days=cfg.train_days,
                         comms=training_comms(cfg), seed=cfg.seed,
                         observe_topology=cfg.observe_topology,
                         load_perturbation=perturb)  # fmt: skip
    coding = None
    if cfg.tap_delta_steps > 0 or cfg.toggle_caps:
        coding = TapDeltaCoding.of(venv.layout, list(range(venv.layout.size)),
                                   cfg.tap_delta_steps, cfg.toggle_caps)  # fmt: skip
    if coding is None:
        return venv.as_sb3(reward_scale=cfg.reward_scale)
    c = coding
    return venv.as_sb3(
        reward_scale=cfg.reward_scale,
        action_map=lambda a, v: c.absolute_batch(a, v.hold_actions()),
        action_space=gym.spaces.MultiDiscrete(c.nvec),
        mask_map=lambda masks: [c.mask(m) for m in masks],
    )


def training_comms(cfg: TrainConfig) -> str:
    """The channel the config trains on: ``auto`` resolved over *every* training scenario.

    ``dos`` when any of them has a DoS (the DoS channel carries the others too), else
    ``ideal``; any other value as given.
    """
    if cfg.comms != "auto":
        return cfg.comms
    scen = training_scenarios(cfg)
    names = [scen] if isinstance(scen, str) else list(scen)
    case = load_case(cfg.case)
    scens = [get_scenario(case.name, s) if isinstance(s, str) else s for s in names]
    return (
        "dos" if any(isinstance(e, DeviceUnreachable) for s in scens for e in s.events) else "ideal"
    )


def training_scenarios(cfg: TrainConfig) -> str | tuple[Scenario, ...]:
    """The scenario the config trains on, or its generated mixture (``scenario_mix > 0``)."""
    if cfg.scenario_mix == 0:
        return cfg.scenario
    return training_mixture(load_case(cfg.case), cfg.scenario_mix, cfg.mix_seed)


class TapDelta(gym.ActionWrapper[_Obs, _Act, _Act]):
    """Relative actions: OLTC steps, optionally capacitor hold/switch.

    OLTC entries are steps ``k - max_steps`` (``k`` in ``0..2 max_steps``); with
    ``toggle_caps`` capacitor entries are 0 = hold / 1 = switch.

    The env's setpoints are absolute (33 tap choices; "hold" is one exact choice that
    depends on the state); relative, "hold" is always the same choice, which a freshly
    initialized policy finds quickly. Battery entries are unchanged. Works on a VoltVarEnv
    or its RID reduction (``MultiDiscrete`` only).

    Args:
        env: a VoltVarEnv or a :class:`RidReduction` of one.
        max_steps: largest tap move per hour.
        toggle_caps: capacitor entries as hold/switch.
    """

    def __init__(self, env: gym.Env[_Obs, _Act], max_steps: int, toggle_caps: bool = False) -> None:
        super().__init__(env)
        base: VoltVarEnv = env.unwrapped  # type: ignore[assignment]
        assert isinstance(env.action_space, gym.spaces.MultiDiscrete)
        self._base = base
        self.max_steps = max_steps
        devs = env.acting_index if isinstance(env, RidReduction) else np.arange(base.layout.size)
        self._devs = devs.tolist()
        self.coding = TapDeltaCoding.of(base.layout, self._devs, max_steps, toggle_caps)
        self.action_space = gym.spaces.MultiDiscrete(self.coding.nvec)

    def action(self, action: _Act) -> _Act:
        """The inner env's (absolute) action."""
        c = self.coding
        if not (c.tap_entries or c.cap_entries):
            return np.asarray(action, dtype=np.int64).copy()
        return c.absolute(action, self._base.hold_action()[self._devs])

    def action_masks(self) -> npt.NDArray[np.bool_]:
        """The inner mask with tap blocks as deltas (only "hold" when the tap is DoS'd)."""
        inner: npt.NDArray[np.bool_] = self.env.get_wrapper_attr("action_masks")()
        return self.coding.mask(inner)


def agent_view(
    env: VoltVarEnv, rid: ReducedSpace | None, tap_delta_steps: int, toggle_caps: bool = False
) -> gym.Env[_Obs, _Act]:
    """The env as the agent sees it: ``[RidReduction] → [TapDelta]`` over ``env``."""
    view: gym.Env[_Obs, _Act] = env
    if rid is not None:
        view = RidReduction(env, rid.acting, rid.monitored_buses)
    if tap_delta_steps > 0 or toggle_caps:
        return TapDelta(view, tap_delta_steps, toggle_caps)
    return view
