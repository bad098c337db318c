"""What a live trial did, in numbers from its own frames: the outcome panel's explanation.

:func:`trial_story` reads the streamed :class:`~graspbench_core.trial_recording.TrialFrame`
list (object pose and gripper-object contacts per frame) and the trial's result: how far the
physical object moved and turned in the world during each phase, which gripper part touched it
first and when, and for a collision the penetrating part and depth (marked in 3D by the
session).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .tolerances import tol
from .trial_recording import TrialFrame

__all__ = [
    "PhaseMotion",
    "TrialStory",
    "phase_motions",
    "story_markdown",
    "story_reason",
    "trial_story",
]


@dataclass(frozen=True)
class PhaseMotion:
    """The physical object's motion in the world over one phase."""

    phase: str
    first_frame: int
    last_frame: int
    moved_mm: float
    """Translation of the object origin over the phase (mm): from its first frame to the first
    frame of the next phase (to its own last frame for the last phase)."""
    turned_deg: float
    """Rotation of the object over the same span (deg)."""


@dataclass(frozen=True)
class TrialStory:
    """The numbers the outcome panel states."""

    phases: tuple[PhaseMotion, ...]
    first_touch: tuple[str, float, str] | None
    """``(gripper part, t_s, phase)`` of the first contact, None when nothing touched."""
    penetration: tuple[str, tuple[float, float, float], float] | None
    """A collision's ``(gripper part, point in the world (m), depth (m))``."""
    fingers_at_end: int
    slip_mm: float
    slip_deg: float


def _turn_deg(R_a: NDArray[np.float64], R_b: NDArray[np.float64]) -> float:
    c = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return math.degrees(math.acos(float(np.clip(c, -1.0, 1.0))))


def phase_motions(frames: Sequence[TrialFrame]) -> tuple[PhaseMotion, ...]:
    """The object's world motion per phase, each phase from its first frame to the first frame
    of the next (so the phases add up to the whole trial)."""
    out: list[PhaseMotion] = []
    starts = [i for i, f in enumerate(frames) if i == 0 or f.phase != frames[i - 1].phase]
    for k, i in enumerate(starts):
        last = k + 1 == len(starts)
        j = len(frames) - 1 if last else starts[k + 1]
        a, b = frames[i].T_w2o, frames[j].T_w2o
        out.append(
            PhaseMotion(
                phase=frames[i].phase,
                first_frame=i,
                last_frame=j if last else j - 1,
                moved_mm=float(np.linalg.norm(b[:3, 3] - a[:3, 3]) * 1e3),
                turned_deg=_turn_deg(a[:3, :3], b[:3, :3]),
            )
        )
    return tuple(out)


def trial_story(frames: Sequence[TrialFrame], result: Any) -> TrialStory:
    """The story of a trial from its frames and its :class:`~graspbench_core.trial.TrialResult`
    (``result`` None: an error without a result)."""
    first = next(
        ((f.contacts[0][0], f.t_s, f.phase) for f in frames if f.contacts),
        None,
    )
    disp = getattr(result, "displacement_m", float("nan"))
    return TrialStory(
        phases=phase_motions(frames) if frames else (),
        first_touch=first,
        penetration=getattr(result, "penetration", None),
        fingers_at_end=int(getattr(result, "n_fingers_in_contact", 0)),
        slip_mm=float(disp) * 1e3 if disp is not None else float("nan"),
        slip_deg=float(getattr(result, "rotation_deg", float("nan")) or float("nan")),
    )


def story_markdown(story: TrialStory) -> str:
    """The outcome panel's "what happened" block."""
    lines = ["**What happened** (object at its true pose, world frame)", ""]
    if story.first_touch is None and story.penetration is not None:
        lines.append(
            f"- first touch: **{story.penetration[0]}**, in the approach check (the kinematic "
            "sweep stopped there: no physics step ran)"
        )
    elif story.first_touch is None:
        lines.append("- nothing of the gripper touched the object")
    else:
        part, t_s, phase = story.first_touch
        lines.append(f"- first touch: **{part}** at t = {t_s:.2f} s ({phase})")
    if story.penetration is not None:
        part, _, depth_m = story.penetration
        lines.append(
            f"- penetrating: **{part}**, {depth_m * 1e3:.1f} mm deep (magenta point in the view)"
        )
    lines.append(f"- fingers touching at the end: {story.fingers_at_end}")
    if math.isfinite(story.slip_mm):
        lines.append(
            f"- in the hand since closing: moved {story.slip_mm:.1f} mm, turned "
            f"{story.slip_deg:.1f} deg"
        )
    if story.phases:
        lines += ["", "| phase | frames | object moved | turned |", "|---|---|---|---|"]
        lines += [
            f"| {p.phase} | {p.first_frame + 1}–{p.last_frame + 1} | {p.moved_mm:.1f} mm | "
            f"{p.turned_deg:.1f} deg |"
            for p in story.phases
        ]
    return "\n".join(lines)


def _fingers(n: int) -> str:
    return f"{n} finger{'' if n == 1 else 's'}"


def story_reason(story: TrialStory, outcome: str) -> str:
    """The outcome label's reason, in the words of the story it stands beside (the outcome is
    the paper's; the reason carries the nuance): a ``no_contact`` whose object a finger pushed
    away says so, with who touched when and how far the object went."""
    close = next((p for p in story.phases if p.phase == "close"), None)
    moved_mm = close.moved_mm if close is not None else float("nan")
    n = story.fingers_at_end
    touch = story.first_touch
    if outcome == "no_contact":
        pushed = math.isfinite(moved_mm) and moved_mm > tol.pushed_away_m * 1e3
        turned = f" and turned {close.turned_deg:.0f} deg" if close is not None else ""
        held = f"{_fingers(n)} hold it after the close (two needed)"
        if touch is None and pushed:  # touched between two recorded frames
            return f"pushed away: the object moved {moved_mm:.0f} mm{turned} while closing; {held}"
        if touch is None:
            return "nothing touched the object: the fingers closed on air"
        part, t_s, _ = touch
        if pushed:
            return (
                f"pushed away: {part} touched at {t_s:.2f} s, the object moved {moved_mm:.0f} "
                f"mm{turned} while closing; {held}"
            )
        return (
            f"touched, not grasped: {part} touched at {t_s:.2f} s; {_fingers(n)} on the object "
            "after the close (two needed)"
        )
    if outcome == "collision":
        if story.penetration is not None:
            part, _, depth_m = story.penetration
            return f"collision: {part} {depth_m * 1e3:.1f} mm inside the object on the approach"
        return "collision: the gripper would pass through the object on the approach"
    if outcome == "slipped":
        lost = next((p.phase for p in story.phases if p.phase in ("lift", "hold")), "lift")
        return f"dropped: {_fingers(n)} on the object at the end of the {lost}" + (
            f" (it moved {story.slip_mm:.0f} mm in the hand)"
            if math.isfinite(story.slip_mm)
            else ""
        )
    if outcome == "success":
        return f"held: {_fingers(n)} on the object after the lift" + (
            f"; it moved {story.slip_mm:.1f} mm, turned {story.slip_deg:.1f} deg in the hand"
            if math.isfinite(story.slip_mm)
            else ""
        )
    return ""
