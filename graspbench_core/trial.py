"""One physics trial of one grasp: the single definition every stage, the batch runner and the
web app call (``../shared/docs/PROTOCOL.md``, "One trial").

Inputs: a gripper, the physical object mesh at its **true** world pose ``T_w2o``, the target TCP
pose ``T_w2g`` (for an estimated-pose run: ``T_w2o_est @ T_o2g``, executed on the object at its
true pose), the grasp width and a :class:`TrialSettings` value.

Phases, in protocol order (:data:`~graspbench_core.vocabulary.PHASES`):

``spawn``
    Object at ``T_w2o`` (gravity off: it floats). Gripper open to ``width + open_margin_m``
    (``opening="grasp_width"``) or fully (``opening="full"``), clamped to its range, at the
    pre-grasp pose ``T_w2g`` backed off ``approach_distance_m``
    along its approach axis ``-z_g``. Non-finite or non-rigid inputs -> ``error``.
``approach``
    Kinematic swept check: the gripper is placed at poses every ``approach_check_step_m`` from the
    pre-grasp pose to the target and ``getClosestPoints`` measures the penetration; deeper than
    ``penetration_depth_m`` -> ``collision``, naming the link and the depth (no stepping:
    stepping would nudge the floating object). Candidates are not collision-filtered
    (PROTOCOL.md), so a gripper body inside the object ends here, cheaply. No part of the gripper
    within ``far_from_object_m`` of the object at the target -> ``no_contact`` at once (an
    estimate that far off closes on nothing). The gripper then stands at the target;
    ``settle_before_close_s`` of simulation follows (the reference also detects collisions
    during it).
``close``
    The driver closes under velocity control (the spec's speed and force), followers slaved every
    step, gravity still off, until the fingers stall or ``close_time_s``. Fewer than two fingers
    within ``contact_distance_m`` of the object -> ``no_contact`` (the reason says how far the
    close pushed and turned the object). ``settle_after_close_s``.
``lift``
    Gravity on (``gravity_m_s2`` along world z), ``gravity_settle_s``, then the mount lifts the
    gripper ``lift_height_m`` in ``lift_height_m / lift_speed_m_s`` seconds along a smoothstep
    profile (no velocity jumps: fewer chaotic transients).
``hold``
    ``hold_time_s`` at the top. The object lost (fewer than two fingers touching it) ->
    ``slipped``, otherwise ``success``: the paper's "lifts the object against gravity without
    dropping it" (``success_rule="lifted"``). The object's motion in the hand since closing is
    returned on every result (``displacement_m``, ``rotation_deg``); ``success_rule="held_still"``
    also calls it ``slipped`` beyond ``slip_translation_m`` / ``slip_rotation_deg``.

Non-finite states or an object faster than ``explode_speed_m_s`` -> ``error`` at any phase.

Two protocols share this code (``TrialSettings.protocol``):

- ``"reference"``: the full-length protocol of the paper's code: a fresh world per trial, every
  phase for its full fixed duration, the outcome read at the end of the hold.
- ``"fast"`` (default): the world of the (object, gripper) is built once and restored with
  ``saveState``/``restoreState``; the settle before closing is skipped when nothing touches;
  closing ends when the fingers stall and the object rests in the hand (or has been squeezed
  out), and then needs no settle; the gravity settle ends when the object rests; the trial ends
  as ``slipped`` as soon as the object is clear of the gripper (``early_drop``: dropped for
  good; fewer than two fingers is judged at the end, as in the reference), or with ``success``
  once it rests in the hand during the lift:
  the smoothstep lift's acceleration is largest at its start, so the load on the grasp only falls
  from then on to plain gravity in the hold. "At rest" compares mean poses of the object in the
  gripper frame over two consecutive ``hold_rest_s`` windows (squeezed jaws chatter, so speeds
  never settle, mean poses do) against ``rest_speed_m_s`` / ``rest_turn_rate_rad_s``.
  ``benchmarks/trial_throughput.py`` measures how often both protocols give the same outcome.

Same inputs, same result and same recording (PyBullet is deterministic for the same sequence of
calls; the world state is restored before every trial).

This module is the phase machine and its :class:`TrialResult`; the settings are
:mod:`graspbench_core.trial_settings`, the recording and its file format
:mod:`graspbench_core.trial_recording`, the per-thread world cache
:func:`graspbench_core.physics_world.get_world`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import pybullet as pb
import trimesh
from numpy.typing import ArrayLike, NDArray

from .grippers import GripperSpec
from .meshes import mesh_name
from .physics_world import MOUNT_FORCE_N, PhysicsWorld, get_world
from .transforms import (
    PosQuat,
    check_transform,
    compose_pq,
    invert_pq,
    pose_to_pybullet,
    quat_xyzw_to_rows,
)
from .trial_recording import TrialFrame, TrialRecording
from .trial_settings import (
    PUBLISHED_OPEN_FACTOR,
    PUBLISHED_OPEN_MIN_FRACTION,
    PUBLISHED_SWEEP_OPEN_FRACTION,
    TrialSettings,
)
from .vocabulary import Phase, TrialOutcomeName

__all__ = ["TrialResult", "error_result", "run_trial"]

log = logging.getLogger(__name__)

NEAR_QUERY_RADII_M = (0.01, 0.05)
"""``near_query="staged"``: the radii (m) asked before ``far_from_object_m`` (most targets have a
gripper part within a centimetre of the object; a query's cost grows with its radius)."""


@dataclass(frozen=True)
class TrialResult:
    """What one trial did."""

    outcome: TrialOutcomeName
    phase: Phase
    """The phase the trial ended in."""
    n_steps: int
    """Physics steps simulated."""
    wall_time_s: float
    sim_time_s: float
    displacement_m: float
    """Translation of the object in the gripper frame between the end of closing and the end of
    the trial (NaN when the trial ended before closing)."""
    rotation_deg: float
    """Rotation of the object in the gripper frame over the same span (NaN likewise)."""
    n_fingers_in_contact: int
    """Fingers touching the object at the end (after closing; 0 before)."""
    reason: str = ""
    """Why: the failing check, or the error message."""
    protocol: str = "fast"
    step_time_s: float = 0.0
    """Wall time spent inside ``stepSimulation`` (the raw physics cost of this trial)."""
    penetration: tuple[str, tuple[float, float, float], float] | None = None
    """A ``collision``'s deepest penetration: the gripper part (as in the reason), the point on
    it in the world (m) and the depth (m); None otherwise."""
    recording: TrialRecording | None = field(default=None, compare=False, repr=False)

    def to_json_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("recording")
        for k in ("displacement_m", "rotation_deg"):
            if not math.isfinite(d[k]):
                d[k] = None
        return d


class _TrialEnd(Exception):  # noqa: N818 - control flow, not an error
    """Ends a trial with an outcome."""

    def __init__(self, outcome: TrialOutcomeName, reason: str) -> None:
        super().__init__(reason)
        self.outcome: TrialOutcomeName = outcome
        self.reason = reason


# ---------------------------------------------------------------------------------------------
# The trial
# ---------------------------------------------------------------------------------------------


def _xyz(v: Sequence[float]) -> tuple[float, float, float]:
    """A PyBullet 3-vector as a tuple of plain floats."""
    x, y, z = v
    return (float(x), float(y), float(z))


def _translate_along(T: NDArray[np.float64], axis_col: int, d: float) -> NDArray[np.float64]:
    out = T.copy()
    out[:3, 3] = T[:3, 3] + d * T[:3, axis_col]
    return out


class _Run:
    """State of one trial in progress."""

    def __init__(
        self,
        world: PhysicsWorld,
        settings: TrialSettings,
        *,
        record: bool,
        on_frame: Callable[[TrialFrame], None] | None = None,
    ) -> None:
        self.w = world
        self.on_frame = on_frame
        self.g = world.gripper
        self.s = settings
        self.fast = settings.protocol == "fast"
        self.early_end = self.fast and settings.early_lift_end
        self.c = world.client
        self.n_steps = 0
        self.step_time_s = 0.0
        self.phase: Phase = "spawn"
        self.record = record
        self.rec_every = max(1, round(1.0 / (settings.record_rate_hz * settings.time_step_s)))
        self.rec: list[TrialFrame] = []
        self.pose_w2o_spawn: PosQuat = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        """Object pose in the world at the spawn (position, xyzw quaternion)."""
        self.pose_g2o_closed: PosQuat | None = None
        """Object pose in the TCP frame at the end of closing (position, xyzw quaternion)."""
        self.n_fingers = 0
        self.penetration_point_w: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.penetration: tuple[str, tuple[float, float, float], float] | None = None
        self._link_names: dict[int, str] = {}
        (px, py, pz), (qx, qy, qz, qw) = pose_to_pybullet(self.g.T_g2com)
        self._g2com: PosQuat = ((px, py, pz), (qx, qy, qz, qw))
        self._com2o: PosQuat = (tuple((-world.com_o).tolist()), (0.0, 0.0, 0.0, 1.0))
        every_s = settings.lost_check_every_steps * settings.time_step_s
        self._rest_n = max(2, round(settings.hold_rest_s / every_s))
        self._rest_limit_m = settings.rest_speed_m_s * self._rest_n * every_s
        self._rest_limit_rad = settings.rest_turn_rate_rad_s * self._rest_n * every_s

    # ---- stepping ------------------------------------------------------------------------
    def _sample(self) -> None:
        frame = TrialFrame(
            self.n_steps * self.s.time_step_s,
            self.phase,
            self.g.tcp_pose(),
            self.g.joint_positions(),
            self.w.object_pose(),
            self.contacts(),
        )
        self.rec.append(frame)
        if self.on_frame is not None:
            self.on_frame(frame)

    def step(self) -> None:
        self.g.slave_followers()
        t = time.perf_counter()
        pb.stepSimulation(physicsClientId=self.c)
        self.step_time_s += time.perf_counter() - t
        self.n_steps += 1
        if self.record and self.n_steps % self.rec_every == 0:
            self._sample()
        if self.n_steps % 24 == 0:
            self.check_blowup()

    def set_phase(self, phase: Phase) -> None:
        self.phase = phase
        if self.record:
            self._sample()

    def check_blowup(self) -> None:
        v, wv = self.w.object_speed()
        pos = pb.getBasePositionAndOrientation(self.w.object, physicsClientId=self.c)[0]
        if not (math.isfinite(v) and math.isfinite(wv) and all(map(math.isfinite, pos))):
            raise _TrialEnd("error", "physics blow-up: non-finite object state")
        if v > self.s.explode_speed_m_s:
            raise _TrialEnd("error", f"physics blow-up: object speed {v:.3g} m/s")

    # ---- checks --------------------------------------------------------------------------
    # The checks run every few steps, so they work on (position, quaternion) tuples of plain
    # floats (transforms.compose_pq): small numpy arrays cost more than a step without contact.
    def deepest_penetration(self) -> tuple[float, int]:
        """Deepest gripper-object penetration now (m, 0 when apart) and the gripper link there
        (its point on the gripper is kept in :attr:`penetration_point_w`)."""
        pts = pb.getClosestPoints(self.g.body, self.w.object, 0.0, physicsClientId=self.c)
        if not pts:
            return 0.0, -1
        deepest = min(pts, key=lambda p: p[8])
        self.penetration_point_w = _xyz(deepest[5])
        return max(-deepest[8], 0.0), deepest[3]

    def near_points(self) -> list[tuple[Any, ...]]:
        """Gripper-object closest points within ``far_from_object_m`` (empty: nothing is that
        close), enough to tell the nearest distance.

        ``near_query="staged"`` asks within :data:`NEAR_QUERY_RADII_M` first and widens only
        when nothing is found: the nearest distance and whether anything is within
        ``far_from_object_m`` are the same as one query at ``far_from_object_m`` gives, at a
        fraction of its cost (a wide query computes the distance of every link-hull pair)."""
        radii: tuple[float, ...] = (self.s.far_from_object_m,)
        if self.s.near_query == "staged":
            radii = (*(r for r in NEAR_QUERY_RADII_M if r < radii[0]), radii[0])
        for r in radii:
            pts = pb.getClosestPoints(self.g.body, self.w.object, r, physicsClientId=self.c)
            if pts:
                return list(pts)
        return []

    def contacts(self) -> tuple[tuple[str, tuple[float, float, float]], ...]:
        """Gripper-object contact points now, one per touching gripper link (for recordings)."""
        pts = pb.getContactPoints(self.g.body, self.w.object, physicsClientId=self.c)
        by_link: dict[int, tuple[float, float, float]] = {}
        for p in pts:
            by_link.setdefault(p[3], _xyz(p[5]))
        return tuple((self.link_name(link), xyz) for link, xyz in sorted(by_link.items()))

    def _pose_g2o(self) -> PosQuat:
        """Object frame in the TCP frame now: ``T_g2o`` as (position, xyzw quaternion)."""
        c = self.c
        w2gcom = pb.getBasePositionAndOrientation(self.g.body, physicsClientId=c)
        w2ocom = pb.getBasePositionAndOrientation(self.w.object, physicsClientId=c)
        gcom2ocom = compose_pq(invert_pq(w2gcom), w2ocom)
        return compose_pq(compose_pq(self._g2com, gcom2ocom), self._com2o)

    def rested(self, tracker: list[tuple[float, ...]]) -> bool:
        """Call every ``lost_check_every_steps``: True once the object's mean position in the
        gripper frame over the last ``hold_rest_s`` differs from the mean over the
        ``hold_rest_s`` before by less than ``rest_speed_m_s * hold_rest_s`` (and its mean
        rotation by less than ``rest_turn_rate_rad_s * hold_rest_s``). Means, because
        squeezed jaws chatter: instantaneous speeds never settle, the average pose does."""
        p, q = self._pose_g2o()
        tracker.append(p + quat_xyzw_to_rows(q))  # row-major rotation, double
        n = self._rest_n
        if len(tracker) < 2 * n:
            return False
        del tracker[: -2 * n]
        a = [sum(col) for col in zip(*tracker[:n], strict=True)]
        b = [sum(col) for col in zip(*tracker[n:], strict=True)]
        moved = math.dist(a[:3], b[:3]) / n
        # Frobenius distance of the mean rotation matrices: ~sqrt(2) x the angle for small ones
        turned = math.dist(a[3:], b[3:]) / n / math.sqrt(2.0)
        return moved < self._rest_limit_m and turned < self._rest_limit_rad

    def touching(self) -> frozenset[int]:
        """The finger groups touching the object (within ``contact_distance_m``)."""
        return self.g.fingers_in_contact(self.w.object, distance_m=self.s.contact_distance_m)

    def drift(self) -> tuple[float, float]:
        """Translation (m) and rotation (deg) of the object in the gripper since closing."""
        assert self.pose_g2o_closed is not None
        return _motion(self.pose_g2o_closed, self._pose_g2o())

    def lost(self) -> str:
        """Why the object is lost ('' while held): fewer than two fingers touch it, or (with
        ``success_rule="held_still"``) it moved or turned in the hand beyond the limits."""
        n = len(self.touching())
        self.n_fingers = n
        if n < self.s.contact_fingers:
            moved = self._moved()
            return f"object dropped during the {self.phase}: {_fingers(n)} touch it; {moved}"
        return self._beyond_held_still()

    def gone(self) -> str:
        """Fast protocol, while the lift and the hold run: why the object is lost for good
        ('' while it may still be held at their end, where :meth:`lost` judges): no part of
        the gripper within ``dropped_clearance_m`` of it (it falls away from a gripper that
        only rises or stays still, so it cannot be caught again), or with
        ``success_rule="held_still"`` it moved or turned in the hand beyond the limits.

        Fewer than two touching fingers is not enough mid-lift: an object sliding in a
        three-finger hand loses a finger for a moment and is held again by the end, which the
        reference protocol (judged only then) counts as a success."""
        if self.s.early_drop == "fewer_than_two_fingers":
            return self.lost()
        # two touching fingers settle it with the narrow query the end's judgement uses; the
        # wider one (dearer: more link-hull pairs in reach) only runs when they do not
        n = len(self.touching())
        self.n_fingers = n
        if n >= self.s.contact_fingers:
            return self._beyond_held_still()
        near = pb.getClosestPoints(
            self.g.body, self.w.object, self.s.dropped_clearance_m, physicsClientId=self.c
        )
        if not near:  # then no finger touches either: dropped_clearance_m >= contact_distance_m
            return (
                f"object dropped during the {self.phase}: no part of the gripper within "
                f"{self.s.dropped_clearance_m * 1000:g} mm of it; {self._moved()}"
            )
        return self._beyond_held_still()

    def _moved(self) -> str:
        d, r = self.drift()
        return f"it moved {d * 1000:.0f} mm and turned {r:.0f} deg in the hand since closing"

    def _beyond_held_still(self) -> str:
        """With ``success_rule="held_still"``: why the object moved or turned in the hand beyond
        the limits since closing ('' within them, and always with ``"lifted"``)."""
        if self.s.success_rule == "held_still":
            d, r = self.drift()
            if d > self.s.slip_translation_m:
                return (
                    f"object slipped {d * 1000:.1f} mm in the hand since closing (held-still "
                    f"limit {self.s.slip_translation_m * 1000:.0f} mm); it turned {r:.0f} deg"
                )
            if r > self.s.slip_rotation_deg:
                return (
                    f"object turned {r:.1f} deg in the hand since closing (held-still limit "
                    f"{self.s.slip_rotation_deg:.0f} deg); it moved {d * 1000:.0f} mm"
                )
        return ""

    def held(self, how: str) -> str:
        """The success reason, with the in-hand motion since closing."""
        d, r = self.drift()
        return (
            f"object {how}; {_fingers(self.n_fingers)} hold it; it moved {d * 1000:.1f} mm and "
            f"turned {r:.1f} deg in the hand since closing"
        )

    def world_motion(self) -> tuple[float, float]:
        """Translation (m) and rotation (deg) of the object in the world since the spawn."""
        now = pb.getBasePositionAndOrientation(self.w.object, physicsClientId=self.c)
        return _motion(self.pose_w2o_spawn, now)

    def link_name(self, link: int) -> str:
        """What a gripper link is, for reasons: ``finger 1 (link name)``, ``palm (base link
        name)`` or ``link <name>`` (knuckles and other non-finger links)."""
        if link not in self._link_names:
            self._link_names[link] = self._describe_link(link)
        return self._link_names[link]

    def _describe_link(self, link: int) -> str:
        c = self.c
        if link < 0:
            name = pb.getBodyInfo(self.g.body, physicsClientId=c)[0].decode()
        else:
            name = pb.getJointInfo(self.g.body, link, physicsClientId=c)[12].decode()
        finger = self.g.link_to_finger.get(link)
        if finger is not None:
            return f"finger {finger + 1} ({name})"
        return f"palm ({name})" if link < 0 else f"link {name}"

    def collision(self, depth_m: float, link: int, where: str) -> _TrialEnd:
        """``collision``, naming the penetrating link, its depth and where it happened."""
        self.penetration = (self.link_name(link), self.penetration_point_w, float(depth_m))
        return _TrialEnd(
            "collision",
            f"{self.link_name(link)} inside the object by {depth_m * 1000:.1f} mm, {where}",
        )

    def no_contact(self) -> _TrialEnd:
        """``no_contact`` after closing, with how the close moved the object."""
        d, r = self.world_motion()
        return _TrialEnd(
            "no_contact",
            f"object pushed {d * 1000:.0f} mm and turned {r:.0f} deg while closing; "
            f"{_fingers(self.n_fingers)} touch it",
        )

    # ---- phases --------------------------------------------------------------------------
    def open_width(self, width_m: float) -> float:
        """How far the jaws open before the approach (m), by ``settings.opening``."""
        full = self.g.spec.model_max_width_m
        if self.s.opening == "full":
            return full
        if self.s.opening == "published_sweep":
            return PUBLISHED_SWEEP_OPEN_FRACTION * full
        if self.s.opening == "published_code":
            want = PUBLISHED_OPEN_FACTOR * width_m
            return float(np.clip(want, PUBLISHED_OPEN_MIN_FRACTION * full, full))
        return float(np.clip(width_m + self.s.open_margin_m, 0.0, full))

    def spawn(self, T_w2o: NDArray, width_m: float) -> None:
        """The object at ``T_w2o`` (gravity off), the jaws open (:meth:`open_width`)."""
        w, g = self.w, self.g
        w.reset()
        w.set_object_pose(T_w2o)
        self.pose_w2o_spawn = pb.getBasePositionAndOrientation(w.object, physicsClientId=self.c)
        g.hold_driver(g.reset_width(self.open_width(width_m)))

    def run(self, T_w2o: NDArray, T_w2g: NDArray, width_m: float) -> None:
        if self.s.protocol == "published_code":
            self.run_published_code(T_w2o, T_w2g, width_m)
            return
        s, g = self.s, self.g
        spec = g.spec
        self.spawn(T_w2o, width_m)
        T_pre = _translate_along(T_w2g, 2, -s.approach_distance_m)
        g.set_tcp_pose(T_pre)
        g.move_mount(T_pre, max_force_n=MOUNT_FORCE_N)
        if self.record:
            self._sample()
        # approach: kinematic swept check
        self.set_phase("approach")
        n = max(2, math.ceil(s.approach_distance_m / s.approach_check_step_m) + 1)
        for d in np.linspace(-s.approach_distance_m, 0.0, n):
            g.set_tcp_pose(_translate_along(T_w2g, 2, float(d)))
            depth, link = self.deepest_penetration()
            if depth > s.penetration_depth_m:
                # the gripper stays where it penetrates: a replay ends on the collision
                where = f"{-d * 1000:.0f} mm before the target" if d < 0 else "at the target"
                raise self.collision(depth, link, where)
        near = self.near_points()
        if not near:
            raise self.closes_on_nothing(T_w2o, T_w2g)
        g.set_tcp_pose(T_w2g)
        g.move_mount(T_w2g, max_force_n=MOUNT_FORCE_N)
        touching = min(p[8] for p in near) <= s.contact_distance_m
        if not self.fast or touching:
            for _ in range(s.steps(s.settle_before_close_s)):
                self.step()
                if not self.fast:
                    depth, link = self.deepest_penetration()
                    if depth > s.penetration_depth_m:
                        raise self.collision(depth, link, "at the target, before closing")
        # close
        self.set_phase("close")
        g.drive_close()
        # fast: closing ends when the fingers have stalled (the mean driver position of the last
        # half window is within stall_speed_fraction of the closing speed of the half window
        # before; means, because squeezing jaws chatter) AND the object rests in the hand (an
        # object still being squeezed out keeps the reference's full-length close busy, so it
        # keeps the fast one busy too)
        half = max(1, s.steps(s.stall_window_s) // 2)
        q_hist = [g.driver_q()]
        stall_dq = s.stall_speed_fraction * spec.closing_speed * half * s.time_step_s
        tracker: list[tuple[float, ...]] = []
        every = s.lost_check_every_steps
        closed_at_rest = False
        for i in range(1, s.steps(s.close_time_s) + 1):
            self.step()
            q_hist.append(g.driver_q())
            if self.fast and i % every == 0 and len(q_hist) > 2 * half:
                moved = abs(sum(q_hist[-half:]) - sum(q_hist[-2 * half : -half])) / half
                rested = self.rested(tracker)
                if moved < stall_dq and (
                    rested or not self.touching()  # or squeezed out, gone
                ):
                    closed_at_rest = rested
                    break
        self.n_fingers = len(self.touching())
        if self.n_fingers < s.contact_fingers:
            raise self.no_contact()
        if not closed_at_rest:  # fast: an object already resting in the hand needs no settle
            self._settle(s.settle_after_close_s)
        self.n_fingers = len(self.touching())
        if self.n_fingers < s.contact_fingers:
            raise self.no_contact()
        self.pose_g2o_closed = self._pose_g2o()
        # lift
        self.set_phase("lift")
        pb.setGravity(0, 0, s.gravity_m_s2, physicsClientId=self.c)
        self._settle(s.gravity_settle_s, watch_lost=True)
        tracker = []
        for i in self.lift(T_w2g):
            self._maybe_lost(i)
            # the smoothstep's acceleration is largest at the start and decreases throughout:
            # the load on the grasp (gravity + acceleration) only falls from then on, to plain
            # gravity in the hold. An object resting in the hand now stays there.
            if self.early_end and i % every == 0 and self.rested(tracker):
                why = self.lost()
                if why:
                    raise _TrialEnd("slipped", why)
                raise _TrialEnd("success", self.held("at rest in the hand early in the lift"))
        # hold
        self.set_phase("hold")
        tracker = []
        for i in range(1, s.steps(s.hold_time_s) + 1):
            self.step()
            self._maybe_lost(i)
            if self.early_end and i % every == 0 and self.rested(tracker):
                break
        why = self.lost()
        if why:
            raise _TrialEnd("slipped", why)
        raise _TrialEnd("success", self.held("held through the lift and the hold"))

    def closes_on_nothing(self, T_w2o: NDArray, T_w2g: NDArray) -> _TrialEnd:
        """``no_contact`` of a gripper with no part within ``far_from_object_m`` of the object
        at the target: the estimate is so far off that the fingers close on nothing (no
        simulation needed: gravity is off, nothing can bring the object into the hand)."""
        tcp_m = float(np.linalg.norm(T_w2g[:3, 3] - T_w2o[:3, 3]))
        return _TrialEnd(
            "no_contact",
            f"the gripper at the target is {tcp_m:.2f} m from the object (no part of it "
            f"within {self.s.far_from_object_m:g} m): the fingers close on nothing",
        )

    def run_published_code(self, T_w2o: NDArray, T_w2g: NDArray, width_m: float) -> None:
        """The published code's trial (``perceptpick/sim/controller.py``,
        ``execute_grasp_with_gravity_control``), each phase for its full duration:

        1. spawn: the gripper placed at the grasp pose itself, jaws open; no approach;
        2. ``settle_before_close_s`` without gravity, then the collision check: deeper than
           ``penetration_depth_m`` -> ``collision`` (a gripper inside the object has been
           pushing it for that long: less than the initial depth may be left);
        3. the close for ``close_time_s``, ``settle_after_close_s``; fewer than
           ``contact_fingers`` touching -> ``no_contact``;
        4. gravity on, ``gravity_settle_s``; fewer than ``contact_fingers`` -> ``slipped``;
        5. the lift (``lift_height_m``) and ``hold_time_s``; fewer than ``contact_fingers``
           -> ``slipped``, else ``success`` (with ``success_rule="held_still"`` also the
           in-hand motion limits).
        """
        s, g = self.s, self.g
        self.spawn(T_w2o, width_m)
        g.set_tcp_pose(T_w2g)
        g.move_mount(T_w2g, max_force_n=MOUNT_FORCE_N)
        if self.record:
            self._sample()
        self.set_phase("approach")  # none: the settle at the grasp pose, then the check
        if not self.near_points():
            raise self.closes_on_nothing(T_w2o, T_w2g)
        for _ in range(s.steps(s.settle_before_close_s)):
            self.step()
        depth, link = self.deepest_penetration()
        if depth > s.penetration_depth_m:
            raise self.collision(depth, link, f"after {s.settle_before_close_s:g} s at the target")
        self.set_phase("close")
        g.drive_close()
        for _ in range(s.steps(s.close_time_s)):
            self.step()
        self._settle(s.settle_after_close_s)
        self.n_fingers = len(self.touching())
        if self.n_fingers < s.contact_fingers:
            raise self.no_contact()
        self.pose_g2o_closed = self._pose_g2o()
        self.set_phase("lift")
        pb.setGravity(0, 0, s.gravity_m_s2, physicsClientId=self.c)
        self._settle(s.gravity_settle_s)
        why = self.lost()
        if why:
            raise _TrialEnd("slipped", why.replace("during the lift", "in the gravity settle"))
        for _ in self.lift(T_w2g):
            pass
        self.set_phase("hold")
        self._settle(s.hold_time_s)
        why = self.lost()
        if why:
            raise _TrialEnd("slipped", why)
        raise _TrialEnd("success", self.held("held through the lift"))

    def lift(self, T_w2g: NDArray) -> Iterator[int]:
        """The lift: the mount raised ``lift_height_m`` above the target ``T_w2g`` along a
        smoothstep profile (an average of ``lift_speed_m_s``), one physics step per target;
        yields each step's number (1, 2, ...) after it."""
        s = self.s
        n_lift = max(1, s.steps(s.lift_height_m / s.lift_speed_m_s))
        for i in range(1, n_lift + 1):
            u = i / n_lift
            T = T_w2g.copy()
            T[2, 3] += s.lift_height_m * (3 * u * u - 2 * u * u * u)
            self.g.move_mount(T, max_force_n=MOUNT_FORCE_N)
            self.step()
            yield i

    def _maybe_lost(self, i: int) -> None:
        if self.fast and i % self.s.lost_check_every_steps == 0:
            why = self.gone()
            if why:
                raise _TrialEnd("slipped", why)

    def _settle(self, seconds: float, *, watch_lost: bool = False) -> None:
        tracker: list[tuple[float, ...]] = []
        every = self.s.lost_check_every_steps
        for i in range(1, self.s.steps(seconds) + 1):
            self.step()
            if self.fast and i % every == 0:
                if watch_lost:
                    self._maybe_lost(i)
                if self.rested(tracker):
                    return

    def recording(self) -> TrialRecording:
        spec = self.g.spec
        names = (spec.driver_joint, *(f[0] for f in spec.follower_joints))
        return TrialRecording.from_frames(self.rec, names)


def _motion(a: PosQuat, b: PosQuat) -> tuple[float, float]:
    """Translation (m) and rotation angle (deg) from pose ``a`` to pose ``b``."""
    _, (x, y, z, w) = compose_pq(invert_pq(a), b)
    angle_rad = 2.0 * math.atan2(math.sqrt(x * x + y * y + z * z), abs(w))
    return math.dist(b[0], a[0]), math.degrees(angle_rad)


def _fingers(n: int) -> str:
    return f"{n} finger{'' if n == 1 else 's'}"


def error_result(reason: str, *, protocol: str = "fast", wall_time_s: float = 0.0) -> TrialResult:
    """The result of a trial that could not run (bad input, or a failure outside the physics):
    ``error`` at the spawn, with ``reason``."""
    return TrialResult(
        outcome="error",
        phase="spawn",
        n_steps=0,
        wall_time_s=wall_time_s,
        sim_time_s=0.0,
        displacement_m=float("nan"),
        rotation_deg=float("nan"),
        n_fingers_in_contact=0,
        reason=reason,
        protocol=protocol,
    )


def run_trial(
    gripper: GripperSpec,
    mesh: trimesh.Trimesh,
    T_w2o: ArrayLike,
    T_w2g: ArrayLike,
    width_m: float,
    *,
    settings: TrialSettings | None = None,
    record: bool = False,
    world: PhysicsWorld | None = None,
    on_frame: Callable[[TrialFrame], None] | None = None,
) -> TrialResult:
    """Simulate one grasp: the gripper's TCP driven to ``T_w2g`` on the object at ``T_w2o``.

    Parameters
    ----------
    gripper
        A resolved spec (:func:`graspbench_core.grippers.get_gripper`).
    mesh
        The **physical** object mesh in its own frame ``o`` (metres).
    T_w2o
        (4, 4) true pose of the object in the world (gravity is world ``-z``).
    T_w2g
        (4, 4) target TCP pose in the world (``T_w2o_est @ T_o2g`` for an estimated-pose run).
    width_m
        Grasp width; the jaws open to ``width_m + settings.open_margin_m``.
    settings
        :class:`TrialSettings` (default: the protocol's defaults, fast).
    record
        Return a :class:`TrialRecording` of the states at ``settings.record_rate_hz``.
    world
        A world of this (mesh, gripper) to reuse; default: the per-process cache
        (:func:`get_world`). The reference protocol always builds a fresh one.
    on_frame
        Called with every recorded state (a :class:`TrialFrame`) while the trial runs, so a
        viewer can stream the replay as it is produced; implies ``record``. An exception it
        raises stops the trial and propagates (a viewer cancels a trial this way).

    Bad poses (NaN, non-rigid), a target far from the object and physics blow-ups give
    ``outcome="error"`` with a ``reason``; a mesh whose convex decomposition fails raises
    ``ValueError`` (no trial of that object can run).
    """
    settings = settings or TrialSettings()
    t0 = time.perf_counter()
    try:
        T_w2o_a = check_transform(T_w2o, name="T_w2o")
        T_w2g_a = check_transform(T_w2g, name="T_w2g")
        width = float(width_m)
        if not math.isfinite(width) or width < 0:
            raise ValueError(f"width_m: expected a finite width >= 0, got {width_m!r}")
    except (ValueError, TypeError) as exc:
        return error_result(
            f"bad input: {exc}", protocol=settings.protocol, wall_time_s=time.perf_counter() - t0
        )
    own_world = settings.protocol != "fast"  # as the reference and the published code do
    if own_world:
        world = PhysicsWorld(mesh, gripper, settings.physics, name=mesh_name(mesh))
    elif world is None:
        world = get_world(mesh, gripper, settings.physics)
    record = record or on_frame is not None
    run = _Run(world, settings, record=record, on_frame=on_frame)
    try:
        try:
            run.run(T_w2o_a, T_w2g_a, width)
            raise AssertionError("trial ended without an outcome")  # pragma: no cover
        except _TrialEnd as stop:
            outcome, reason = stop.outcome, stop.reason
        except pb.error as exc:  # pragma: no cover - engine failure
            outcome, reason = "error", f"pybullet error: {exc}"
        if run.pose_g2o_closed is not None and outcome != "error":
            disp, rot = run.drift()
        else:
            disp, rot = float("nan"), float("nan")
        if run.record:
            run._sample()
        return TrialResult(
            outcome=outcome,
            phase=run.phase,
            n_steps=run.n_steps,
            wall_time_s=time.perf_counter() - t0,
            sim_time_s=run.n_steps * settings.time_step_s,
            displacement_m=disp,
            rotation_deg=rot,
            n_fingers_in_contact=run.n_fingers,
            reason=reason,
            protocol=settings.protocol,
            step_time_s=run.step_time_s,
            penetration=run.penetration if outcome == "collision" else None,
            recording=run.recording() if record else None,
        )
    finally:
        if own_world:
            world.close()
