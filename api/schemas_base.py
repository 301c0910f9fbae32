"""What the REST API's request and response models share: their base classes (inputs refuse
unknown fields and non-finite numbers; outputs allow both), the policy and state names and the
service's request limits."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict

#: Scheduling policies of ``planner.schedule.plan``.
POLICIES = ("hlf", "optimal", "given", "worst")
Policy = Literal["hlf", "optimal", "given", "worst"]
ExecutionState = Literal["running", "done", "held", "aborted", "failed"]
MissionFormat = Literal["qgc-plan", "qgc-wpl"]

#: Most tasks one plan request may hold.
MAX_TASKS = 64
#: Most tasks for the exhaustive policies (``optimal``, ``worst``) in one request: their exact
#: search grows as 2^n. Issue 4 asks for ≥ 12 tasks within a second; measured on the default
#: table with sorties on a quiet 2-core machine: 12 tasks 0.17–0.64 s, 14 tasks ≈ 0.6 s quiet
#: but 1.4–2.7 s under load. Assumption of the service, not a planner limit.
MAX_EXACT_POLICY_TASKS = 12
_ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.:-]{0,63}$"


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, populate_by_name=True)


class _Out(BaseModel):
    model_config = ConfigDict(extra="allow", allow_inf_nan=True)
