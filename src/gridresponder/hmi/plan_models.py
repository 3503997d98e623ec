"""Response and request models of the HMI's plan API: plans, their commands, decisions."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, StrictBool

from gridresponder.hmi.config import MAX_ID
from gridresponder.hmi.models import RunOut

#: Longest reason an operator may type (characters).
MAX_REASON = 2000
#: Most commands one decision may drop (a plan has at most one command per device).
MAX_DROP = 200


class EffectOut(BaseModel):
    """A predicted effect (power flow on the engine's model): before and after.

    ``None`` stands for a value the prediction could not give (a diverged power flow).
    """

    bus_numbers: list[int]
    vm_before: list[float | None] = Field(description="bus voltages now, pu")
    vm_after: list[float | None] = Field(description="bus voltages predicted after, pu")
    losses_before_mw: float | None
    losses_after_mw: float | None
    violations_before: int = Field(description="buses outside the band now")
    violations_after: int = Field(description="buses outside the band predicted after")


class CommandOut(BaseModel):
    """A command in the outbox (written before it was sent, its outcome after)."""

    id: int
    rec_id: int
    device: str
    value: float
    state: str = Field(description="intent (outcome unknown), delivered, lost or reconciled")
    delivered: bool = Field(description="the device holds the value (delivered or reconciled)")
    attempts: int = Field(description="times its frame was sent (2: re-sent after a crash)")
    resent: bool
    rtt_ms: float | None
    ts: float


class RecommendationOut(BaseModel):
    """One command of a plan: what, its effect alone, why, and what became of it."""

    id: int
    run_id: int
    plan_id: int
    hour: int
    device: str
    value: float
    description: str
    effect: EffectOut = Field(description="the predicted effect of this command alone")
    rid_role: str
    rid_words: str = Field(default="", description="the RID role in words")
    sensitivity: float
    fixes: str = Field(default="", description="what this command alone does, in words")
    status: str = Field(
        description="pending, approved, rejected, dropped, superseded, applied, failed or held"
    )
    operator: str | None
    decided_at: float | None
    reason: str
    created: float
    command: CommandOut | None = Field(default=None, description="the command sent, if any")


class PlanOut(BaseModel):
    """One hour's plan as a whole, with its commands and the decision on it."""

    id: int
    run_id: int
    hour: int
    status: str = Field(
        description="pending, approved, rejected, superseded, applied, check_failed or held"
    )
    current: bool = Field(description="the plan waiting for a decision")
    effect: EffectOut = Field(description="the predicted effect of the whole plan")
    check: str = Field(description="the last check's verdict, one line")
    note: str = Field(default="", description="the latest plan event's message")
    operator: str | None
    decided_at: float | None
    reason: str
    dropped: list[int] = Field(description="ids of the commands the operator dropped")
    created: float
    commands: list[RecommendationOut] = []


class PlansView(BaseModel):
    """A run's plans: the current one first, then the others newest first."""

    run: RunOut | None
    current_id: int | None = Field(default=None, description="the plan waiting for a decision")
    plans: list[PlanOut] = []
    check_failed: list[int] = Field(
        default=[],
        description="ids of the approved plans not sent (re-check failed) since the last applied",
    )

    @property
    def current(self) -> PlanOut | None:
        """The plan waiting for a decision (None if there is none)."""
        return self.plans[0] if self.plans and self.plans[0].current else None

    @property
    def failed(self) -> list[PlanOut]:
        """The plans of ``check_failed``, newest first."""
        return [p for p in self.plans if p.id in self.check_failed]


class RecommendationsView(BaseModel):
    """A run's recommendations (read only: decisions are per plan), pending first."""

    run: RunOut | None
    items: list[RecommendationOut] = []


RecId = Annotated[int, Field(ge=1, le=MAX_ID)]


class PlanDecisionIn(BaseModel):
    """An operator's decision on a whole plan.

    Approve it (less ``drop``) or reject it; a rejection or a drop needs a reason.
    """

    model_config = ConfigDict(extra="forbid")

    approve: StrictBool
    reason: str = Field(default="", max_length=MAX_REASON)
    drop: list[RecId] = Field(
        default=[], max_length=MAX_DROP, description="ids of commands to leave out of an approval"
    )
