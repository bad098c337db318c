"""The names the protocol uses, defined once: outcomes, phases, stages, conditions, and the
colour of each outcome. The trial, the results schema, the figures and the inspector import them
from here.
"""

from __future__ import annotations

from typing import Literal

__all__ = [
    "CONDITIONS",
    "OUTCOMES",
    "OUTCOME_COLORS",
    "PHASES",
    "STAGES",
    "TRIAL_OUTCOMES",
    "Condition",
    "Phase",
    "RowOutcome",
    "Stage",
    "TrialOutcomeName",
    "condition_of",
    "planned_on",
]

TrialOutcomeName = Literal["success", "slipped", "no_contact", "collision", "error"]
"""What a simulated trial can end in."""
TRIAL_OUTCOMES: tuple[str, ...] = ("success", "slipped", "no_contact", "collision", "error")
"""The values of :data:`TrialOutcomeName`, in the order figures stack them."""

RowOutcome = Literal["success", "slipped", "no_contact", "collision", "error", "missed"]
"""A results row's outcome: a trial's, or ``missed`` (an est row of an instance the estimator
did not detect: no trial was run)."""
OUTCOMES: tuple[str, ...] = (*TRIAL_OUTCOMES, "missed")
"""The values of :data:`RowOutcome`, in the order figures stack them."""

Phase = Literal["spawn", "approach", "close", "lift", "hold"]
"""A trial's phases."""
PHASES: tuple[str, ...] = ("spawn", "approach", "close", "lift", "hold")
"""Trial phases in protocol order."""

Stage = Literal["library", "library_on_gt", "gt", "est"]
"""Where a trial belongs."""
STAGES: tuple[str, ...] = ("library", "library_on_gt", "gt", "est")
"""The grasp library, a reconstruction's candidates on the GT object, execution at the true
pose, at the estimated pose."""

Condition = Literal["gt->gt", "gt->recon", "recon->recon"]
"""Which mesh serves which purpose (``planned on -> pose estimated against``)."""
CONDITIONS: tuple[str, ...] = ("gt->gt", "gt->recon", "recon->recon")
"""The values of :data:`Condition` (PROTOCOL.md, "Conditions")."""


def condition_of(plan_mesh: str, est_mesh: str) -> Condition:
    """The condition of a grasp library planned on mesh source ``plan_mesh`` and a pose
    estimated against ``est_mesh`` (``"gt"`` or a reconstruction's name)."""
    if plan_mesh == "gt":
        return "gt->gt" if est_mesh == "gt" else "gt->recon"
    return "recon->recon"


def planned_on(condition: str, est_mesh: str) -> str:
    """The mesh source a condition's grasps are planned on, for a pose estimated against
    ``est_mesh``: the reconstruction itself for ``recon->recon``, the GT mesh otherwise (the
    inverse of :func:`condition_of`)."""
    return est_mesh if condition == "recon->recon" else "gt"


OUTCOME_COLORS: dict[str, str] = {
    "success": "#2ca02c",
    "slipped": "#ff7f0e",
    "no_contact": "#7f7f7f",
    "collision": "#d62728",
    "error": "#7b2cbf",
    "missed": "#000000",
}
"""One colour per outcome, shared by every figure and the inspector."""
