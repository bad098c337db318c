"""graspbench: does your pose estimator / reconstruction let a robot grasp the object?

The public API a library user needs, re-exported here (imported lazily on first access, so
``import graspbench_core`` and the command line stay free of PyBullet until a trial runs)::

    from graspbench_core import get_gripper, sample_antipodal_grasps, run_trial, TrialSettings

    spec = get_gripper("franka")
    grasps = sample_antipodal_grasps("obj_000002.ply", spec, n_candidates=100)
    result = run_trial(spec, mesh, T_w2o, T_w2o @ grasps.T_o2g[0], grasps.width_m[0])

- one trial: :func:`run_trial`, :class:`TrialSettings`, :class:`TrialResult`
- grasps and grippers: :class:`GraspSet`, :func:`sample_antipodal_grasps`, :func:`get_gripper`,
  :class:`GripperSpec`
- the protocol's plans and rows: :func:`library_trials`, :func:`gt_trials`, :func:`est_trials`,
  :func:`trial_row`
- the stage sequence (the runner's and the inspector's): :func:`library_stage`,
  :func:`evaluation_stage`
- how far one grasp tolerates an error: :func:`tolerance_sweep`, :func:`axis_error`,
  :class:`ToleranceSweep`
- experiments: :func:`load_config`, :func:`run_experiment`, :class:`ResultsStore`
- pose errors (BOP toolkit definitions): :func:`compute_pose_errors`, :func:`te`, :func:`re`,
  :func:`add`, :func:`adi`, :func:`mssd`, :func:`mspd`, :class:`PoseErrors`
- statistics over instances: :func:`paired_comparison`, :func:`bootstrap_mean_ci`
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .lazy import lazy_exports

__version__ = "0.1.0"

if TYPE_CHECKING:
    from .config import load_config as load_config
    from .grasps import GraspSet as GraspSet
    from .grippers import GripperSpec as GripperSpec
    from .grippers import get_gripper as get_gripper
    from .pose_errors import PoseErrors as PoseErrors
    from .pose_errors import add as add
    from .pose_errors import adi as adi
    from .pose_errors import compute_pose_errors as compute_pose_errors
    from .pose_errors import mspd as mspd
    from .pose_errors import mssd as mssd
    from .pose_errors import re as re
    from .pose_errors import te as te
    from .protocol import est_trials as est_trials
    from .protocol import gt_trials as gt_trials
    from .protocol import library_trials as library_trials
    from .protocol import trial_row as trial_row
    from .runner import run_experiment as run_experiment
    from .sampling import sample_antipodal_grasps as sample_antipodal_grasps
    from .stages import evaluation_stage as evaluation_stage
    from .stages import library_stage as library_stage
    from .statistics import bootstrap_mean_ci as bootstrap_mean_ci
    from .statistics import paired_comparison as paired_comparison
    from .store import ResultsStore as ResultsStore
    from .tolerance import ToleranceSweep as ToleranceSweep
    from .tolerance import axis_error as axis_error
    from .tolerance import tolerance_sweep as tolerance_sweep
    from .trial import TrialResult as TrialResult
    from .trial import TrialSettings as TrialSettings
    from .trial import run_trial as run_trial

_WHERE = {
    "load_config": "config",
    "GraspSet": "grasps",
    "GripperSpec": "grippers",
    "get_gripper": "grippers",
    "PoseErrors": "pose_errors",
    "add": "pose_errors",
    "adi": "pose_errors",
    "compute_pose_errors": "pose_errors",
    "mspd": "pose_errors",
    "mssd": "pose_errors",
    "re": "pose_errors",
    "te": "pose_errors",
    "est_trials": "protocol",
    "gt_trials": "protocol",
    "library_trials": "protocol",
    "trial_row": "protocol",
    "run_experiment": "runner",
    "sample_antipodal_grasps": "sampling",
    "bootstrap_mean_ci": "statistics",
    "paired_comparison": "statistics",
    "evaluation_stage": "stages",
    "library_stage": "stages",
    "ResultsStore": "store",
    "ToleranceSweep": "tolerance",
    "axis_error": "tolerance",
    "tolerance_sweep": "tolerance",
    "TrialResult": "trial",
    "TrialSettings": "trial",
    "run_trial": "trial",
}

__all__ = sorted([*_WHERE, "__version__"])


__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
