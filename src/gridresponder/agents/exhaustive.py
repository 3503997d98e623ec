"""The ``exhaustive-local`` yardstick.

Each hour, every joint setting in a :class:`Neighbourhood` of a centre (the current
settings), the one of best one-hour reward kept: a myopic optimum, exact over that
neighbourhood. Devices under DoS this hour (:meth:`VoltVarEnv.unreachable_now`) are held.

* Joint search (when the neighbourhood has at most ``max_joint`` settings; default on
  ``wscc9``): taps within ±3 steps of their current position (clipped to the limits),
  every capacitor pattern, 9 battery levels of the 33 (0, 4, ..., 32: full charge to
  full discharge, idle included) plus the current level; and (``full_moves``) every
  single-device move over the device's whole range (the moves of ``greedy``'s
  coordinate search: a tap may jump further than 3 steps). ``wscc9``: 7³·2²·(9 or 10)
  + 130 ≈ 12,500–13,900 settings.
* Block search (larger cases, e.g. ``ieee24``: 10 capacitors, 5 OLTCs, 4 batteries):
  blocks searched in turn, each re-centred on the best setting so far, for ``rounds``
  rounds (default 2; stops early when a round improves nothing): (s) (``full_moves``)
  every single-device move over its whole range; (a) capacitors within Hamming
  distance 2 of the incumbent × taps within ±1 step, jointly, batteries at the
  incumbent; (b) every battery on 5 levels (0, 8, 16, 24, 32) plus its incumbent level,
  jointly, capacitors and taps at the incumbent. On ``ieee24``: (s) 299, (a)
  56 · 3⁵ = 13,608, (b) 5⁴–6⁴ = 625–1,296 settings: at most ~30,400 per hour.
* ``starts``: centres of the search, among ``"current"`` (default), ``"neutral"`` (the
  ``noop`` action), ``"rule"`` and ``"greedy"`` (those baselines' actions this hour);
  the best over all centres is kept. Held devices stay at their current setting in
  every centre. With ``"current"`` among the starts the choice is never worse (in the
  predicted reward) than holding every device.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from gridresponder.agents.baselines import (
    GreedyPolicy,
    NoOpPolicy,
    RulePolicy,
    to_env_action,
)
from gridresponder.agents.search_space import (
    BLOCKS,
    JOINT,
    Neighbourhood,
    discrete_action,
    env_actions,
    hold_discrete,
    product_rows,
)
from gridresponder.env.candidates import CandidateOutcomes
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError

START_NAMES = ("current", "neutral", "rule", "greedy")
_I64 = npt.NDArray[np.int64]
_F64 = npt.NDArray[np.float64]
_EPS = 1e-12


class ExhaustiveLocalPolicy:
    """Best one-hour reward over a neighbourhood of the current settings (module docstring).

    Args:
        neighbourhood: the joint neighbourhood (default :data:`JOINT`).
        max_joint: the most settings of a joint search; a larger joint neighbourhood
            switches to the block search over ``blocks``.
        blocks: the block search's neighbourhood (default :data:`BLOCKS`).
        rounds: most rounds of the block search.
        starts: search centres, a subset of :data:`START_NAMES`.
        full_moves: add every single-device move over the device's whole range (greedy's
            moves: a tap may jump, not only step within the radius).

    Attributes:
        n_evals: candidates scored so far.
        last_reward: the predicted reward of the last action chosen.
    """

    name = "exhaustive-local"

    def __init__(
        self,
        neighbourhood: Neighbourhood | None = None,
        *,
        max_joint: int = 20_000,
        blocks: Neighbourhood | None = None,
        rounds: int = 2,
        starts: Sequence[str] = ("current",),
        full_moves: bool = True,
    ) -> None:
        bad = [s for s in starts if s not in START_NAMES]
        if bad or not starts:
            msg = f"starts must be a non-empty subset of {START_NAMES}, got {tuple(starts)}"
            raise InputError(msg)
        if max_joint < 1 or rounds < 1:
            msg = "ExhaustiveLocalPolicy needs max_joint >= 1 and rounds >= 1"
            raise InputError(msg)
        self.neighbourhood = neighbourhood or JOINT
        self.blocks = blocks or BLOCKS
        self.max_joint = max_joint
        self.rounds = rounds
        self.starts = tuple(dict.fromkeys(starts))
        self.full_moves = full_moves
        self.n_evals = 0
        self.last_reward = math.nan
        self._rule = RulePolicy()
        self._greedy = GreedyPolicy()

    def reset(self, env: VoltVarEnv) -> None:  # noqa: D102
        self._greedy.reset(env)

    # -- the neighbourhoods ----------------------------------------------------------------
    def factors(
        self,
        env: VoltVarEnv,
        centre: _I64,
        free: Sequence[int],
        nb: Neighbourhood,
        kinds: Sequence[str] = ("cap", "tap", "bat"),
    ) -> list[tuple[list[int], _I64]]:
        """The factors of ``nb`` around ``centre`` over the devices ``free`` (see :func:`_product`).

        ``kinds`` names the device kinds that vary (the others keep the centre's setting).
        Order, slowest-varying first: capacitors, batteries, taps.
        """
        lay = env.discrete_layout
        nc, no = lay.n_cap, lay.n_oltc
        nvec = lay.choices
        fs: list[tuple[list[int], _I64]] = []
        want = set(kinds)
        caps = [k for k in free if k < nc]
        if "cap" in want and caps:
            fs.append(nb.cap_factor(caps, centre))
        if "bat" in want:
            for k in (k for k in free if k >= nc + no):
                fs.append(([k], np.array(nb.battery_values(int(centre[k])))[:, None]))
        if "tap" in want:
            for k in (k for k in free if nc <= k < nc + no):
                fs.append(([k], np.array(nb.tap_values(int(centre[k]), nvec[k]))[:, None]))
        return fs

    def joint_size(self, env: VoltVarEnv, centre: _I64, free: Sequence[int]) -> int:
        """Settings in the joint neighbourhood of ``centre``."""
        return math.prod(len(v) for _, v in self.factors(env, centre, free, self.neighbourhood))

    # -- the search ------------------------------------------------------------------------
    def _score(self, env: VoltVarEnv, cands: _I64) -> _F64:
        out: CandidateOutcomes = env.simulate_many(env_actions(env, cands))
        self.n_evals += len(cands)
        r = out.reward
        return np.where(np.isfinite(r), r, -np.inf)

    def single_moves(self, env: VoltVarEnv, centre: _I64, free: Sequence[int]) -> _I64:
        """``centre`` with one free device changed, to any of its settings (greedy's moves)."""
        nvec = env.discrete_layout.choices
        rows = [centre.copy()]
        for k in free:
            for v in range(nvec[k]):
                if v != centre[k]:
                    r = centre.copy()
                    r[k] = v
                    rows.append(r)
        return np.array(rows, dtype=np.int64)

    def search(self, env: VoltVarEnv, centre: _I64, free: Sequence[int]) -> tuple[_I64, float]:
        """The best setting around ``centre`` and its predicted reward (free devices vary)."""
        if self.joint_size(env, centre, free) <= self.max_joint:
            cands = product_rows(centre, self.factors(env, centre, free, self.neighbourhood))
            if self.full_moves:
                cands = np.vstack([cands, self.single_moves(env, centre, free)[1:]])
            r = self._score(env, cands)
            i = int(np.argmax(r))
            return cands[i].copy(), float(r[i])
        best = centre.copy()
        best_r = float(self._score(env, best[None])[0])
        blocks: list[tuple[str, ...]] = [("cap", "tap"), ("bat",)]
        if self.full_moves:
            blocks.insert(0, ("single",))
        for _ in range(self.rounds):
            improved = False
            for kinds in blocks:
                if kinds == ("single",):
                    cands = self.single_moves(env, best, free)
                else:
                    cands = product_rows(best, self.factors(env, best, free, self.blocks, kinds))
                if len(cands) <= 1:
                    continue
                r = self._score(env, cands)
                i = int(np.argmax(r))
                if r[i] > best_r + _EPS:
                    best, best_r, improved = cands[i].copy(), float(r[i]), True
            if not improved:
                break
        return best, best_r

    def centres(
        self, obs: npt.NDArray[np.float32], env: VoltVarEnv, hold: _I64, down: Sequence[int]
    ) -> list[_I64]:
        """The search centres of :attr:`starts` this hour (held devices at ``hold``)."""
        out: list[_I64] = []
        for s in self.starts:
            if s == "current":
                c = hold.copy()
            elif s == "neutral":
                c = discrete_action(env, NoOpPolicy().act(obs, env))
            elif s == "rule":
                c = discrete_action(env, self._rule.act(obs, env))
            else:
                c = discrete_action(env, self._greedy.act(obs, env))
            c[list(down)] = hold[list(down)]
            if not any(np.array_equal(c, o) for o in out):
                out.append(c)
        return out

    def act(self, obs: npt.NDArray[np.float32], env: VoltVarEnv) -> npt.NDArray[Any]:  # noqa: D102
        hold = hold_discrete(env)
        down = sorted(env.case.devices.position(n) for n in env.unreachable_now())
        free = [k for k in range(len(hold)) if k not in down]
        best, best_r = hold, -math.inf
        for c in self.centres(obs, env, hold, down):
            a, r = self.search(env, c, free)
            if r > best_r:
                best, best_r = a, r
        self.last_reward = best_r
        return to_env_action(env, best)
