"""A trained Volt-Var policy, loaded without the env: observation in, device settings out.

:func:`load_policy` reads an SB3 ``.zip`` and its sidecar JSON (``model.json`` or
``<stem>.json``: ``algo``, ``case``, ``scenario``, ``comms``, ``rid`` and ``config`` with
``tap_delta_steps`` / ``toggle_caps``). :meth:`LoadedPolicy.act` takes the *full* observation
of the policy's case (:meth:`~gridresponder.cases.layout.ObservationLayout.build`), the
devices' current settings and reachability, and applies the agent's view
(:mod:`gridresponder.policy.transforms`: RID reduction, relative tap steps) itself.

Whether the policy observes comms is read off the model's observation shape (the sidecar's
``comms`` may be ``"auto"``, which only the scenario could resolve).
"""

from __future__ import annotations

import json
import logging
import re
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.base_class import BaseAlgorithm

from gridresponder.cases.layout import ActionLayout, ObservationLayout, hold_mask
from gridresponder.cases.registry import Case, load_case
from gridresponder.errors import InputError
from gridresponder.policy.transforms import ReducedSpace, Reduction, TapDeltaCoding

logger = logging.getLogger(__name__)

_PRETRAINED = Path(__file__).resolve().parent.parent / "agents" / "pretrained"
_COMMS_OBSERVED = {"ideal": False, "dos": True, "dnp3": True, "dnp3-fast": True, "plant": True}


def algo_class(algo: str) -> type[BaseAlgorithm]:
    """The SB3 class of ``algo`` (``ppo``, ``a2c``, ``maskable-ppo``).

    Raises:
        InputError: any other name.
    """
    if algo == "ppo":
        return PPO
    if algo == "a2c":
        return A2C
    if algo == "maskable-ppo":
        from sb3_contrib import MaskablePPO

        return MaskablePPO  # type: ignore[no-any-return]
    raise InputError(f"unknown algo '{algo}' (choose from ppo, a2c, maskable-ppo)")


@dataclass(frozen=True)
class PolicyMeta:
    """The sidecar entries a policy needs to act.

    Attributes:
        algo: ``ppo``, ``a2c`` or ``maskable-ppo``.
        case: case name trained on.
        scenario: scenario name trained on.
        comms: comms the env was built with (``auto``, ``ideal``, ``dos``, ``dnp3``).
        rid: the RID reduction trained on, or None.
        tap_delta_steps: largest relative tap step (0: absolute taps).
        toggle_caps: capacitor entries as hold/switch.
        observe_topology: the observation has the ``closed`` block.
    """

    algo: str
    case: str
    scenario: str
    comms: str
    rid: ReducedSpace | None
    tap_delta_steps: int
    toggle_caps: bool
    observe_topology: bool = False

    @classmethod
    def from_sidecar(cls, d: Mapping[str, object]) -> PolicyMeta:
        """The entries of a parsed sidecar.

        Raises:
            InputError: a missing or malformed entry.
        """
        cfg = d.get("config") or {}
        rid = d.get("rid")
        if not isinstance(cfg, Mapping) or not (rid is None or isinstance(rid, Mapping)):
            raise InputError("malformed sidecar: 'config' and 'rid' must be JSON objects")
        try:
            return cls(
                str(d["algo"]),
                str(d["case"]),
                str(d["scenario"]),
                str(d.get("comms", "auto")),
                ReducedSpace.from_dict(rid) if rid else None,
                int(cfg.get("tap_delta_steps", 0)),
                bool(cfg.get("toggle_caps", False)),
                bool(cfg.get("observe_topology", False)),
            )
        except KeyError as exc:
            raise InputError(f"malformed sidecar: no {exc} entry") from None
        except (TypeError, ValueError) as exc:
            raise InputError(f"malformed sidecar: {' '.join(str(exc).split())}") from None


