"""The Volt-Var cyber-physical environment (the paper's MDP, Sec. III-D and IV)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from gridresponder.band import VoltageBand
from gridresponder.cases import Case, load_case
from gridresponder.cases.calendar import HOURS
from gridresponder.cases.observation import observation_batch
from gridresponder.cases.profiles import LoadPerturbation, day_profile
from gridresponder.cases.scenarios import (
    DeviceUnreachable,
    ResolvedScenario,
    Scenario,
    get_scenario,
    resolve,
)
from gridresponder.cyber.channel import CommChannel, DosChannel, IdealChannel
from gridresponder.env import reward as rw
from gridresponder.env.batch import BatchStep, DosTelemetry, GridBatch
from gridresponder.env.candidates import CandidateBatch, CandidateOutcomes
from gridresponder.env.comms import PLANT_COMMS, CommsLink, make_channel
from gridresponder.env.day import DayArrays, check_days, day_arrays, setpoints_of
from gridresponder.env.plant_link import PlantLink, PlantView
from gridresponder.env.spaces import (
    ActionLayout,
    Decoded,
    ObservationLayout,
    check_battery_mode,
    hold_mask,
    observation_vector,
)
from gridresponder.env.topology import BranchStatus, observed_hour
from gridresponder.env.transition import (
    Transition,
    build_observation,
    read_telemetry,
    row_transition,
    step_info,
    truth_transition,
)
from gridresponder.errors import InputError
from gridresponder.grid import PowerFlow, Setpoints
from gridresponder.grid.operating import InjectionBase

_DT_S = 3600.0


class VoltVarEnv(gym.Env[npt.NDArray[np.float32], npt.NDArray[Any]]):
    """Volt-Var control of an augmented transmission case over one day, through a SCADA channel.

    ## Description
    Every hour the agent sets each capacitor (on/off), each OLTC tap and each battery's power.
    Commands travel through a communication channel: under denial of service a device does
    not get its command (it **holds** its last setpoint) and its telemetry goes stale; a
    malicious injection forces a device's setpoint. The grid is then solved (AC power flow,
    lightsim2grid) and the agent is rewarded by the paper's ``R = -F_volt - F_ctrl - F_power``.

    ## Action Space
    ``MultiDiscrete`` (default), one entry per device, absolute setpoints (so "hold" is the
    current setpoint, and :meth:`action_masks` can allow only it):

    | Entries | Device | Choices | Meaning |
    |---------|--------|---------|---------|
    | 0..n_cap-1 | capacitor | 2 | 0 off, 1 on |
    | next n_oltc | OLTC | 33 | tap position ``k - 16`` (ratio step 0.625 %) |
    | next n_bat | battery | 33 | ``(k/16 - 1) * p_max_mw``: 0 charge, 16 idle, 32 discharge |

    With ``battery="continuous"`` the action is ``Box(-1, 1, (n_dev,))``: capacitor on iff
    ``x > 0``; tap ``tap_min + round((x+1)/2 * 32)``; battery ``x * p_max_mw`` (-1 charge).
    Battery commands beyond the SoC limits are projected (``info["battery_projected"]``).

    ## Observation Space
    ``Box`` float32, layout in :mod:`gridresponder.env.spaces`: bus voltages (p.u., clipped to
    [0.8, 1.2]), capacitor status, normalized tap, SoC, hour (h/24) and, when comms are
    observed, per-device reachability, log-RTT and log-age. Device states are what the
    control centre last *received* (stale under DoS); a device never heard from reads its
    nominal initial state. A diverged power flow reads 0.8 p.u. at every bus.

    ## Rewards
    ``R = -F_volt - F_ctrl - F_power`` (:mod:`gridresponder.env.reward`, weights in
    :class:`~gridresponder.env.reward.RewardWeights`). A diverged power flow gives
    ``-F_ctrl - w_diverge * n_bus * hours_left`` and terminates. Every term is in ``info``.

    ## Starting State
    The day is drawn uniformly from ``days`` (or ``options["day"]``), per-load hourly
    variation from ``self.np_random``; capacitors off, taps 0, batteries idle at
    ``soc_init``. The first observation is hour 0 solved with these devices.

    ## The plant mode (``comms="plant"``)
    The env drives the one true system, :class:`gridresponder.plant.Plant`, hour by hour as
    :func:`gridresponder.sim.run.run_day` does, through its master wire
    (:mod:`gridresponder.env.plant_link`); its own power flow is not used for the episode.

    * ``reset``: draws the day (as above), then a plant seed from ``self.np_random`` (same
      env seed, same episode), or takes ``options["plant_seed"]`` (the episode is then the
      plant day ``gridresponder run --seed`` runs); the per-load variation is the plant's
      (``day_profile(..., default_rng(plant_seed), load_perturbation)``: a load perturbation
      shapes the plant's true day). Builds the plant for the day and the
      scenario, ``begin_hour(0)``, and the first observation is the wire's first poll.
    * ``step``: sends **every** device's setting of the action over the wire each hour
      (DIRECT_OPERATE; the plant changes only through an outstation that decoded it; a DoS
      is a flood that makes the command time out, so the device holds), then
      ``end_hour()``. The reward terms are computed from that hour's **true**
      :class:`~gridresponder.plant.HourTruth`: F_volt on its ``vm_pu``; F_ctrl from the true
      settings at the end of the previous hour (the initial state before hour 0) and at the
      end of this one (so an attacker's injection counts as switching, as in the other
      modes) and the delivered battery power; F_power from the true losses and load (plus
      charging power); the SoC term from the plant's SoC. Then ``begin_hour(h + 1)`` (the
      attacker's frames of that hour arrive) and the wire is polled (after hour 23: polled
      after ``end_hour``).
    * Observation: what the RTUs report (:class:`~gridresponder.env.plant_link.PlantView`):
      bus voltages from the bus RTUs of :class:`~gridresponder.cases.scada.ScadaSpec`
      (measurement noise σ 0.002 p.u., deadbands, measurement injections, stale under a
      timed-out READ; a bus no RTU measures or one never heard from reads 1.0 p.u.; an RTU
      reporting no valid voltage, a collapsed grid, reads 0.8 everywhere); device states as
      reported (never heard: nominal); the comms blocks from the poll's timeouts, RTTs and
      ages; with ``observe_topology`` the ``closed`` block from the branch RTUs' reported
      breaker statuses (:attr:`PlantView.open_branches`). Observed comms by default.
    * ``info``: the same keys; ``delivered`` / ``failed`` from the commands' outcomes,
      ``converged``, ``violations``, ``max_dev_pu``, losses, load, ``cap_on``, ``tap_pos``,
      ``battery_p_mw``, ``soc`` from the true hour; ``unreachable`` and ``injected`` are the
      scenario's (labels, not what the agent saw). A non-converged true hour terminates.
    * :meth:`action_masks`: the devices whose last READ timed out (what the control centre
      knows) may only hold, at the setting the control centre knows (capacitor and tap as
      last reported, battery the last setpoint an outstation acknowledged).
    * :meth:`device_state`, :meth:`hold_action`, :meth:`soc_now`, :meth:`last_vm`: the true
      plant state, mirrored from the hours' truths and the commands the plant's log records
      as applied. :meth:`simulate`, :meth:`grid_result` and :meth:`measure` keep using the
      env's own model (the plant's loads, no noise) at those true setpoints.

    ## One grid or N
    Outside the plant mode the hour's physics (commands held or delivered, injections,
    battery projection, the power flow, SoC and reward terms) is
    :class:`~gridresponder.env.batch.GridBatch`'s, on a batch of one grid;
    :class:`~gridresponder.env.vector.VoltVarVecEnv` runs the same code on N grids (and
    ``gymnasium.make_vec("gridresponder/VoltVar-v0", num_envs=N,
    vectorization_mode="vector_entry_point")`` builds it). Env ``i`` of a vector env seeded
    ``s`` follows this env's trajectory reset with seed ``s + i``, bit for bit. Loads,
    dispatch and battery power reach lightsim2grid as float32 (its array setters' type);
    losses come from the power balance of the solved grid.

    ## Episode End
    1. Termination: the power flow diverged (voltage collapse, islanding).
    2. Truncation: the day is over (24 steps).

    ## Info
    ``hour, day, scenario, converged, f_volt, f_ctrl, f_ctrl_cap, f_ctrl_reg, f_ctrl_dis,
    f_ctrl_soc, f_power, f_diverge, losses_mw, load_mw, total_mw, loss_ratio, violations``
    (bus count outside the band), ``max_dev_pu`` (max abs(V - 1)), ``switches`` (capacitor
    changes + tap steps), ``delivered``/``failed`` (device names), ``unreachable``,
    ``injected``, ``cap_on, tap_pos, battery_cmd_mw, battery_p_mw, battery_projected, soc``.

    ## Arguments
    * ``case``: case name (``wscc9``, ``ieee24``, ``ieee24-rid``) or a :class:`Case`.
    * ``scenario``: scenario name (``normal``, ``dos-battery1``, ``uc1``, ...), a scenario
      file's path or a :class:`~gridresponder.cases.scenarios.Scenario` (e.g. from
      :mod:`gridresponder.env.families`); ``options["scenario"]`` overrides it from then on.
    * ``days``: days of the year to sample (default ``TRAIN_DAYS``; ``TEST_DAYS`` held out).
    * ``comms``: ``"auto"`` (``"dos"`` when the scenario has a DoS, else ``"ideal"``),
      ``"ideal"``, ``"dos"``, ``"dnp3"`` (a simulated DNP3 channel that carries commands
      and device telemetry; the env applies the physics), ``"plant"`` (see above) or a
      ``CommChannel`` object (one per env).
    * ``observe_comms``: include the cyber blocks (default: unless the channel is ideal).
    * ``observe_topology``: include the ``closed`` block (every line's and transformer's
      breaker status, as the RTUs report it with the voltages; in the plant mode the
      breakers the branch RTUs report open, as the engine reads them).
    * ``load_perturbation``: a :class:`~gridresponder.cases.profiles.LoadPerturbation`
      (peak and valley scales and per-load variation drawn per day), or None.
    * ``battery``: ``"discrete"`` or ``"continuous"``.
    * ``weights``: :class:`RewardWeights`.
    * ``solver``: ``"lightsim2grid"`` or ``"pandapower"`` (reference, same semantics, ~500x slower).
    * ``render_mode``: ``None`` or ``"rgb_array"``.

    ## Version History
    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        case: str | Case = "wscc9",
        scenario: str | Scenario = "normal",
        *,
        days: Sequence[int] | None = None,
        comms: str | CommChannel = "auto",
        observe_comms: bool | None = None,
        observe_topology: bool = False,
        load_perturbation: LoadPerturbation | None = None,
        battery: str = "discrete",
        weights: rw.RewardWeights | None = None,
        solver: str = "lightsim2grid",
        render_mode: str | None = None,
    ) -> None:
        self.case = load_case(case) if isinstance(case, str) else case
        self._resolved: dict[str | Scenario, ResolvedScenario] = {}
        scen = self._scenario(scenario)
        self.scenario_name = scen.scenario.name
        self._scenario_given: str | Scenario = scenario
        self.days = check_days(days)
        if comms == "auto":
            dos = any(isinstance(e, DeviceUnreachable) for e in scen.scenario.events)
            comms = "dos" if dos else "ideal"
        self.link: CommsLink | PlantLink
        if isinstance(comms, str) and comms == PLANT_COMMS:
            self.link = PlantLink(self.case)
        else:
            self.link = CommsLink(make_channel(comms, self.case), self.case.devices.names)
        if observe_comms is None:
            observe_comms = isinstance(self.link, PlantLink) or not isinstance(
                self.link.channel, IdealChannel
            )
        if solver not in ("lightsim2grid", "pandapower"):
            msg = f"solver must be 'lightsim2grid' or 'pandapower', got {solver!r}"
            raise InputError(msg)
        if render_mode not in (None, "rgb_array"):
            msg = f"render_mode must be None or 'rgb_array', got {render_mode!r}"
            raise InputError(msg)
        self.solver, self.render_mode = solver, render_mode
        self.weights = weights or rw.RewardWeights()
        self.layout = ActionLayout.of(self.case, check_battery_mode(battery))
        c = self.case
        self.obs_layout = ObservationLayout.of(c, bool(observe_comms), observe_topology)
        self._branches = BranchStatus(c) if observe_topology else None
        self.load_perturbation = load_perturbation
        self._discrete_layout = ActionLayout.of(self.case, continuous=False)
        self.action_space = self.layout.space()
        self.observation_space: gym.spaces.Box = self.obs_layout.space()  # type: ignore[assignment]
        self._core = GridBatch(c, 1, self.weights, solver)
        self._injections = InjectionBase.of(c)
        self._row = np.zeros(1, dtype=np.int64)
        self._pmax = [b.p_max_mw for b in c.batteries]
        self._band = c.spec.band
        self._dev_index = {n: k for k, n in enumerate(c.devices.names)}
        self._nc, self._no = len(c.capacitors), len(c.oltcs)
        self._tap_norm = [
            (lo, hi - lo) for lo, hi in zip(self.layout.tap_min, self.layout.tap_max, strict=True)
        ]
        self._names = c.devices.names
        # the ideal and DoS channels are array work on the batch (DosChannel's semantics)
        self._tel: DosTelemetry | None = None
        self._dos = False
        ch = self.link.channel if isinstance(self.link, CommsLink) else None
        if type(ch) is IdealChannel:
            self._tel = DosTelemetry(self._core, ch.rtt_ms, ch.rtt_ms)
        elif type(ch) is DosChannel:
            self._tel, self._dos = DosTelemetry(self._core, ch.rtt_ms, ch.timeout_ms), True
        self._obs_buf = np.zeros((1, self.obs_layout.size), dtype=np.float32)
        self._tap_span = np.array([span for _, span in self._tap_norm], dtype=np.float64)
        self._all_delivered = np.ones(len(self._names), dtype=bool)
        self._pf_full: PowerFlow | None = None
        self._candidates: CandidateBatch | None = None
        self._day: DayArrays | None = None
        self._hour = 0
        self._done = False
        self._renderer: Any = None

    # -- episode -------------------------------------------------------------------------
    def _scenario(self, given: str | Scenario) -> ResolvedScenario:
        if given not in self._resolved:
            scen = get_scenario(self.case.name, given) if isinstance(given, str) else given
            self._resolved[given] = resolve(scen, self.case)
        return self._resolved[given]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        """Start a day: ``options`` may hold ``"day"``, ``"scenario"``, ``"plant_seed"``.

        ``day`` is 0..363. The scenario is a name, a file path or a :class:`Scenario`.
        ``plant_seed`` (plant mode only, an int >= 0) is the plant's seed (its load variation,
        noise and network), else drawn from the env's generator: with it, the episode is the
        plant day of ``Plant(case, scenario, day=day, seed=plant_seed)``, the day
        ``gridresponder run --seed`` runs, so a policy can be scored on exactly the engine's
        day.

        Raises:
            InputError: a bad day or scenario; ``plant_seed`` outside plant mode or negative.
        """
        super().reset(seed=seed)
        opts = options or {}
        given = opts.get("scenario", self._scenario_given)
        if not isinstance(given, str | Scenario):
            raise InputError(f"options['scenario'] must be a name or a Scenario, got {given!r}")
        self._scenario_given = given
        resolved = self._scenario(given)
        self.scenario_name = resolved.scenario.name
        link = self.link
        if isinstance(link, CommsLink) and link.fast and any(resolved.unreachable):
            msg = (
                f"scenario '{self.scenario_name}' has a DoS, which the ideal channel cannot "
                "carry: use comms='dos' or 'dnp3'"
            )
            raise InputError(msg)
        if opts.get("day") is not None:
            day = check_days([int(opts["day"])])[0]
        else:
            day = self.days[int(self.np_random.integers(len(self.days)))]
        rng = self.np_random
        plant_seed = 0
        given_seed = opts.get("plant_seed")
        if given_seed is not None and (
            not isinstance(link, PlantLink) or not isinstance(given_seed, int) or given_seed < 0
        ):
            msg = f"options['plant_seed'] must be an int >= 0 in plant mode, got {given_seed!r}"
            raise InputError(msg)
        if isinstance(link, PlantLink):
            plant_seed = int(rng.integers(2**32)) if given_seed is None else given_seed
            rng = np.random.default_rng(plant_seed)  # the plant's own draw of the day
        profile = day_profile(self.case.spec.profile, day, len(self.case.net.load), rng,
                              self.load_perturbation)  # fmt: skip
        inj = self._injections.day(profile, resolved)
        self._day = day_arrays(profile.day, inj, resolved)
        self._core.days.fill(0, day, inj, resolved)
        self._core.start(self._row)
        self._hour = 0
        self._done = False
        core = self._core
        if isinstance(link, PlantLink):
            self._end_cap, self._end_tap = core.cap_on(0), core.tap_pos(0)
            self._acked_mw = [0.0] * len(self._pmax)
            self._view = link.start(resolved.scenario, day, plant_seed, self.load_perturbation)
            self._mirror(link.applied())
        elif self._tel is not None:
            self._tel.reset(self._row)
            self._tel.poll(self._row, core.days.unreachable[0, :1] & self._dos, 0.0)
        else:
            link.reset(self.np_random, self._day.unreachable[0])
            self._observe(0.0)
        info = {
            "hour": 0,
            "day": day,
            "scenario": self.scenario_name,
            "converged": bool(core.converged[0]),
            "losses_mw": float(core.losses_mw[0]),
            "load_mw": float(core.load_mw[0]),
        }
        return self._obs(), info

    # -- one hour ------------------------------------------------------------------------
    def _commands(self, action: npt.NDArray[Any]) -> npt.NDArray[np.float64]:
        """(1, n_dev) the settings an action asks for."""
        return self.layout.settings_batch(np.asarray(action).reshape(1, -1))

    def _decoded(self, command: npt.NDArray[np.float64]) -> Decoded:
        cols = self._core.cols
        c = command[0]
        return Decoded(c[cols.cap].astype(np.int64).tolist(), c[cols.tap].astype(np.int64).tolist(),
                       (c[cols.bat] / cols.p_max_mw).tolist())  # fmt: skip

    def _transition(
        self, command: npt.NDArray[np.float64], delivered: npt.NDArray[np.bool_]
    ) -> BatchStep:
        return self._core.transition(None, command, delivered.reshape(1, -1))

    def step(
        self, action: npt.NDArray[Any]
    ) -> tuple[npt.NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        """Apply one hour's setpoints and solve: ``(obs, reward, terminated, truncated, info)``.

        Raises:
            InputError: an action outside the action space, or a step after the episode ended.
        """
        if self._day is None or self._done:
            msg = "call reset() before step() (the episode has ended or not started)"
            raise InputError(msg)
        cmd = self._commands(action)
        h = self._hour
        link = self.link
        if isinstance(link, PlantLink):
            return self._step_plant(link, self._decoded(cmd), h)
        core = self._core
        attacked = core.days.unreachable[0, h]
        if self._tel is not None:
            delivered = ~attacked if self._dos else self._all_delivered
        else:
            link.set_attacked(self._day.unreachable[h])
            delivered = np.array(link.send(cmd[0].tolist()), dtype=bool)
        prev = core.setting[0].copy()
        t = self._transition(cmd, delivered)
        core.commit(None, t)
        self._hour = h + 1
        if self._tel is not None:
            self._tel.poll(None, attacked[None] & self._dos, _DT_S)
        else:
            self._observe(_DT_S)
        terminated = not bool(t.converged[0])
        truncated = not terminated and self._hour >= HOURS
        self._done = terminated or truncated
        info = step_info(self, row_transition(t, 0, core.cols), cmd[0, core.cols.bat].tolist(),
                         prev, h)  # fmt: skip
        return self._obs(), float(t.reward[0]), terminated, truncated, info

    def _step_plant(
        self, link: PlantLink, dec: Decoded, h: int
    ) -> tuple[npt.NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        """One hour on the plant (the class docstring's plant mode)."""
        core = self._core
        bset = [f * pm for f, pm in zip(dec.battery_frac, self._pmax, strict=True)]
        settings = dict(zip(self._names, [*map(float, dec.cap_on), *map(float, dec.tap_pos),
                                          *bset], strict=True))  # fmt: skip
        delivered = link.send(settings)
        nb0 = self._nc + self._no
        for k, ok in enumerate(delivered[nb0:]):
            if ok:
                self._acked_mw[k] = bset[k]
        self._mirror(link.applied())
        truth = link.end_hour()
        prev_cap, prev_tap = self._end_cap, self._end_tap
        t = truth_transition(self.case, self.weights, truth, prev_cap, prev_tap,
                             core.soc[0].tolist(), core.battery_set_mw(0), delivered,
                             h)  # fmt: skip
        cols = core.cols
        core.setting[0, cols.cap], core.setting[0, cols.tap] = t.cap_on, t.tap_pos
        core.battery_p_mw[0], core.soc[0] = t.battery_p_mw, t.soc
        core.vm_pu[0] = np.nan if t.vm_pu is None else t.vm_pu
        core.converged[0] = t.vm_pu is not None
        core.hour[0] = h + 1
        self._end_cap, self._end_tap = t.cap_on, t.tap_pos
        self._hour = h + 1
        link.begin_hour(self._hour)
        self._mirror(link.applied())
        self._view = link.poll()
        terminated = t.vm_pu is None
        truncated = not terminated and self._hour >= HOURS
        self._done = terminated or truncated
        prev = np.array([*prev_cap, *prev_tap, *t.battery_set_mw], dtype=np.float64)
        info = step_info(self, t, bset, prev, h)
        return self._obs(), t.terms.reward, terminated, truncated, info

    def _mirror(self, applied: list[tuple[str, float]]) -> None:
        """Mirror the commands the plant applied onto the env's copy of the true setpoints."""
        devs, setting = self.case.devices, self._core.setting
        for name, value in applied:
            kind, k = devs.kind_of(name), self._dev_index[name]
            if kind == "capacitor":
                setting[0, k] = 1.0 if value >= 0.5 else 0.0
            elif kind == "oltc":
                setting[0, k] = round(value)
            else:
                setting[0, k] = float(value)

    # -- observation ---------------------------------------------------------------------
    def _observe(self, dt_s: float) -> None:
        """Read device telemetry through a general channel into the control centre's view."""
        assert isinstance(self.link, CommsLink)
        c = self._core
        soc, p_mw = c.soc[0].tolist(), c.battery_p_mw[0].tolist()
        self._seen = read_telemetry(self.link, c.cap_on(0), c.tap_pos(0), soc, p_mw, dt_s,
                                    c.bank.soc_init.tolist())  # fmt: skip

    def _obs(self) -> npt.NDArray[np.float32]:
        link = self.link
        if isinstance(link, PlantLink):
            v: PlantView = self._view
            comms = (v.reachable, v.rtt_ms, v.age_s) if self.obs_layout.comms else None
            # the breakers the branch RTUs report open (BranchStatus caches each set's row)
            reported = None if self._branches is None else self._branches.row(v.open_branches)
            return observation_vector(v.vm_pu, self.case.n_bus, v.cap_on, v.tap_pos,
                                      self._tap_norm, v.soc, self._hour / HOURS, comms,
                                      reported)  # fmt: skip
        c = self._core
        if self._tel is not None:
            tel, cols, out = self._tel, c.cols, self._obs_buf
            comms_t = (tel.reachable, tel.rtt_ms, tel.age_s) if self.obs_layout.comms else None
            observation_batch(out, c.vm_pu, c.converged, tel.setting[:, cols.cap],
                              tel.setting[:, cols.tap], cols.tap_min, self._tap_span, tel.soc,
                              c.hour / HOURS, comms_t, self._closed())  # fmt: skip
            return out[0].copy()
        vm = c.vm_pu[0] if c.converged[0] else None
        cap, tap, soc = self._seen
        comms_link = link if self.obs_layout.comms else None
        closed = self._closed()
        return build_observation(vm, self.case.n_bus, cap, tap, self._tap_norm, soc,
                                 self._hour / HOURS, comms_link,
                                 None if closed is None else closed[0])  # fmt: skip

    def _closed(self) -> npt.NDArray[np.float64] | None:
        """(1, n_branch) the topology block of the observation, or None when not observed."""
        if self._branches is None:
            return None
        h = int(observed_hour(np.array([self._hour]))[0])
        return self._branches.closed([self._core.days.outages[0][h]])

    # -- for agents and baselines --------------------------------------------------------
    @property
    def hour(self) -> int:
        """The hour the next action controls (24 once the day is over)."""
        return self._hour

    @property
    def discrete_layout(self) -> ActionLayout:
        """The devices' ``MultiDiscrete`` layout (:attr:`layout` itself unless continuous).

        What :meth:`action_masks` and the baselines encode and decode with.
        """
        return self._discrete_layout

    @property
    def band(self) -> VoltageBand:
        """The case's normal voltage band (``case.spec.band``, built once)."""
        return self._band

    @property
    def device_names(self) -> tuple[str, ...]:
        """Device names in action order: capacitors, then OLTCs, then batteries."""
        return self._names

    @property
    def battery_p_max_mw(self) -> Sequence[float]:
        """(n_bat,) battery ratings, MW, in device order."""
        return self._pmax

    @property
    def current_day(self) -> DayArrays | None:
        """The current day's per-hour conditions (None before the first :meth:`reset`)."""
        return self._day

    def device_state(self) -> Decoded:
        """The true current setpoints (capacitors, taps, battery setpoint fractions)."""
        c = self._core
        return Decoded(
            c.cap_on(0), c.tap_pos(0), (c.setting[0, c.cols.bat] / c.cols.p_max_mw).tolist()
        )

    def hold_action(self) -> npt.NDArray[Any]:
        """The action that asks every device to keep its current setpoint."""
        d = self.device_state()
        return self.layout.encode(d.cap_on, d.tap_pos, d.battery_frac)

    def unreachable_now(self) -> frozenset[str]:
        """Devices under DoS in the hour the next action controls (the scenario's truth)."""
        if self._day is None or self._hour >= HOURS:
            return frozenset()
        return self._day.unreachable[self._hour]

    def action_masks(self) -> npt.NDArray[np.bool_]:
        """Flat mask over ``MultiDiscrete`` choices (sb3-contrib MaskablePPO).

        Every choice is valid, except for a device under DoS this hour: only its current
        setpoint ("hold") is. With ``battery="continuous"`` the mask refers to the
        equivalent ``MultiDiscrete`` choices. In the plant mode "under DoS" is what the
        control centre knows: the devices whose last READ timed out, held at the setting it
        knows (reported capacitor and tap, last acknowledged battery setpoint).
        """
        if isinstance(self.link, PlantLink) and self._day is not None:
            v: PlantView = self._view
            down = v.timed_out
            fr = [p / pm for p, pm in zip(self._acked_mw, self._pmax, strict=True)]
            d = Decoded(list(v.cap_on), list(v.tap_pos), fr)
        else:
            down = self.unreachable_now()
            d = self.device_state()
        hold = self._discrete_layout.encode(d.cap_on, d.tap_pos, d.battery_frac).tolist()
        return hold_mask(self._discrete_layout, hold, [self._dev_index[n] for n in down])

    def simulate(self, action: npt.NDArray[Any]) -> Transition:
        """The outcome of ``action`` this hour, without changing the env (for search baselines).

        Commands to this hour's DoS targets are assumed lost; the channel is not used. Always
        the env's own model (its power flow, the scenario's DoS set and injections), also in
        the plant mode, where it starts from the true setpoints the env mirrors.
        """
        if self._day is None or self._done:
            msg = "call reset() before simulate()"
            raise InputError(msg)
        down = self._core.days.unreachable[0, self._hour]
        return row_transition(self._transition(self._commands(action), ~down), 0, self._core.cols)

    def simulate_many(self, actions: npt.ArrayLike) -> CandidateOutcomes:
        """:meth:`simulate` for many actions at once: (m, n_dev) rows of the action space.

        Returns a :class:`~gridresponder.env.candidates.CandidateOutcomes` (``reward``,
        ``violations``, ``converged``, ``losses_mw``, ... per row), scored by a
        :class:`~gridresponder.env.candidates.CandidateBatch` of the env's own (256 rows,
        built on the first call) from the env's day, current settings, SoC and hour; nothing
        of the env changes (its own power flow is not used). Same rules as :meth:`simulate`
        (commands to this hour's DoS targets lost); rewards agree with it to ~1e-12.

        Raises:
            InputError: before :meth:`reset` or after the episode ended, or actions outside
                the action space.
        """
        if self._day is None or self._done:
            msg = "call reset() before simulate_many()"
            raise InputError(msg)
        a = np.asarray(actions)
        if a.ndim != 2 or a.shape[1] != self.layout.size:
            msg = f"simulate_many needs (m, {self.layout.size}) actions, got shape {a.shape}"
            raise InputError(msg)
        if self._candidates is None:
            self._candidates = CandidateBatch(self.case, self.weights, solver=self.solver)
        return self._candidates.evaluate_row(self._core, self.layout.settings_batch(a), 0)

    def _setpoints(self, hour: int) -> Setpoints:
        """The :class:`Setpoints` of ``hour`` at the current true device states."""
        assert self._day is not None
        c = self._core
        return setpoints_of(self._day, hour, c.tap_pos(0), c.cap_on(0), c.battery_p_mw[0].tolist())

    def _full_flow(self) -> PowerFlow:
        """A power flow of its own for full results (the batch's models track what it pushed)."""
        if self._pf_full is None:
            self._pf_full = PowerFlow(self.case, validate=False)
        return self._pf_full

    def grid_result(self) -> Any:
        """The full :class:`~gridresponder.grid.PowerFlowResult` of the current hour (re-solved)."""
        return self._full_flow().solve(self._setpoints(max(self._hour - 1, 0)))

    # -- for the response engine ---------------------------------------------------------
    def measure(self) -> Any:
        """The grid at the hour the next action controls, current setpoints (no state change).

        Returns the full :class:`~gridresponder.grid.PowerFlowResult` (voltages, angles,
        branch currents and loading): what the SCADA system measures before this hour's
        commands.
        """
        return self._full_flow().solve(self._setpoints(min(self._hour, HOURS - 1)))

    def continue_after_divergence(self) -> None:
        """Keep the day going after a diverged hour (terminated for training, not for operation).

        The response engine treats a diverged power flow as data: the next hour is solved from
        a flat start with whatever the devices then hold.
        """
        if self._day is not None and self._hour < HOURS:
            self._done = False

    def outaged_now(self) -> tuple[str, ...]:
        """Names of the elements out of service in the hour the next action controls."""
        if self._day is None or self._hour >= HOURS:
            return ()
        names = PowerFlow.branch_names(self.case)
        net = self.case.net
        out = []
        for element, idx in sorted(self._day.outages[self._hour]):
            if element == "gen":
                out.append(f"Gen {int(net.gen.bus.at[idx]) + 1}")
            else:
                out.append(names.get((element, idx), f"{element} {idx}"))
        return tuple(out)

    def soc_now(self) -> tuple[float, ...]:
        """Battery states of charge now (fractions), in device order."""
        return tuple(self._core.soc[0].tolist())

    def last_vm(self) -> npt.NDArray[np.float64]:
        """(n_bus,) voltages of the last solve, p.u. (NaN after a diverged one)."""
        return self._core.vm_pu[0].copy()

    @property
    def solved_vm_pu(self) -> npt.NDArray[np.float64] | None:
        """(n_bus,) voltages of the last solve, p.u., or None when it diverged (a view)."""
        c = self._core
        return c.vm_pu[0] if c.converged[0] else None

    def render(self) -> npt.NDArray[np.uint8] | None:  # type: ignore[override]
        """An RGB image of the bus-voltage profile against the limits, with device states."""
        if self.render_mode is None:
            return None
        from gridresponder.env.render import VoltageRenderer

        if self._renderer is None:
            self._renderer = VoltageRenderer(self.case)
        c = self._core
        return self._renderer.draw(self.solved_vm_pu, c.cap_on(0), c.tap_pos(0), c.soc[0].tolist(),
                                   self._hour)  # fmt: skip

    def close(self) -> None:
        """Release the renderer's figure."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
