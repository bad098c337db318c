"""Every parameter of one trial, as one frozen value: :class:`TrialSettings`.

Defaults follow PROTOCOL.md ("One trial") and the paper's code; the physics defaults come from
:class:`~graspbench_core.physics_world.PhysicsParams` and the thresholds from
:data:`~graspbench_core.tolerances.tol` (one place each). Units are in the field names (``_s``
seconds, ``_m`` metres, ``_deg`` degrees, ``_kg``, ``_n`` newtons). :func:`run_trial
<graspbench_core.trial.run_trial>` runs a trial with them; the experiment file's ``[trial]`` table
overrides them by name.

:func:`trial_settings_from` builds the settings an experiment file's ``[trial]`` table names:
``protocol = "published_code"`` starts from :func:`published_code_settings` (the published
code's trial: its settle times, lift, contact rule and object) and the table's other keys
override those.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Literal

from .physics_world import PhysicsParams
from .tolerances import tol

__all__ = [
    "PUBLISHED_OPEN_FACTOR",
    "PUBLISHED_OPEN_MIN_FRACTION",
    "PUBLISHED_SWEEP_OPEN_FRACTION",
    "TrialSettings",
    "published_code_settings",
    "reference_settings",
    "trial_settings_from",
]

PUBLISHED_OPEN_FACTOR = 1.1
"""``opening="published_code"``: the jaws open to this multiple of the grasp width..."""
PUBLISHED_OPEN_MIN_FRACTION = 0.1
"""... clamped to this fraction .. 1 of the gripper's maximum opening (the published code's
``min(1.0, max(0.1, 1.1 * width / max_width))``)."""
PUBLISHED_SWEEP_OPEN_FRACTION = 0.8
"""``opening="published_sweep"``: the fraction of the maximum opening the published code's
headless grasp sweep opens to (its parallel path rebuilds each grasp from its pose alone, so the
width is lost and ``SimulationConfig.gripper_opening_width = 0.8`` applies)."""


@dataclass(frozen=True)
class TrialSettings:
    """Every parameter of a trial (defaults: PROTOCOL.md and the paper's code)."""

    # the physics defaults live in one place: PhysicsParams
    time_step_s: float = PhysicsParams.time_step_s
    """Physics time step."""
    solver_iterations: int = PhysicsParams.solver_iterations
    """PyBullet solver iterations per step."""
    object_friction: float = PhysicsParams.object_friction
    """Lateral friction coefficient of the object (the gripper's links have 1.0)."""
    object_mass_kg: float = PhysicsParams.object_mass_kg
    """Mass of the object."""
    gravity_m_s2: float = -9.81
    """Gravity along world z, switched on for the lift."""
    approach_distance_m: float = 0.10
    """Pre-grasp pose: the target backed off this far along ``-z_g``."""
    approach_check_step_m: float = 0.005
    """Spacing of the kinematic collision checks along the approach."""
    open_margin_m: float = 0.01
    """The jaws open to the grasp width plus this margin (clamped to the gripper's range)."""
    opening: Literal["grasp_width", "full", "published_code", "published_sweep"] = "grasp_width"
    """How far the jaws open before the approach: ``grasp_width`` (PROTOCOL.md: the grasp width
    plus ``open_margin_m``), ``full`` (the gripper's whole range, as the published code's
    benchmark stage does) or ``published_code`` (:data:`PUBLISHED_OPEN_FACTOR` x the grasp width,
    clamped to :data:`PUBLISHED_OPEN_MIN_FRACTION` .. 1 of the whole range, as its grasp-library
    stage's code says) or ``published_sweep`` (:data:`PUBLISHED_SWEEP_OPEN_FRACTION` of the
    range, what its headless sweep does: the width does not reach the trial there)."""
    contact_fingers: int = 2
    """Fingers that must touch the object for contact after closing and for a held object at the
    end (PROTOCOL.md: two; the published code's grasp-library stage: one touching link)."""
    success_rule: Literal["lifted", "held_still"] = "lifted"
    """``lifted`` (the paper: the object is still held by two fingers after the lift and the
    hold, however much it turned or shifted in the hand; the motion is recorded) or
    ``held_still`` (also ``slipped`` when it moved more than ``slip_translation_m`` or turned more
    than ``slip_rotation_deg`` in the hand since closing)."""
    settle_before_close_s: float = 0.1
    close_time_s: float = 2.0
    """Closing time limit (the reference closes this long)."""
    settle_after_close_s: float = 0.2
    gravity_settle_s: float = 0.3
    lift_height_m: float = 0.15
    lift_speed_m_s: float = 0.2
    hold_time_s: float = 0.5
    stall_window_s: float = 0.05
    """Fast protocol: the fingers have stalled when the driver moved less than
    ``stall_speed_fraction`` of its speed over this window."""
    hold_rest_s: float = 0.025
    """Fast protocol: the window of the at-rest test (two consecutive windows of mean poses)."""
    lost_check_every_steps: int = 3
    """Fast protocol: how often (steps) the lift and hold look for a lost object."""
    early_drop: Literal["clear_of_gripper", "fewer_than_two_fingers"] = "clear_of_gripper"
    """Fast protocol: what ends the lift or the hold early as ``slipped``: no part of the
    gripper within ``dropped_clearance_m`` of the object (default: lost for good), or fewer
    than two fingers touching it (the earlier rule: a three-finger hand whose object slides
    and is held again by the end was called ``slipped`` where the reference, judged only at
    the end, says ``success``)."""
    dropped_clearance_m: float = tol.dropped_clearance_m
    """Fast protocol, ``early_drop="clear_of_gripper"``: see
    :attr:`~graspbench_core.tolerances.Tolerances.dropped_clearance_m`."""
    record_rate_hz: float = 60.0
    """Sampling rate of recordings (every phase change and the end add one sample each)."""
    protocol: Literal["fast", "reference", "published_code"] = "fast"
    """``fast`` (the early stops of :mod:`~graspbench_core.trial`), ``reference`` (fixed
    durations) or ``published_code`` (the published code's trial: spawned at the grasp pose, no
    approach, the collision judged after the first settle, contact checked after closing, after
    the gravity settle and at the end; fixed durations). Set in an experiment file, it also
    brings that code's settings (:func:`published_code_settings`)."""
    early_lift_end: bool = True
    """Fast protocol: end the lift and the hold as soon as the object rests in the hand (a
    success is then decided a millimetre or two into the lift). ``False`` keeps the fast close
    but runs the whole lift and hold: the inspector's replays, which should show the lift."""
    # The trial's judgement thresholds. Their defaults live in graspbench_core.tolerances (one
    # place); they are settings here so that a run can override them and the per-row
    # settings hash records them.
    contact_distance_m: float = tol.contact_distance_m
    """Closer than this counts as touching."""
    penetration_depth_m: float = tol.penetration_depth_m
    """Deeper gripper-object penetration on the approach -> ``collision``."""
    far_from_object_m: float = tol.far_from_object_m
    """A gripper at the target with no part within this of the object closes on nothing:
    ``no_contact`` at once, without simulating the close (the paper: "typically caused by a large
    translation error")."""
    slip_translation_m: float = tol.slip_translation_m
    """``success_rule="held_still"``: object moved more than this in the gripper since closing
    -> ``slipped``."""
    slip_rotation_deg: float = tol.slip_rotation_deg
    """``success_rule="held_still"``: object turned more than this in the gripper since closing
    -> ``slipped``."""
    explode_speed_m_s: float = tol.explode_speed_m_s
    """Object faster than this -> ``error`` (physics blow-up)."""
    rest_speed_m_s: float = tol.rest_speed_m_s
    """Fast protocol: mean-pose drift below this counts as at rest."""
    rest_turn_rate_rad_s: float = tol.rest_turn_rate_rad_s
    """Fast protocol: mean-orientation turn rate below this counts as at rest."""
    stall_speed_fraction: float = tol.stall_speed_fraction
    """Fast protocol: the fingers stalled when the driver moved less than this fraction of its
    closing speed over ``stall_window_s``."""
    robust_shift_m: float = tol.robust_shift_m
    """Library stage, knife-edge check: each success is run again shifted this far along its
    closing axis (0: not); not a parameter of one trial, but it changes the stored ``robust``
    column, so the settings hash records it."""
    robust_turn_deg: float = tol.robust_turn_deg
    """Library stage, knife-edge check: ... and turned this far about its approach axis (0: not).
    """
    near_query: Literal["staged", "single"] = "staged"
    """How the trial asks whether the gripper at the target is within ``far_from_object_m`` of
    the object, and how near: ``staged`` (within 1 cm, then 5 cm, then ``far_from_object_m``,
    stopping at the first answer) or ``single`` (one query at ``far_from_object_m``, the earlier
    way). Same answer, same trial (``tests/test_trial.py``); staged is cheaper."""

    def __post_init__(self) -> None:
        for name in (
            "time_step_s",
            "approach_check_step_m",
            "close_time_s",
            "lift_speed_m_s",
            "record_rate_hz",
            "object_mass_kg",
            "stall_window_s",
            "hold_rest_s",
            "contact_distance_m",
            "penetration_depth_m",
            "far_from_object_m",
            "slip_translation_m",
            "slip_rotation_deg",
            "explode_speed_m_s",
            "rest_speed_m_s",
            "rest_turn_rate_rad_s",
            "stall_speed_fraction",
            "dropped_clearance_m",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"TrialSettings.{name}: expected a positive number, got {v!r}")
        for name in (
            "approach_distance_m",
            "open_margin_m",
            "settle_before_close_s",
            "settle_after_close_s",
            "gravity_settle_s",
            "lift_height_m",
            "hold_time_s",
            "robust_shift_m",
            "robust_turn_deg",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"TrialSettings.{name}: expected a number >= 0, got {v!r}")
        for name in ("solver_iterations", "lost_check_every_steps", "contact_fingers"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"TrialSettings.{name}: expected an integer >= 1, got {v!r}")
        if self.contact_fingers > 2:
            raise ValueError(
                "TrialSettings.contact_fingers: expected 1 or 2 (every gripper has at least two "
                f"fingers; more would fail every two-finger grasp), got {self.contact_fingers!r}"
            )
        if not (math.isfinite(self.gravity_m_s2) and self.gravity_m_s2 < 0):
            raise ValueError(
                "TrialSettings.gravity_m_s2: expected a negative number (gravity along -z, "
                f"down: -9.81 on Earth), got {self.gravity_m_s2!r}"
            )
        lo, hi = tol.min_time_step_s, tol.max_time_step_s
        if not lo <= self.time_step_s <= hi:
            raise ValueError(
                f"TrialSettings.time_step_s: expected a physics step of {lo:g} to {hi:g} s "
                f"(PyBullet's default 1/240 s), got {self.time_step_s!r}"
            )
        if self.dropped_clearance_m < self.contact_distance_m:
            raise ValueError(
                f"TrialSettings.dropped_clearance_m: expected at least contact_distance_m "
                f"({self.contact_distance_m:g} m; an object a finger touches is not clear of the "
                f"gripper), got {self.dropped_clearance_m!r}"
            )
        if self.object_friction < 0 or not math.isfinite(self.object_friction):
            raise ValueError(
                f"TrialSettings.object_friction: expected >= 0, got {self.object_friction!r}"
            )
        for name, allowed in (
            ("protocol", ("fast", "reference", "published_code")),
            ("opening", ("grasp_width", "full", "published_code", "published_sweep")),
            ("success_rule", ("lifted", "held_still")),
            ("near_query", ("staged", "single")),
            ("early_drop", ("clear_of_gripper", "fewer_than_two_fingers")),
        ):
            v = getattr(self, name)
            if v not in allowed:
                raise ValueError(
                    f"TrialSettings.{name}: expected one of {', '.join(map(repr, allowed))}, "
                    f"got {v!r}"
                )

    @property
    def physics(self) -> PhysicsParams:
        return PhysicsParams(
            time_step_s=self.time_step_s,
            solver_iterations=self.solver_iterations,
            object_mass_kg=self.object_mass_kg,
            object_friction=self.object_friction,
        )

    def steps(self, seconds: float) -> int:
        return round(seconds / self.time_step_s)

    @property
    def max_sim_time_s(self) -> float:
        """The longest a trial can simulate: every phase at its full length (the reference's
        length; a fast trial is shorter)."""
        return (
            self.settle_before_close_s
            + self.close_time_s
            + self.settle_after_close_s
            + self.gravity_settle_s
            + self.lift_height_m / self.lift_speed_m_s
            + self.hold_time_s
        )

    @property
    def max_steps(self) -> int:
        """The physics steps of :attr:`max_sim_time_s`, phase by phase as the trial counts
        them (what a full-length trial that ends with the hold simulates)."""
        return (
            self.steps(self.settle_before_close_s)
            + self.steps(self.close_time_s)
            + self.steps(self.settle_after_close_s)
            + self.steps(self.gravity_settle_s)
            + max(1, self.steps(self.lift_height_m / self.lift_speed_m_s))
            + self.steps(self.hold_time_s)
        )


def reference_settings(settings: TrialSettings | None = None) -> TrialSettings:
    """The same settings with the full-length reference protocol."""
    return replace(settings or TrialSettings(), protocol="reference")


PUBLISHED_LIFT_TIME_S = 0.19 / 0.3
"""The published code's 0.1 m lift: a trapezoidal profile at 0.3 m/s with 1 m/s^2, which takes
(0.1 + 0.3^2 / 1) / 0.3 s."""


def published_code_settings() -> TrialSettings:
    """The trial of the published code's grasp-library stage (``VarunBurde/perceptpick``,
    ``perceptpick/sim/controller.py``, ``execute_grasp_with_gravity_control`` with
    ``perceptpick/configs.py``'s ``SimulationConfig``), which its gripper ranking is built on.

    Point by point (the published code -> the setting):

    - the gripper is spawned at the grasp pose, no approach -> ``protocol="published_code"``,
      ``approach_distance_m=0``;
    - the jaws open to ``min(1, max(0.1, 1.1 * width / max_width))`` of their range ->
      ``opening="published_code"`` (applied to the opening width; the published code applies the
      fraction to the driver joint, the same for a prismatic gripper);
    - 0.1 s settle without gravity, then the collision check (closest points deeper than 1 mm)
      -> ``settle_before_close_s=0.1``, ``penetration_depth_m=0.001``;
    - the close, 2 s under velocity control, then 0.2 s -> ``close_time_s=2``,
      ``settle_after_close_s=0.2``;
    - contact: one finger (any of its links) touching -> ``contact_fingers=1``;
    - gravity on, 0.3 s settle -> ``gravity_settle_s=0.3``;
    - lift 0.1 m (trapezoidal, 0.633 s planned) and no hold beyond the last waypoint (1/20 s)
      -> ``lift_height_m=0.1``, ``lift_speed_m_s`` = 0.1 m / 0.633 s, ``hold_time_s=0.05``;
    - the object: 0.1 kg, lateral friction 0.5 -> ``object_mass_kg=0.1``, ``object_friction=0.5``;
    - 1/240 s steps, 100 solver iterations (the defaults already).

    Its headless sweep (the default run that ranks the grippers) loses the width on the way to
    the trial and opens to 0.8 of the range instead: ``opening="published_sweep"`` on top of
    these. Kept as graspbench does it: the lift's smoothstep profile (same height and duration), the
    contact test (within ``contact_distance_m`` instead of the last step's contact points), the
    gripper links' friction, the gripper models. Its benchmark stage differs again (jaws fully
    open, two fingers, a 0.3 m lift): ``opening="full"``, ``contact_fingers=2``,
    ``lift_height_m=0.3`` on top of these.
    """
    return TrialSettings(
        protocol="published_code",
        approach_distance_m=0.0,
        opening="published_code",
        settle_before_close_s=0.1,
        penetration_depth_m=0.001,
        close_time_s=2.0,
        settle_after_close_s=0.2,
        contact_fingers=1,
        gravity_settle_s=0.3,
        lift_height_m=0.1,
        lift_speed_m_s=0.1 / PUBLISHED_LIFT_TIME_S,
        hold_time_s=0.05,
        object_mass_kg=0.1,
        object_friction=0.5,
    )


def trial_settings_from(overrides: Mapping[str, object]) -> TrialSettings:
    """The settings an experiment file's ``[trial]`` table names: the defaults (or, with
    ``protocol = "published_code"``, :func:`published_code_settings`) with ``overrides`` on top.
    A bad value raises ``ValueError`` naming its field; an unknown name ``TypeError``."""
    base = published_code_settings() if overrides.get("protocol") == "published_code" else None
    if base is None:
        return TrialSettings(**overrides)  # type: ignore[arg-type]
    return replace(base, **overrides)  # type: ignore[arg-type]
