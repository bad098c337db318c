"""How far one grasp tolerates a pose error: the grasp executed at the error scaled 0 ... k.

A pose error is a (4, 4) transform ``E`` in the object frame: the estimate is
``T_w2o_est = T_w2o_gt @ E`` (``graspbench trial --pose-error``'s convention), the grasp goes to
``T_w2g = T_w2o_est @ T_o2g`` while the physical object stays at its true pose ``T_w2o_gt``.
:func:`tolerance_sweep` runs the grasp at ``E`` scaled by each of ``scales`` (translation scaled,
rotation scaled about its own axis: the error's direction kept), or along one axis of
translation (``tx``, ``ty``, ``tz``, mm) or rotation (``rx``, ``ry``, ``rz``, deg) with
:func:`axis_error`, and says up to where it holds: "holds up to 7.5 mm, 0.3 deg along the
estimate's error (0.6x)".

The trials are the evaluation stage's (``stage="est"``, :mod:`graspbench_core.protocol`), run by
any :data:`~graspbench_core.stages.Execute` (this process by default; the inspector's pool).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from .grippers import GripperSpec
from .protocol import TrialSpec
from .transforms import check_transform, euler_xyz_deg_to_matrix, make_transform

__all__ = [
    "AXES",
    "ToleranceSweep",
    "axis_error",
    "error_size",
    "scaled_error",
    "sweep_trials",
    "tolerance_sweep",
]

AXES: tuple[str, ...] = ("tx", "ty", "tz", "rx", "ry", "rz")
"""The axes a sweep can follow: translation along the object's x, y, z (mm) and rotation about
them (deg)."""


def error_size(E: ArrayLike) -> tuple[float, float]:
    """``(translation mm, rotation deg)`` of an error transform ``E`` (4, 4)."""
    E = np.asarray(E, dtype=np.float64)
    return (
        float(np.linalg.norm(E[:3, 3]) * 1e3),
        float(np.degrees(np.linalg.norm(Rotation.from_matrix(E[:3, :3]).as_rotvec()))),
    )


def scaled_error(E: ArrayLike, scale: float) -> NDArray[np.float64]:
    """``E`` (4, 4) scaled along its own direction: translation times ``scale``, rotation angle
    times ``scale`` about the same axis (0: no error, 1: ``E``)."""
    E = check_transform(E, name="E")
    rotvec = Rotation.from_matrix(E[:3, :3]).as_rotvec() * float(scale)
    return make_transform(Rotation.from_rotvec(rotvec).as_matrix(), E[:3, 3] * float(scale))


def axis_error(axis: str, amount: float) -> NDArray[np.float64]:
    """The error of ``amount`` along one axis: ``tx``/``ty``/``tz`` in mm, ``rx``/``ry``/``rz``
    in degrees (object frame)."""
    if axis not in AXES:
        raise ValueError(f"axis: expected one of {AXES}, got {axis!r}")
    k = AXES.index(axis)
    v = np.zeros(6)
    v[k] = float(amount)
    return make_transform(euler_xyz_deg_to_matrix(*v[3:]), v[:3] / 1e3)


def sweep_trials(
    T_w2o_gt: ArrayLike,
    T_o2g: ArrayLike,
    width_m: float,
    errors: Sequence[NDArray[np.float64]],
    *,
    grasp_id: int = 0,
) -> list[TrialSpec]:
    """One est trial per error: the grasp ``T_o2g`` at ``T_w2o_gt @ E``, the physical object
    at ``T_w2o_gt``."""
    T_gt = check_transform(T_w2o_gt, name="T_w2o_gt")
    T_o2g = check_transform(T_o2g, name="T_o2g")
    return [
        TrialSpec("est", int(grasp_id), "gt", T_gt, T_gt @ np.asarray(E) @ T_o2g, float(width_m))
        for E in errors
    ]


@dataclass(frozen=True)
class ToleranceSweep:
    """The outcomes of one grasp along one error direction."""

    along: str
    """``"the estimate's error"`` or an axis of :data:`AXES`."""
    scales: tuple[float, ...]
    """The multiples of the direction's error that were run, ascending from 0."""
    t_mm: tuple[float, ...]
    """Translation error of each trial (mm)."""
    r_deg: tuple[float, ...]
    """Rotation error of each trial (deg)."""
    outcomes: tuple[str, ...]
    results: tuple[Any, ...] = field(default=(), repr=False, compare=False)

    @property
    def holds_up_to(self) -> int | None:
        """Index of the last trial of the run of successes that starts at no error (None when
        the grasp fails even there)."""
        last = None
        for k, o in enumerate(self.outcomes):
            if o != "success":
                break
            last = k
        return last

    def summary(self) -> str:
        """``holds up to 7.5 mm, 0.3 deg along the estimate's error (0.6x); collision at
        0.8x``."""
        k = self.holds_up_to
        if k is None:
            first = self.outcomes[0] if self.outcomes else "nothing run"
            return f"fails even without an error ({first}): nothing to tolerate"
        where = f"{self.t_mm[k]:.1f} mm, {self.r_deg[k]:.1f} deg along {self.along}"
        scale = f" ({self.scales[k]:.2g}x)" if self.along == "the estimate's error" else ""
        if k + 1 == len(self.outcomes):
            return f"holds over the whole sweep, up to {where}{scale}"
        nxt = k + 1
        return (
            f"holds up to {where}{scale}; {self.outcomes[nxt]} at {self.t_mm[nxt]:.1f} mm, "
            f"{self.r_deg[nxt]:.1f} deg"
        )


def tolerance_sweep(
    gripper: GripperSpec,
    mesh: trimesh.Trimesh,
    T_w2o_gt: ArrayLike,
    T_o2g: ArrayLike,
    width_m: float,
    error: ArrayLike,
    *,
    along: str = "the estimate's error",
    steps: int = 11,
    max_scale: float = 2.0,
    settings: Any = None,
    execute: Any = None,
) -> ToleranceSweep:
    """Run the grasp ``T_o2g`` (width ``width_m``) on ``mesh`` at its true pose ``T_w2o_gt``
    with the pose error ``error`` (4, 4, object frame) scaled by ``steps`` values from 0 to
    ``max_scale``; ``execute`` runs the plan (default: this process, ``settings`` or the
    defaults). ``along`` names the direction in the summary."""
    from .stages import serial_executor
    from .trial_settings import TrialSettings

    if not 2 <= int(steps) <= 101:
        raise ValueError(f"steps: expected 2 to 101 trials, got {steps}")
    if not (math.isfinite(max_scale) and max_scale > 0):
        raise ValueError(f"max_scale: expected a positive number, got {max_scale}")
    settings = settings or TrialSettings()
    E = check_transform(error, name="error")
    scales = tuple(float(s) for s in np.linspace(0.0, float(max_scale), int(steps)))
    errors = [scaled_error(E, s) for s in scales]
    plan = sweep_trials(T_w2o_gt, T_o2g, width_m, errors)
    run = execute or serial_executor(gripper, {"gt": mesh}, settings)
    results = list(run(plan))
    if len(results) != len(plan):
        raise RuntimeError(f"execute: {len(results)} results for a sweep of {len(plan)} trials")
    sizes = [error_size(e) for e in errors]
    return ToleranceSweep(
        along=along,
        scales=scales,
        t_mm=tuple(t for t, _ in sizes),
        r_deg=tuple(r for _, r in sizes),
        outcomes=tuple(str(r.outcome) for r in results),
        results=tuple(results),
    )
