"""The pose chain of one selection (PROTOCOL.md): camera, object at the GT and estimated pose,
and the grasp's TCP at each, world frame, metres; and the what-if pose (GT plus an error)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from graspbench_core.transforms import euler_xyz_deg_to_matrix, make_transform

__all__ = ["ScenePoses", "scene_poses", "what_if_T_c2o"]


def what_if_T_c2o(
    T_c2o_gt: NDArray[np.float64],
    t_mm: Sequence[float],
    r_deg: Sequence[float],
) -> NDArray[np.float64]:
    """The GT pose with an error in the object frame: ``T_c2o_gt @ [R(r_deg) | t_mm / 1000]``.

    ``r_deg`` are extrinsic x, y, z rotations (``Rz @ Ry @ Rx``) about the object's origin.
    """
    E = make_transform(euler_xyz_deg_to_matrix(*r_deg), np.asarray(t_mm, dtype=np.float64) / 1e3)
    return np.asarray(T_c2o_gt, dtype=np.float64) @ E


@dataclass(frozen=True)
class ScenePoses:
    """Every pose of one (instance, estimate, grasp) selection, world frame, metres."""

    T_w2c: NDArray[np.float64]
    T_w2o_gt: NDArray[np.float64]
    T_w2o_est: NDArray[np.float64]
    T_w2g_gt: NDArray[np.float64] | None
    T_w2g_est: NDArray[np.float64] | None


def scene_poses(
    T_w2c: NDArray[np.float64],
    T_c2o_gt: NDArray[np.float64],
    T_c2o_est: NDArray[np.float64],
    T_o2g: NDArray[np.float64] | None,
) -> ScenePoses:
    """The pose chain of PROTOCOL.md for one grasp (``T_o2g`` None: no grasp selected)."""
    T_w2o_gt = T_w2c @ T_c2o_gt
    T_w2o_est = T_w2c @ T_c2o_est
    return ScenePoses(
        T_w2c=np.asarray(T_w2c, dtype=np.float64),
        T_w2o_gt=T_w2o_gt,
        T_w2o_est=T_w2o_est,
        T_w2g_gt=None if T_o2g is None else T_w2o_gt @ T_o2g,
        T_w2g_est=None if T_o2g is None else T_w2o_est @ T_o2g,
    )