@dataclass(frozen=True, eq=False)
class LoadedPolicy:
    """A trained model bound to its case's layouts (module docstring).

    Attributes:
        model: the SB3 model.
        meta: what the sidecar says.
        case: the case it acts on.
        sidecar: the whole sidecar JSON (entries beyond :attr:`meta`: config, evaluation...).
        action_layout: the full action layout (derived).
        observes_comms: whether the observation has the comms blocks (derived).
        observes_topology: whether it has the ``closed`` (breaker status) block (derived).
        reduction: the RID reduction, or the identity (derived).
        delta: the relative-step coding, or None (derived).
    """

    model: BaseAlgorithm
    meta: PolicyMeta
    case: Case
    sidecar: Mapping[str, object] = field(default_factory=dict)
    action_layout: ActionLayout = field(init=False)
    observes_comms: bool = field(init=False)
    observes_topology: bool = field(init=False)
    reduction: Reduction = field(init=False)
    delta: TapDeltaCoding | None = field(init=False)

    def __post_init__(self) -> None:
        m, case = self.meta, self.case
        lay = ActionLayout.of(case, isinstance(self.model.action_space, spaces.Box))
        shape = self.model.observation_space.shape
        cands: dict[tuple[bool, bool], Reduction] = {}
        for observed in (False, True):
            for topology in (False, True):
                obs = ObservationLayout.of(case, observed, topology)
                cands[observed, topology] = (
                    Reduction.of(lay, obs, m.rid.acting, m.rid.monitored_buses)
                    if m.rid else Reduction.identity(lay, obs))  # fmt: skip
        fits = [c for c, r in cands.items() if shape == (len(r.obs_index),)]
        if not fits:
            sizes = " or ".join(sorted({f"({len(r.obs_index)},)" for r in cands.values()}))
            msg = (f"model expects observations of shape {shape}, case {case.name} gives "
                   f"{sizes} (trained on {m.case}/{m.scenario}, comms={m.comms})")  # fmt: skip
            raise InputError(msg)
        declared = _COMMS_OBSERVED.get(m.comms)
        picks = [c for c in fits if c[1] == m.observe_topology]
        if not picks:  # the sidecar's topology flag (False for older sidecars) must fit
            msg = (f"model expects observations of shape {shape}, which case {case.name} "
                   f"gives only with observe_topology={not m.observe_topology}")  # fmt: skip
            raise InputError(msg)
        picks = [c for c in picks if declared is None or c[0] == declared] or picks
        comms, topology = picks[0]
        red = cands[comms, topology]
        delta = None
        if m.tap_delta_steps > 0 or m.toggle_caps:
            delta = TapDeltaCoding.of(lay, red.acting_index, m.tap_delta_steps, m.toggle_caps)
        put = object.__setattr__
        put(self, "action_layout", lay)
        put(self, "observes_comms", comms)
        put(self, "observes_topology", topology)
        put(self, "reduction", red)
        put(self, "delta", delta)
        n_act = len(red.acting_index)
        want = delta.nvec.tolist() if delta else lay.nvec[list(red.acting_index)].tolist()
        space = self.model.action_space
        got = space.nvec.tolist() if isinstance(space, spaces.MultiDiscrete) else None
        if (lay.continuous and space.shape != (n_act,)) or (not lay.continuous and got != want):
            raise InputError(f"model's action space {space} does not fit {n_act} acting devices "
                             f"of case {case.name}")  # fmt: skip

    @property
    def masked(self) -> bool:
        """Whether the model takes action masks (MaskablePPO)."""
        return self.meta.algo == "maskable-ppo"

    def obs_layout(self, case: Case) -> ObservationLayout:
        """The full observation layout the policy expects on ``case`` (its own case's devices).

        Raises:
            InputError: ``case`` has other devices or buses than the policy's case.
        """
        if case.devices.names != self.case.devices.names or case.n_bus != self.case.n_bus:
            raise InputError(f"the policy acts on case {self.case.name}'s devices and buses, "
                             f"not {case.name}'s")  # fmt: skip
        return ObservationLayout.of(case, self.observes_comms, self.observes_topology)

    def predict(
        self, obs: npt.NDArray[np.float32], mask: npt.NDArray[np.bool_] | None = None
    ) -> npt.NDArray[np.generic]:
        """The model's greedy action on its own (reduced) observation, in its own coding."""
        if self.masked:
            action, _ = self.model.predict(obs, deterministic=True, action_masks=mask)  # type: ignore[call-arg]
        else:
            action, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(action)

    def full_action(
        self, obs_full: npt.NDArray[np.float32], hold: npt.ArrayLike, held: Collection[str] = ()
    ) -> npt.NDArray[np.generic]:
        """The full layout's action for this hour (non-acting devices hold).

        Args:
            obs_full: (obs size,) the full observation of the policy's case.
            hold: (n_dev,) the full action that keeps every device where it is.
            held: devices that can only hold (masked models are told so; others ignore it).

        Returns:
            (n_dev,) action of :attr:`action_layout`.
        """
        red, lay = self.reduction, self.action_layout
        h = np.asarray(hold)
        o = red.reduce_observation(obs_full)
        mask = None
        if self.masked:
            full = hold_mask(lay, h.tolist(), [self.case.devices.position(n) for n in held])
            mask = red.reduce_mask(full, lay.nvec.tolist())
            mask = self.delta.mask(mask) if self.delta is not None else mask
        a = self.predict(o, mask)
        if self.delta is not None:
            a = self.delta.absolute(a, h[list(red.acting_index)])
        return red.full_action(a, h)

    def act(
        self,
        obs_full: npt.NDArray[np.float32],
        current: Mapping[str, float],
        reachable: Mapping[str, bool],
    ) -> dict[str, float]:
        """Device → setting (capacitor 0/1, tap position, battery MW) the policy commands.

        Args:
            obs_full: (obs size,) the full observation (:meth:`obs_layout`).
            current: every device's current setting (what "hold" keeps).
            reachable: every device's reachability; an unreachable one can only hold.

        Returns:
            Settings of the acting, reachable devices; the others hold (absent).

        Raises:
            InputError: a missing or unknown device, or a bad observation.
        """
        names = self.action_layout.names
        extra = sorted(set(reachable) - set(names))
        missing = [n for n in names if n not in reachable]
        if extra or missing:
            raise InputError(f"reachable must name every device of {self.case.name} "
                             f"(unknown: {extra}, missing: {missing})")  # fmt: skip
        hold = self.action_layout.encode_settings(current)
        held = [n for n in names if not reachable[n]]
        settings = self.action_layout.to_settings(self.full_action(obs_full, hold, held))
        return {n: settings[n] for n in self.reduction.acting if reachable[n]}


