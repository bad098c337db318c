"""Every numerical tolerance of graspbench, in one place.

Change a value here and every module that checks it follows. Units are in the names.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Tolerances:
    """Numerical tolerances used across the library."""

    rotation_orthonormal: float = 1e-4
    """Max abs deviation of ``R.T @ R`` from identity (and of ``det R`` from 1) accepted as a
    rotation. BOP files store R with ~7 significant digits, so this cannot be much tighter."""

    homogeneous_last_row: float = 1e-9
    """Max abs deviation of a 4x4 pose's last row from ``[0, 0, 0, 1]``."""

    quaternion_norm: float = 1e-6
    """Max abs deviation of a quaternion's norm from 1 before it is refused."""

    mesh_units_ratio: float = 3.0
    """A mesh whose diameter differs from ``models_info`` by more than this factor is flagged as
    being in the wrong units (mm vs m is a factor of 1000)."""

    continuous_symmetry_step_deg: float = 1.0
    """Angular step used to sample continuous symmetry axes for MSSD / MSPD (degrees)."""

    min_time_step_s: float = 1e-5
    """Shortest physics step a trial accepts (s): below it a trial takes hours."""

    max_time_step_s: float = 0.02
    """Longest physics step a trial accepts (s): above it contacts between a finger and the
    object are not resolved (the object is inside the finger within one step)."""

    degenerate_face_rel: float = 1e-7
    """A mesh face is degenerate when its area is below ``(degenerate_face_rel * L)²``, ``L`` the
    mesh's largest bounding-box extent (scale-free)."""

    contact_distance_m: float = 1e-3
    """Closest-point distance below which two bodies are counted as touching (metres)."""

    penetration_depth_m: float = 2e-3
    """Gripper-object penetration deeper than this during approach means ``collision`` (metres)."""

    ray_offset_m: float = 1e-6
    """Grasp sampling: rays to the opposite contact start this far inside the surface, so they do
    not hit the triangle they start on (metres; embree works in float32)."""

    slip_translation_m: float = 0.02
    """Trial with ``success_rule="held_still"``: the object moved more than this relative to the
    gripper between the end of closing and the end of the hold -> ``slipped`` (metres)."""

    slip_rotation_deg: float = 20.0
    """Trial with ``success_rule="held_still"``: the object turned more than this relative to the
    gripper -> ``slipped`` (degrees)."""

    robust_shift_m: float = 0.5e-3
    """Knife-edge check of the library stage: each library success is run again with the grasp
    shifted this far along its closing axis ``x_g``; 0 skips this perturbation."""

    robust_turn_deg: float = 0.5
    """Knife-edge check: ... and turned this far about its approach axis ``z_g``; 0 skips it.
    A success whose outcome changes under either is stored with ``robust = False``."""

    min_object_thickness_m: float = 1e-4
    """A physics object thinner than this along its thinnest principal axis is refused as flat
    (V-HACD does not return on a planar mesh; metres)."""

    far_from_object_m: float = 0.5
    """Trial: a gripper at the target pose with no part within this of the object closes on
    nothing -> ``no_contact`` without simulating the close (metres)."""

    dropped_clearance_m: float = 0.02
    """Fast trial, during the lift and the hold: an object with no part of the gripper within
    this is dropped for good (it falls away from a gripper that only rises or stays still) and
    the trial ends ``slipped`` at once (metres; free fall covers it in 64 ms)."""

    explode_speed_m_s: float = 20.0
    """Trial: an object faster than this is a physics blow-up -> ``error`` (m/s)."""

    rest_speed_m_s: float = 5e-3
    """Trial early stops: an object whose mean position in the gripper drifts slower than this
    (and turns slower than ``rest_turn_rate_rad_s``) counts as at rest (m/s)."""

    rest_turn_rate_rad_s: float = 0.15
    """Trial early stops: the turn rate of the object's mean orientation in the gripper below
    which it counts as at rest (rad/s; ~1 degree over the rest of a lift and hold)."""

    stall_speed_fraction: float = 0.05
    """Trial early stop: the fingers have stopped when the driver moved less than this fraction
    of its closing speed over the stall window."""

    min_grasp_width_m: float = 2e-3
    """Smallest jaw width a grasp may ask for: thinner parts cannot be held between real pads
    (metres; ``GripperSpec.min_width_m`` is never below it)."""

    closed_width_margin_m: float = 2e-3
    """A gripper's ``min_width_m`` is at least its model's measured closed width plus this, so
    the fingers can still squeeze the thinnest grasp it is given (metres)."""

    ray_parallel_cos: float = 1e-12
    """Grasp sampling: a ray whose direction's cosine with the hit face's normal is below this
    is taken as parallel to the face (degenerate faces have a zero normal): no usable hit."""

    model_width_shortfall_m: float = 1e-3
    """A gripper model that opens this much less than its published maximum width is noted in
    the log (its measured maximum is used; metres)."""

    demo_rest_move_m: float = 5e-4
    """Demo scene settling: bodies are at rest when no bounding-box corner moves more than this
    in 0.25 s, twice in a row (a window, not the velocity: contacts jitter in place; metres)."""

    demo_rest_drift_m: float = 1e-3
    """Demo scene settling: a settled scene is kept only when, simulated 1 s more undamped and
    without rolling friction, no bounding-box corner moves more than this (metres)."""

    worker_memory_mb: float = 400.0
    """Memory budget of one worker process (PyBullet, trimesh and a few cached worlds: about
    380 MB measured); a run starts no more workers than the available memory holds (MB)."""

    parent_watch_interval_s: float = 0.5
    """A worker process checks this often whether the process that started it is still alive,
    and exits when it is not (seconds)."""

    rotation_repairable: float = 0.1
    """``--orthonormalize`` replaces a rotation by the nearest one only when it is a near-rotation:
    ``det R > 0`` and max abs deviation of ``R.T @ R`` from identity at most this; anything else
    (an all-zero R, a reflection, a scaled or random matrix) is refused."""

    camera_distance_min_mm: float = 50.0
    """A pose file whose translations lie closer to the camera than this (a results CSV's median,
    a ``scene_gt`` instance) is in metres, not BOP's millimetres (mm)."""

    camera_distance_max_mm: float = 50_000.0
    """... and farther than this, in micrometres or another wrong unit (mm)."""

    estimate_distance_ratio: float = 100.0
    """An estimate whose distance from the camera differs from its GT instance's by more than
    this factor (either way) is a row in the wrong unit (metres among millimetres: 1000x), not
    a bad estimate (a wrong estimate is off by centimetres, at most a few times the distance)."""

    pushed_away_m: float = 5e-3
    """A ``no_contact`` trial whose object moved farther than this while the gripper closed was
    pushed away by the part that touched it (the explanation says so; metres)."""


tol = Tolerances()
"""The tolerances in force. Tests may compare against these, never against literals."""
