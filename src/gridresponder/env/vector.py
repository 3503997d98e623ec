"""N Volt-Var envs stepped as one: :class:`VoltVarVecEnv` (Gymnasium's vector API) and its SB3 face.

``VoltVarVecEnv(case, scenario, n_envs)`` is ``n_envs`` copies of
:class:`~gridresponder.env.voltvar.VoltVarEnv` with the ideal or the DoS channel, run by one
:class:`~gridresponder.env.batch.GridBatch` (the single env is a batch of one: same physics,
same reward, same observation arithmetic). Env ``i`` seeded ``seed + i`` follows exactly the
trajectory of ``VoltVarEnv(...).reset(seed=seed + i)`` stepped with the same actions, resets
included (tested).

What differs from N single envs is the cost and the bookkeeping:

* actions are one (N, n_dev) array; observations are written into one preallocated
  (N, obs_size) float32 buffer (a copy is returned);
* an env whose episode ends is reset in the same call (``autoreset_mode`` ``SAME_STEP``): the
  returned observation is its new episode's first one, and ``infos`` carry the episode's end
  as Gymnasium's ``SyncVectorEnv`` lays it out: ``final_obs`` (object array) and
  ``final_info`` (a dict of per-env arrays: the :class:`EpisodeSummary` under ``"summary"``,
  ``TimeLimit.truncated`` and the ``episode`` statistics), each with its ``_key`` mask;
* no per-step ``info`` dict (the single env's 30 keys cost more than the physics' array work);
  :attr:`VoltVarVecEnv.vm_pu` and :meth:`VoltVarVecEnv.hold_actions` give what agents need.

:meth:`VoltVarVecEnv.as_sb3` wraps it as an SB3 ``VecEnv`` (what ``PPO`` and ``A2C`` train on).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from gridresponder.cases import Case, load_case
from gridresponder.cases.calendar import HOURS
from gridresponder.cases.layout import N_BATTERY_LEVELS, ActionLayout, ObservationLayout
from gridresponder.cases.observation import observation_batch
from gridresponder.cases.profiles import LoadPerturbation, day_profile
from gridresponder.cases.scenarios import (
    DeviceUnreachable,
    ResolvedScenario,
    Scenario,
    get_scenario,
    resolve,
)
from gridresponder.env import reward as rw
from gridresponder.env.batch import TERM_COLUMNS, DosTelemetry, GridBatch
from gridresponder.env.day import check_days
from gridresponder.env.spaces import check_battery_mode
from gridresponder.env.topology import BranchStatus, observed_hour
from gridresponder.errors import InputError
from gridresponder.grid.operating import InjectionBase

_DT_S = 3600.0
_Obs = npt.NDArray[np.float32]
_MID = (N_BATTERY_LEVELS - 1) // 2


@dataclass(frozen=True, slots=True)
class EpisodeSummary:
    """One finished episode of one env, summed over its hours (as the training logs want them).

    Attributes:
        env_index: which env.
        day: day of the year.
        scenario: scenario name.
        length_h: hours stepped.
        reward: summed env reward (unscaled).
        terms: summed reward terms, :data:`~gridresponder.env.batch.TERM_COLUMNS` → value.
        violations: bus-hours outside the band (tolerance included; a diverged hour: every bus).
        violation_hours: hours with at least one violation.
        max_dev_pu: largest ``abs(V - 1)`` (inf after a diverged hour).
        losses_mwh, total_mwh: summed losses and injected power over converged hours.
        switches: capacitor changes plus tap steps.
        diverged: the episode ended on a diverged power flow.
        mean_vm_pu: (n_bus,) mean voltage over the converged hours (None if none).
    """

    env_index: int
    day: int
    scenario: str
    length_h: int
    reward: float
    terms: dict[str, float]
    violations: int
    violation_hours: int
    max_dev_pu: float
    losses_mwh: float
    total_mwh: float
    switches: int
    diverged: bool
    mean_vm_pu: npt.NDArray[np.float64] | None


class _Episodes:
    """Running per-env sums of the current episodes (array work, one row per env)."""

    def __init__(self, n: int, n_bus: int) -> None:
        self.reward = np.zeros(n)
        self.terms = np.zeros((n, len(TERM_COLUMNS)))
        self.length = np.zeros(n, dtype=np.int64)
        self.viol = np.zeros(n, dtype=np.int64)
        self.viol_h = np.zeros(n, dtype=np.int64)
        self.dev = np.zeros(n)
        self.losses = np.zeros(n)
        self.total = np.zeros(n)
        self.switches = np.zeros(n)
        self.vm_sum = np.zeros((n, n_bus))
        self.vm_n = np.zeros(n, dtype=np.int64)
        self.t0 = time.perf_counter()

    def clear(self, rows: npt.NDArray[np.int64]) -> None:
        for a in (self.reward, self.terms, self.length, self.viol, self.viol_h, self.dev,
                  self.losses, self.total, self.switches, self.vm_sum, self.vm_n):  # fmt: skip
            a[rows] = 0


class VoltVarVecEnv(gym.vector.VectorEnv[_Obs, npt.NDArray[Any], npt.NDArray[Any]]):
    """``n_envs`` Volt-Var envs on one case, stepped together (see the module docstring).

    Each env is :class:`~gridresponder.env.voltvar.VoltVarEnv`'s MDP (its docstring is the
    spec: actions, observation, reward, episode end) with ``comms`` ``"ideal"`` or ``"dos"``.

    Args:
        case: case name or :class:`Case`.
        scenario: a scenario (a name, a file path or a :class:`Scenario`, e.g. one of
            :mod:`gridresponder.env.families`), or several: each reset draws one uniformly
            (after the day, from the env's generator).
        n_envs: number of envs.
        days: days to sample (default the training split), as ``VoltVarEnv``.
        comms: ``"auto"`` (``"dos"`` when a scenario has a DoS), ``"ideal"`` or ``"dos"``.
        observe_comms: include the cyber blocks (default: with the DoS channel).
        observe_topology: include the ``closed`` block (breaker status of every branch).
        load_perturbation: per-day load perturbation ranges (as ``VoltVarEnv``), or None.
        battery: ``"discrete"`` or ``"continuous"``.
        weights: the reward weights.
        seed: env ``i`` is seeded ``seed + i`` at the first :meth:`reset` (None: fresh entropy).

    Raises:
        InputError: an unknown case, scenario, channel or battery mode, ``n_envs < 1``, or
            a DoS scenario on the ideal channel.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}
    render_mode = None

    def __init__(
        self,
        case: str | Case,
        scenario: str | Scenario | Sequence[str | Scenario] = "normal",
        n_envs: int = 8,
        *,
        days: Sequence[int] | str | None = None,
        comms: str = "auto",
        observe_comms: bool | None = None,
        observe_topology: bool = False,
        load_perturbation: LoadPerturbation | None = None,
        battery: str = "discrete",
        weights: rw.RewardWeights | None = None,
        seed: int | None = None,
    ) -> None:
        if n_envs < 1:
            raise InputError(f"n_envs must be >= 1, got {n_envs}")
        self.case = load_case(case) if isinstance(case, str) else case
        given = (scenario,) if isinstance(scenario, str | Scenario) else tuple(scenario)
        if not given:
            raise InputError("scenario: name at least one")
        self.scenarios: tuple[ResolvedScenario, ...] = tuple(
            resolve(get_scenario(self.case.name, s) if isinstance(s, str) else s, self.case)
            for s in given
        )
        self.scenario_names = tuple(r.scenario.name for r in self.scenarios)
        has_dos = any(
            isinstance(e, DeviceUnreachable) for r in self.scenarios for e in r.scenario.events
        )
        if comms == "auto":
            comms = "dos" if has_dos else "ideal"
        if comms not in ("ideal", "dos"):
            msg = f"VoltVarVecEnv comms must be 'auto', 'ideal' or 'dos', got {comms!r}"
            raise InputError(msg)
        if comms == "ideal" and has_dos:
            raise InputError(
                "a scenario has a DoS, which the ideal channel cannot carry: use comms='dos'"
            )
        self.comms, self.days = comms, check_days(days)
        self.num_envs = n_envs
        self.layout = ActionLayout.of(self.case, check_battery_mode(battery))
        self.discrete_layout = ActionLayout.of(self.case, continuous=False)
        obs_comms = comms == "dos" if observe_comms is None else bool(observe_comms)
        self.obs_layout = ObservationLayout.of(self.case, obs_comms, observe_topology)
        self._branches = BranchStatus(self.case) if observe_topology else None
        self.load_perturbation = load_perturbation
        self.single_action_space = self.layout.space()
        self.single_observation_space = self.obs_layout.space()
        self.action_space = batch_space(self.single_action_space, n_envs)
        self.observation_space = batch_space(self.single_observation_space, n_envs)
        self.weights = weights or rw.RewardWeights()
        self.batch = GridBatch(self.case, n_envs, self.weights)
        self.telemetry = DosTelemetry(self.batch)
        self._injections = InjectionBase.of(self.case)
        self._rows = np.arange(n_envs)
        self._obs = np.zeros((n_envs, self.obs_layout.size), dtype=np.float32)
        cols = self.batch.cols
        self._tap_lo = cols.tap_min
        self._tap_span = cols.hi[cols.tap] - cols.tap_min
        band = self.case.spec.band
        self._lo_pu, self._hi_pu = band.lo_pu, band.hi_pu
        self._scenario_of = np.zeros(n_envs, dtype=np.int64)
        self._episodes = _Episodes(n_envs, self.case.n_bus)
        self._seed = seed
        self._rngs: list[np.random.Generator] | None = None
        self.closed = False

    # -- seeding and resets --------------------------------------------------------------
    def _seed_rngs(self, seed: int | Sequence[int] | None) -> None:
        """Env ``i``'s generator: ``seed + i`` (an int), ``seed[i]`` (one per env) or fresh."""
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int | np.integer):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(np.asarray(seed).ravel().tolist())
            if len(seeds) != self.num_envs:
                raise InputError(f"reset(seed=...) needs {self.num_envs} seeds, got {len(seeds)}")
        bad = [s for s in seeds if s is not None and (not isinstance(s, int) or s < 0)]
        if bad:
            raise InputError(f"seeds must be integers >= 0, got {bad[:3]}")
        self._rngs = [seeding.np_random(s)[0] for s in seeds]

    def _start(self, rows: npt.NDArray[np.int64]) -> None:
        """Draw and start a new day in each of ``rows`` (as ``VoltVarEnv.reset`` draws it)."""
        assert self._rngs is not None
        n_load = len(self.case.net.load)
        for i in rows.tolist():
            rng = self._rngs[i]
            day = self.days[int(rng.integers(len(self.days)))]
            k = int(rng.integers(len(self.scenarios))) if len(self.scenarios) > 1 else 0
            self._scenario_of[i] = k
            profile = day_profile(self.case.spec.profile, day, n_load, rng, self.load_perturbation)
            resolved = self.scenarios[k]
            self.batch.days.fill(i, day, self._injections.day(profile, resolved), resolved)
        self.batch.start(rows)
        self.telemetry.reset(rows)
        self._poll(rows, 0.0)
        self._episodes.clear(rows)

    def _attacked(self, rows: npt.NDArray[np.int64]) -> npt.NDArray[np.bool_]:
        """(m, n_dev) the rows' devices under DoS in the hour their next step controls."""
        b = self.batch
        if self.comms != "dos":
            return np.zeros((len(rows), b.cols.n_dev), dtype=bool)
        return b.days.unreachable[rows, np.minimum(b.hour[rows], HOURS - 1)]

    def _poll(self, rows: npt.NDArray[np.int64], dt_s: float) -> None:
        self.telemetry.poll(rows, self._attacked(rows), dt_s)

    def reset(
        self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[_Obs, dict[str, Any]]:
        """Start every env's day; ``seed`` (int: env ``i`` gets ``seed + i``) reseeds them.

        Options are not supported (use a single env to pick a day).
        """
        if options:
            raise InputError("VoltVarVecEnv.reset takes no options (days and scenarios are drawn)")
        if seed is not None or self._rngs is None:
            self._seed_rngs(self._seed if seed is None else seed)
        self._start(self._rows)
        self._write_obs()
        return self._obs.copy(), {}

    # -- stepping ------------------------------------------------------------------------
    def step(
        self, actions: npt.NDArray[Any]
    ) -> tuple[
        _Obs, npt.NDArray[np.float64], npt.NDArray[np.bool_], npt.NDArray[np.bool_], dict[str, Any]
    ]:
        """One hour in every env: ``(obs, rewards, terminations, truncations, infos)``.

        Raises:
            InputError: actions of the wrong shape or outside the action space, or a step
                before :meth:`reset`.
        """
        if self._rngs is None:
            raise InputError("call reset() before step()")
        b, rows = self.batch, self._rows
        command = self.layout.settings_batch(np.asarray(actions).reshape(self.num_envs, -1))
        attacked = self._attacked(rows)
        t = b.transition(None, command, ~attacked)
        b.commit(None, t)
        self.telemetry.poll(None, attacked, _DT_S)
        terminated = ~t.converged
        truncated = t.converged & (b.hour >= HOURS)
        self._account(t.reward, t.terms, t.vm_pu, t.converged, t.losses_mw, t.total_mw, t.switches)
        self._write_obs()
        infos: dict[str, Any] = {}
        done = np.flatnonzero(terminated | truncated)
        if len(done):
            infos = self._finish(done, truncated)
            self._start(done)
            self._write_obs(done)
        return self._obs.copy(), t.reward, terminated, truncated, infos

    def _account(self, reward: Any, terms: Any, vm: Any, ok: Any, losses: Any, total: Any,
                 switches: Any) -> None:  # fmt: skip
        e, n_bus = self._episodes, self.case.n_bus
        e.reward += reward
        e.terms += terms
        e.length += 1
        with np.errstate(invalid="ignore"):
            out = ((vm < self._lo_pu) | (vm > self._hi_pu)).sum(axis=1)
            dev = np.abs(vm - 1.0).max(axis=1)
        viol = np.where(ok, out, n_bus)
        e.viol += viol
        e.viol_h += viol > 0
        e.dev = np.where(ok, np.maximum(e.dev, dev), np.inf)
        e.losses += np.where(ok, losses, 0.0)
        e.total += np.where(ok, total, 0.0)
        e.switches += switches
        e.vm_sum += np.where(ok[:, None], vm, 0.0)
        e.vm_n += ok

    def _finish(
        self, done: npt.NDArray[np.int64], truncated: npt.NDArray[np.bool_]
    ) -> dict[str, Any]:
        """The episode ends of ``done`` as Gymnasium's ``SyncVectorEnv`` lays them out.

        ``final_obs``: an object array (None where not done) with its ``_final_obs`` mask;
        ``final_info``: a dict of per-env arrays (``summary``, ``TimeLimit.truncated``,
        ``episode`` with ``r``/``l``/``t``), each with its ``_key`` mask.
        """
        e = self._episodes
        infos: dict[str, Any] = {}
        wall = time.perf_counter() - e.t0
        for i in done.tolist():
            s = EpisodeSummary(
                i,
                int(self.batch.days.day[i]),
                self.scenario_names[int(self._scenario_of[i])],
                int(e.length[i]),
                float(e.reward[i]),
                dict(zip(TERM_COLUMNS, e.terms[i].tolist(), strict=True)),
                int(e.viol[i]),
                int(e.viol_h[i]),
                float(e.dev[i]),
                float(e.losses[i]),
                float(e.total[i]),
                int(e.switches[i]),
                not bool(truncated[i]),
                e.vm_sum[i] / e.vm_n[i] if e.vm_n[i] else None,
            )
            episode = {"r": s.reward, "l": s.length_h, "t": round(wall, 6)}
            end = {"summary": s, "TimeLimit.truncated": bool(truncated[i]), "episode": episode}
            infos = self._add_info(infos, {"final_obs": self._obs[i].copy(), "final_info": end}, i)
        return infos

    def _write_obs(self, rows: npt.NDArray[np.int64] | None = None) -> None:
        b, tel = self.batch, self.telemetry
        r = self._rows if rows is None else rows
        comms = (tel.reachable[r], tel.rtt_ms[r], tel.age_s[r]) if self.obs_layout.comms else None
        out = self._obs if rows is None else np.empty((len(r), self._obs.shape[1]), np.float32)
        cols = b.cols
        closed = None
        if self._branches is not None:
            out_sets = b.days.outages
            h = observed_hour(b.hour[r]).tolist()
            rows_h = zip(r.tolist(), h, strict=True)
            closed = self._branches.closed([out_sets[i][hh] for i, hh in rows_h])
        observation_batch(out, b.vm_pu[r], b.converged[r], tel.setting[r, cols.cap],
                          tel.setting[r, cols.tap], self._tap_lo, self._tap_span, tel.soc[r],
                          b.hour[r] / HOURS, comms, closed)  # fmt: skip
        if rows is not None:
            self._obs[r] = out

    # -- for agents ----------------------------------------------------------------------
    @property
    def vm_pu(self) -> npt.NDArray[np.float64]:
        """(N, n_bus) true voltages of each env's last solve, p.u. (NaN where it diverged)."""
        return self.batch.vm_pu

    def hold_actions(self) -> npt.NDArray[np.int64]:
        """(N, n_dev) the discrete actions that keep every device at its true setpoint."""
        b, cols = self.batch, self.batch.cols
        frac = b.setting[:, cols.bat] / cols.p_max_mw
        levels = np.clip(np.round((frac + 1.0) * _MID), 0, N_BATTERY_LEVELS - 1)
        return np.hstack([b.setting[:, cols.cap], b.setting[:, cols.tap] - cols.tap_min,
                          levels]).astype(np.int64)  # fmt: skip

    def action_masks(self) -> npt.NDArray[np.bool_]:
        """(N, sum(nvec)) masks as :meth:`VoltVarEnv.action_masks`: DoS'd devices only hold."""
        nvec = self.discrete_layout.nvec
        hold = self.hold_actions()
        starts = np.concatenate([[0], np.cumsum(nvec)[:-1]])
        masks = np.ones((self.num_envs, int(nvec.sum())), dtype=bool)
        down = self._attacked(self._rows)
        for i, k in zip(*np.nonzero(down), strict=True):
            masks[i, starts[k] : starts[k] + nvec[k]] = False
            masks[i, starts[k] + hold[i, k]] = True
        return masks

    def as_sb3(
        self,
        *,
        reward_scale: float = 1.0,
        action_map: Callable[[npt.NDArray[Any], VoltVarVecEnv], npt.NDArray[Any]] | None = None,
        action_space: gym.spaces.Space[Any] | None = None,
        mask_map: Callable[[npt.NDArray[np.bool_]], list[npt.NDArray[np.bool_]]] | None = None,
    ) -> Sb3VecEnv:
        """This env as an SB3 ``VecEnv`` (see :class:`Sb3VecEnv`)."""
        return Sb3VecEnv(self, reward_scale, action_map, action_space, mask_map)

    def close_extras(self, **kwargs: Any) -> None:  # noqa: D102
        self.closed = True


def make_vector_env(num_envs: int = 8, **kwargs: Any) -> VoltVarVecEnv:
    """Gymnasium's vector entry point (``gymnasium.make_vec(..., "vector_entry_point")``)."""
    kwargs.pop("render_mode", None)
    case = kwargs.pop("case", "wscc9")
    scenario = kwargs.pop("scenario", "normal")
    return VoltVarVecEnv(case, scenario, num_envs, **kwargs)


class Sb3VecEnv(VecEnv):
    """A :class:`VoltVarVecEnv` as Stable-Baselines3 sees a ``VecEnv``.

    SB3's conventions: ``reset()`` returns the observations only; ``step_wait`` returns
    ``(obs, rewards, dones, infos)`` with one info dict per env, empty except at an
    episode's end: ``terminal_observation``, ``TimeLimit.truncated``, ``episode`` (``r``
    scaled like the rewards, ``l``, ``t``) and the :class:`EpisodeSummary` under ``summary``.

    Args:
        venv: the vector env.
        reward_scale: training reward = env reward × this (``episode.r`` too).
        action_map: maps the learner's (N, k) actions to the env's (e.g. relative taps).
        action_space: the learner's single-env action space (default the env's).
        mask_map: maps :meth:`VoltVarVecEnv.action_masks` to the learner's action space
            (what ``env_method("action_masks")`` returns, for sb3-contrib's MaskablePPO).
    """

    def __init__(
        self,
        venv: VoltVarVecEnv,
        reward_scale: float = 1.0,
        action_map: Callable[[npt.NDArray[Any], VoltVarVecEnv], npt.NDArray[Any]] | None = None,
        action_space: gym.spaces.Space[Any] | None = None,
        mask_map: Callable[[npt.NDArray[np.bool_]], list[npt.NDArray[np.bool_]]] | None = None,
    ) -> None:
        self.venv = venv  # before VecEnv.__init__, which reads render_mode through get_attr
        super().__init__(venv.num_envs, venv.single_observation_space,
                         action_space or venv.single_action_space)  # fmt: skip
        self.reward_scale, self.action_map = reward_scale, action_map
        self.mask_map = mask_map
        self._actions: npt.NDArray[Any] | None = None
        self._seed: int | None = None

    def reset(self) -> _Obs:  # noqa: D102
        seed, self._seed = self._seed, None
        obs, _ = self.venv.reset(seed=seed)
        return obs

    def step_async(self, actions: npt.NDArray[Any]) -> None:  # noqa: D102
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:  # noqa: D102
        assert self._actions is not None
        a = self._actions if self.action_map is None else self.action_map(self._actions, self.venv)
        obs, reward, term, trunc, info = self.venv.step(a)
        dones = term | trunc
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if info:
            fi = info["final_info"]
            ep = fi["episode"]
            for i in np.flatnonzero(dones).tolist():
                episode = {"r": float(ep["r"][i]) * self.reward_scale, "l": int(ep["l"][i]),
                           "t": float(ep["t"][i])}  # fmt: skip
                infos[i] = {"terminal_observation": info["final_obs"][i], "episode": episode,
                            "TimeLimit.truncated": bool(fi["TimeLimit.truncated"][i]),
                            "summary": fi["summary"][i]}  # fmt: skip
        return obs, (reward * self.reward_scale).astype(np.float32), dones, infos

    def seed(self, seed: int | None = None) -> Sequence[None | int]:  # noqa: D102
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def close(self) -> None:  # noqa: D102
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:  # noqa: D102
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:  # noqa: D102
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:  # fmt: skip
        """Call a method of the vector env (``action_masks``: one mask per env)."""
        if method_name == "action_masks":
            raw = self.venv.action_masks()
            masks = list(raw) if self.mask_map is None else self.mask_map(raw)
            return [masks[i] for i in self._get_indices(indices)]
        out = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [out for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper[Any, Any, Any, Any]],
                       indices: VecEnvIndices = None) -> list[bool]:  # fmt: skip
        """No env is wrapped."""
        return [False for _ in self._get_indices(indices)]
