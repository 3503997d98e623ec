"""``gridresponder cases generate``: a Volt-Var case from any pandapower network, with evidence.

The procedure (each step in :mod:`gridresponder.casegen.placement`):

0. **Commitment**: with ``retire_uncommitted``, the generators the case dispatches at 0 MW
   (MATPOWER's uncommitted units and synchronous condensers) are taken out of service, at
   buses where every unit is uncommitted. Without this the large cases have a generator at
   nearly every other bus holding its voltage with unlimited reactive power (the power flow
   does not enforce Q limits) and no device would have anything to do.
1. Generator voltage set-points from pandapower's OPF at the lightest load, with fallbacks
   where it does not converge inside the margin (:func:`.placement.opf_setpoints`).
2. The no-control day on ``tune_days`` days spread over the **training** split.
3. Capacitors by the dV/dQ greedy cover of the worst hour's deficits (3b, when asked for:
   shunt reactors by the same cover of the highest hour's excess; 3c, with reactors left to
   place: more where the greedy search, with the devices placed, still leaves a bus above the
   band on the tune days, :mod:`gridresponder.casegen.residual`).
4. OLTCs on the existing transformers nearest the violations; 5. batteries at the load
   centres; 6. substations for the SCADA layout.
7. **Feasibility**: the greedy search (:class:`~gridresponder.agents.baselines.GreedyPolicy`,
   which sees the true state: a yardstick, not a controller) runs ``check_days`` other training
   days with the devices placed. A round that leaves more than ``accept_violations_per_day``
   bus-hours a day places again with 50 % more capacitors and a wider margin (at most
   ``max_rounds`` rounds). The OPF re-runs at the wider margin only if the last one held its
   own margin; one that fell back, or did not converge, keeps its set-points (a local solver
   started elsewhere only lands on another optimum of the same fallback). The spec is the
   passing round's or, where none passes, the round with the fewest violations (the later of
   equals; a wider margin can do worse). It is accepted only if a round passes. Either way
   every round's figures are written into the spec's provenance, so the file carries its
   evidence.

Nothing here reads the validation or test days: the figures reported on those are measured on
data this procedure never saw.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import pandapower as pp

from gridresponder.agents.evaluate import run_day
from gridresponder.agents.yardsticks import make_yardstick
from gridresponder.casegen import placement as pl
from gridresponder.casegen import scada_layout
from gridresponder.casegen.residual import ResidualReactors, residual_reactors
from gridresponder.cases.augment import base_network
from gridresponder.cases.calendar import days_of, spread_days
from gridresponder.cases.registry import case_from_spec
from gridresponder.cases.scenarios import get_scenario
from gridresponder.cases.spec import CapacitorSpec, CaseSpec, ProfileSpec
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class GenerateConfig:
    """Settings of :func:`generate_case` (defaults scale with the grid; see module docstring).

    Attributes:
        name: the case's name (default: the base network's).
        vm_min_pu, vm_max_pu: the voltage band.
        load_min, load_max: the RTS-79 profile's multiplier range (``[profile]``).
        retire_uncommitted: step 0.
        margin_pu: the first round's margin: the OPF tries to keep buses this far inside
            the band (:func:`~gridresponder.casegen.placement.opf_insets`), and the deficits
            to cover are measured to ``vm_min + margin``.
        n_capacitors: most capacitors of the first round (default ``max(4, n_bus // 12)``).
        n_reactors: most shunt reactors (default 0: none; a reactor is no device of the
            paper's, for grids whose unloaded buses run high at night).
        n_oltcs: OLTCs (default ``max(3, n_bus // 25)``, at most one per transformer pair).
        n_batteries: batteries (default ``max(2, n_bus // 50)``).
        battery_share: the batteries' power together, a fraction of the peak system load.
        q_max_mvar: the largest capacitor, MVAr.
        probe_mvar: the finite-difference probe of dV/dQ, MVAr.
        substation_buses: most buses per substation.
        tune_days: training days of the no-control day and the placement.
        check_days: other training days of the feasibility check.
        max_rounds: placement rounds at most.
        accept_violations_per_day: the greedy search may leave this many bus-hours a day.
    """

    name: str | None = None
    vm_min_pu: float = 0.95
    vm_max_pu: float = 1.05
    load_min: float = 0.6
    load_max: float = 1.3
    retire_uncommitted: bool = True
    margin_pu: float = 0.01
    n_capacitors: int | None = None
    n_reactors: int = 0
    n_oltcs: int | None = None
    n_batteries: int | None = None
    battery_share: float = 0.03
    q_max_mvar: float = 100.0
    probe_mvar: float = 10.0
    substation_buses: int = 8
    tune_days: int = 8
    check_days: int = 3
    max_rounds: int = 3
    accept_violations_per_day: float = 0.5

    def validate(self) -> None:
        """Raises: InputError: a setting out of range (one line naming it)."""
        bad = [
            (0 < self.vm_min_pu < self.vm_max_pu, "need 0 < vm_min_pu < vm_max_pu"),
            (0 < self.load_min <= self.load_max, "need 0 < load_min <= load_max"),
            (0 <= self.margin_pu < 0.05, "margin_pu must be in [0, 0.05)"),
            (0 < self.battery_share < 1, "battery_share must be in (0, 1)"),
            (self.q_max_mvar > 0 and self.probe_mvar > 0, "q_max_mvar, probe_mvar must be > 0"),
            (self.substation_buses >= 1, "substation_buses must be >= 1"),
            (self.tune_days >= 1 and self.check_days >= 1, "tune_days, check_days must be >= 1"),
            (self.max_rounds >= 1, "max_rounds must be >= 1"),
            (self.accept_violations_per_day >= 0, "accept_violations_per_day must be >= 0"),
        ]
        counts = (self.n_capacitors, self.n_reactors, self.n_oltcs, self.n_batteries)
        bad.append((all(n is None or n >= 0 for n in counts), "device counts must be >= 0"))
        for ok, msg in bad:
            if not ok:
                raise InputError(msg)


@dataclass(frozen=True, slots=True)
class Round:
    """One placement round and its feasibility check.

    Attributes:
        n_capacitors: capacitors placed (of the round's most).
        n_reactors: shunt reactors placed.
        margin_pu: the round's margin.
        greedy_violations_per_day: the greedy search's bus-hours outside the band a day.
        no_control_violations_per_day: the same check days with no control.
        seconds: the round's wall time.
        step3c: step 3c's reactors (counted in ``n_reactors`` too) and their evidence.
    """

    n_capacitors: int
    margin_pu: float
    greedy_violations_per_day: float
    no_control_violations_per_day: float
    seconds: float
    n_reactors: int = 0
    step3c: ResidualReactors = field(default_factory=ResidualReactors)


@dataclass(frozen=True, slots=True)
class Generated:
    """A generated spec and the evidence behind it.

    Attributes:
        spec: the case spec (provenance written).
        opf: step 1's result (the kept round's).
        retired_buses: step 0's buses.
        no_control: step 2 on the tune days (the kept round's set-points).
        rounds: step 7, in order.
        accepted: some round passed the check.
        kept: the index in ``rounds`` of the round ``spec`` is (the passing one, or the one
            with the fewest violations).
    """

    spec: CaseSpec
    opf: pl.OpfSetpoints
    retired_buses: tuple[int, ...]
    no_control: pl.NoControl
    rounds: tuple[Round, ...]
    accepted: bool
    kept: int = 0


def uncommitted_buses(net: pp.pandapowerNet) -> tuple[int, ...]:
    """Case bus numbers (1-based) whose every generator is dispatched at 0 MW (step 0)."""
    g = net.gen[net.gen.in_service.to_numpy(dtype=bool)]
    return tuple(
        sorted(int(b) + 1 for b, grp in g.groupby("bus") if (grp.p_mw.abs() <= 1e-6).all())
    )


def _greedy_check(spec: CaseSpec, days: tuple[int, ...]) -> tuple[float, float]:
    """Per-day violation bus-hours of the greedy search and of no control on ``days``."""
    case = case_from_spec(spec)
    env = VoltVarEnv(case, get_scenario(case.name, "normal"), comms="ideal")
    greedy, noop = make_yardstick("greedy"), make_yardstick("noop")
    g = [run_day(env, greedy, d, seed=d)["violations"] for d in days]
    n = [run_day(env, noop, d, seed=d)["violations"] for d in days]
    return float(np.mean(g)), float(np.mean(n))


def generate_case(
    base: str,
    config: GenerateConfig | None = None,
    progress: Callable[[str], None] | None = None,
) -> Generated:
    """Run the procedure of the module docstring on the pandapower network ``base``.

    Args:
        base: a ``pandapower.networks`` function name (``case118``, ``case_illinois200``, ...).
        config: the settings (defaults: :class:`GenerateConfig`).
        progress: called with a line after each step (the CLI's progress).

    Raises:
        InputError: an unknown network, bad settings, or a grid whose worst hour diverges.
    """
    cfg = config or GenerateConfig()
    cfg.validate()
    say = progress or (lambda _line: None)
    net = base_network(base)
    n_bus = len(net.bus)
    retired = uncommitted_buses(net) if cfg.retire_uncommitted else ()
    spec = CaseSpec(
        name=cfg.name or base,
        base=base,
        remove_gen_buses=retired,
        vm_min_pu=cfg.vm_min_pu,
        vm_max_pu=cfg.vm_max_pu,
        profile=ProfileSpec(cfg.load_min, cfg.load_max, 0.05),
    )
    tune = spread_days("train", cfg.tune_days)
    check = tuple(d for d in spread_days("train", cfg.tune_days + cfg.check_days) if d not in tune)
    check = check[: cfg.check_days] or tuple(d for d in days_of("train") if d not in tune)[:1]
    n_caps = cfg.n_capacitors if cfg.n_capacitors is not None else max(4, n_bus // 12)
    n_oltc = cfg.n_oltcs if cfg.n_oltcs is not None else max(3, n_bus // 25)
    n_bat = cfg.n_batteries if cfg.n_batteries is not None else max(2, n_bus // 50)
    normal = get_scenario(spec.name, "normal")
    margin = cfg.margin_pu
    rounds: list[Round] = []
    kept: _Kept | None = None  # the round with the fewest greedy violations (ties: the later)
    t0 = time.perf_counter()
    opf, opf_round, opf_margin = pl.opf_setpoints(spec, margin), 1, margin
    for k in range(cfg.max_rounds):
        # a wider margin asks the OPF to hold the buses further in; once it could not hold
        # one margin, its set-points stay (a re-run from another start point only lands on
        # another local optimum of the same fallback)
        if k and _held(opf, opf_margin):
            opf, opf_round, opf_margin = pl.opf_setpoints(spec, margin), k + 1, margin
        bare = replace(  # this round places every device afresh
            spec, vm_setpoints=opf.vm_setpoints, capacitors=(), oltcs=(), batteries=()
        )
        case = case_from_spec(bare)
        nc = pl.no_control(case, tune, normal, margin)
        old_opf = "" if opf_round == k + 1 else f" (round {opf_round}'s set-points kept)"
        say(f"round {k + 1}: OPF {_opf_outcome(opf, opf_margin)}{old_opf}, "
            f"no control {nc.violations_per_day:.1f} violation bus-hours a day, "
            f"{nc.diverged} hours diverged")  # fmt: skip
        reg = pl.regulated_buses(case)
        loads = {int(b) + 1 for b in case.net.load.bus}
        cands = tuple(int(b) for b in case.bus_numbers if int(b) in loads and int(b) not in reg)
        caps: tuple[CapacitorSpec, ...] = ()
        if cands and nc.deficit_pu.max() > 0:
            sp = pl.hour_setpoints(case, *nc.worst, normal)
            sens = pl.dv_dq(bare, cands, sp, cfg.probe_mvar)
            caps = pl.place_capacitors(
                cands, sens, nc.deficit_pu, case.bus_numbers, n_caps, q_max_mvar=cfg.q_max_mvar
            )
        reactors = pl.reactor_cover(
            bare, case, nc, margin, cfg.n_reactors, q_max_mvar=cfg.q_max_mvar,
            probe_mvar=cfg.probe_mvar, scenario=normal,
        )  # fmt: skip
        subs = scada_layout.substations(case, cfg.substation_buses)
        spec = replace(
            bare,
            capacitors=caps + reactors,
            oltcs=pl.place_oltcs(case, nc, n_oltc),
            batteries=pl.place_batteries(case, n_bat, cfg.battery_share),
            substations=subs,
            wan_uplinks=scada_layout.wan_uplinks(case, subs),
        )
        more = residual_reactors(  # step 3c, on the tune days
            bare, spec, tune, cfg.n_reactors - len(reactors), q_max_mvar=cfg.q_max_mvar,
            probe_mvar=cfg.probe_mvar, scenario=normal,
        )  # fmt: skip
        if more.reactors:
            say(f"round {k + 1}: {len(more.reactors)} more reactors where the greedy search "
                "leaves a bus above the band on the tune days")  # fmt: skip
            reactors += more.reactors
            spec = replace(spec, capacitors=caps + reactors)
        greedy, noop = _greedy_check(spec, check)
        rounds.append(
            Round(len(caps), margin, greedy, noop, time.perf_counter() - t0, len(reactors), more)
        )
        t0 = time.perf_counter()
        if kept is None or greedy <= rounds[kept.index].greedy_violations_per_day:
            kept = _Kept(k, spec, nc, opf, opf_round, opf_margin)
        shunts = shunts_phrase(len(caps), len(reactors))
        say(f"round {k + 1}: {shunts}; greedy {greedy:.2f} vs no control "
            f"{noop:.1f} violation bus-hours a day on {len(check)} training days")  # fmt: skip
        if greedy <= cfg.accept_violations_per_day:
            break
        n_caps = math.ceil(n_caps * 1.5)
        margin = min(margin + 0.005, 0.045)
    assert kept is not None  # max_rounds >= 1
    # a passing round ends the loop, so it is the kept one; without one, the best round
    best = rounds[kept.index]
    accepted = best.greedy_violations_per_day <= cfg.accept_violations_per_day
    step1 = (
        f"Step 1: OPF at load x{kept.opf.load_scale:g}: "
        f"{_opf_outcome(kept.opf, kept.opf_margin)}"
        + (f" (round {kept.opf_round}'s, kept)" if kept.opf_round != kept.index + 1 else "")
        + f"; {len(kept.opf.vm_setpoints)} generator set-points."
    )
    final = replace(
        kept.spec,
        description=_description(kept.spec, n_bus),
        provenance=_provenance(
            base, cfg, retired, step1, kept.nc, tuple(rounds), kept.index, check, accepted
        ),
    )
    return Generated(final, kept.opf, retired, kept.nc, tuple(rounds), accepted, kept.index)


@dataclass(frozen=True, slots=True)
class _Kept:
    """A round's spec and what produced it: the one :func:`generate_case` returns."""

    index: int
    spec: CaseSpec
    nc: pl.NoControl
    opf: pl.OpfSetpoints
    opf_round: int
    opf_margin: float


def _held(opf: pl.OpfSetpoints, margin_pu: float) -> bool:
    """Whether the OPF converged holding every bus ``margin_pu`` inside the band, rated."""
    return opf.converged and opf.inset_pu >= margin_pu and opf.branch_limits


def _opf_outcome(opf: pl.OpfSetpoints, margin_pu: float) -> str:
    """``converged, cost C``, with the band it held when not at ``margin_pu``."""
    if not opf.converged:
        return "did not converge"
    held = ""
    if opf.inset_pu < margin_pu:
        lo, hi = opf.band_pu
        held = f" holding every bus within [{lo:.4f}, {hi:.4f}] pu (not inside the margin)"
    if not opf.branch_limits:
        held += " without the case's branch ratings (not with them)"
    return f"converged{held}, cost {opf.cost:.1f}"


def shunts_phrase(n_capacitors: int, n_reactors: int) -> str:
    """``N capacitors``, and ``, M reactor(s)`` where there are any."""
    reactors = f", {n_reactors} reactor" + "s" * (n_reactors != 1) if n_reactors else ""
    return f"{n_capacitors} capacitors{reactors}"


def _description(spec: CaseSpec, n_bus: int) -> str:
    n_reac = sum(c.q_mvar < 0 for c in spec.capacitors)
    shunts = shunts_phrase(len(spec.capacitors) - n_reac, n_reac)
    return (
        f"pandapower {spec.base} ({n_bus} buses) with {shunts}, "
        f"{len(spec.oltcs)} OLTCs and {len(spec.batteries)} batteries placed by "
        "`gridresponder cases generate` (the procedure in gridresponder.casegen)."
    )


def _provenance(
    base: str,
    cfg: GenerateConfig,
    retired: tuple[int, ...],
    step1: str,
    nc: pl.NoControl,
    rounds: tuple[Round, ...],
    kept: int,
    check: tuple[int, ...],
    accepted: bool,
) -> str:
    lines = [
        f"pandapower.networks.{base}, augmented by `gridresponder cases generate --net {base}`.",
        f"Step 0: {len(retired)} buses whose units are dispatched at 0 MW retired"
        if retired
        else "Step 0: no units retired",
        step1,
        f"Step 2: no control on training days {list(nc.days)}: "
        f"{nc.violations_per_day:.2f} violation bus-hours a day, worst deficit "
        f"{float(nc.deficit_pu.max()):.3f} pu at day {nc.worst[0]} hour {nc.worst[1]}"
        + (  # step 3b's hour, only where it placed reactors (older specs stay as they were)
            f", highest voltage off the generators at day {nc.highest[0]} hour {nc.highest[1]}"
            if rounds[kept].n_reactors > len(rounds[kept].step3c.reactors)
            else ""
        )
        + (f"; {nc.diverged} hours did not converge." if nc.diverged else "."),
    ]
    for k, r in enumerate(rounds):
        s3c = r.step3c
        lines.append(
            f"Round {k + 1}: {shunts_phrase(r.n_capacitors, r.n_reactors)}"
            + (  # step 3c's evidence, only where it placed reactors (older specs unchanged)
                f" ({len(s3c.reactors)} by step 3c: the greedy search on the tune days left up "
                f"to {s3c.excess_pu:.5f} pu above the band, at day {s3c.probed[0]} hour "
                f"{s3c.probed[1]})"
                if s3c.reactors
                else ""
            )
            + f", margin {r.margin_pu:.3f} pu; greedy search {r.greedy_violations_per_day:.2f} "
            f"vs no control {r.no_control_violations_per_day:.2f} violation bus-hours a day "
            f"on training days {list(check)}."
        )
    if kept != len(rounds) - 1:  # only where no round passed (older specs stay as they were)
        lines.append(f"Kept: round {kept + 1}'s devices, the fewest greedy violations.")
    lines.append(
        "Accepted: the greedy search leaves at most "
        f"{cfg.accept_violations_per_day:g} bus-hours a day."
        if accepted
        else "NOT accepted: no round brought the greedy search within "
        f"{cfg.accept_violations_per_day:g} bus-hours a day."
    )
    return " ".join(lines)