def load_policy(path: str | Path, case: Case | None = None) -> LoadedPolicy:
    """Load ``path`` (an SB3 ``.zip``, or a run folder with ``model.zip``) and its sidecar.

    Args:
        path: the model file or run folder.
        case: the case to bind (default: the sidecar's case, loaded by name).

    Raises:
        InputError: a missing model or sidecar, or an unreadable or mismatched model.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "model.zip"
    if not p.is_file():
        raise InputError(f"model file not found: {p}")
    side = [p.with_suffix(".json"), p.parent / "model.json"]
    meta_path = next((s for s in side if s.is_file()), None)
    if meta_path is None:
        raise InputError(f"no sidecar for {p} (expected {side[0].name} or model.json)")
    try:
        raw = json.loads(meta_path.read_text(encoding="utf-8"))
    except (ValueError, OSError) as exc:
        raise InputError(f"cannot read sidecar {meta_path}: {' '.join(str(exc).split())}") from None
    if not isinstance(raw, dict):
        raise InputError(f"sidecar {meta_path} is not a JSON object")
    meta = PolicyMeta.from_sidecar(raw)
    try:
        model = algo_class(meta.algo).load(p, device="cpu")
    except (ValueError, KeyError, OSError) as exc:
        raise InputError(f"cannot load model {p}: {' '.join(str(exc).split())}") from None
    policy = LoadedPolicy(model, meta, case if case is not None else load_case(meta.case), raw)
    logger.info("loaded %s policy %s (%s/%s)", meta.algo, p, meta.case, meta.scenario)
    return policy


def case_policy_path(case_name: str) -> Path | None:
    """The shipped policy for a *case* (any scenario): ``agents/pretrained/<case>.zip``.

    None where the case has none.

    Raises:
        InputError: ``case_name`` is not a plain case name.
    """
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", case_name) or ".." in case_name:
        raise InputError(f"not a case name: {case_name!r}")
    p = _PRETRAINED / f"{case_name}.zip"
    return p if p.is_file() else None
