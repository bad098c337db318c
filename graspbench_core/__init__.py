"""graspbench: does your pose estimator / reconstruction let a robot grasp the object?

The public API a library user needs, re-exported here (imported lazily on first access, so
``import graspbench_core`` and the command line stay free of PyBullet until a trial runs)::

    import numpy as np

    from graspbench_core import get_gripper, load_object_mesh, run_trial, sample_antipodal_grasps

    spec = get_gripper("franka")
    mesh = load_object_mesh("obj_000002.ply")  # a BOP model (mm), returned in metres
    grasps = sample_antipodal_grasps(mesh, spec, n_candidates=100)
    T_w2o = np.eye(4)  # the object at its canonical pose in the world (gravity -z)
    result = run_trial(spec, mesh, T_w2o, T_w2o @ grasps.T_o2g[0], grasps.width_m[0])
    print(result.outcome, result.reason)

- one trial: :func:`run_trial`, :class:`TrialSettings`, :class:`TrialResult`
- object meshes and BOP data: :func:`load_object_mesh`, :class:`BopDataset`,
  :func:`read_results`, :func:`match_estimates`
- grasps and grippers: :class:`GraspSet`, :func:`sample_antipodal_grasps`, :func:`get_gripper`,
  :class:`GripperSpec`
- the protocol's plans and rows: :func:`library_trials`, :func:`gt_trials`, :func:`est_trials`,
  :func:`trial_row`
- the stage sequence (the runner's and the inspector's): :func:`library_stage`,
  :func:`evaluation_stage`
- how far one grasp tolerates an error: :func:`tolerance_sweep`, :func:`axis_error`,
  :class:`ToleranceSweep`
- experiments: :func:`load_config`, :func:`run_experiment`, :class:`ResultsStore`
- pose errors (BOP toolkit definitions): :func:`compute_pose_errors`, :class:`ModelErrorContext`,
  :func:`te`, :func:`re`, :func:`add`, :func:`adi`, :func:`mssd`, :func:`mspd`,
  :class:`PoseErrors`
- metrics and statistics over instances: :func:`s_est_table`, :func:`s_est_ci_table`,
  :func:`paired_comparison`, :func:`bootstrap_mean_ci`
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .lazy import lazy_exports

__version__ = "0.1.0"

if TYPE_CHECKING:
    from .bop import BopDataset as BopDataset
    from .bop import match_estimates as match_estimates
    from .bop import read_results as read_results
    from .config import load_config as load_config
    from .grasps import GraspSet as GraspSet
    from .grippers import GripperSpec as GripperSpec
    from .grippers import get_gripper as get_gripper
    from .meshes import load_object_mesh as load_object_mesh
    from .metrics import s_est_table as s_est_table
    from .pose_errors import ModelErrorContext as ModelErrorContext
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
    from .statistics import s_est_ci_table as s_est_ci_table
    from .store import ResultsStore as ResultsStore
    from .tolerance import ToleranceSweep as ToleranceSweep
    from .tolerance import axis_error as axis_error
    from .tolerance import tolerance_sweep as tolerance_sweep
    from .trial import TrialResult as TrialResult
    from .trial import run_trial as run_trial
    from .trial_settings import TrialSettings as TrialSettings

_WHERE = {
    "BopDataset": "bop",
    "match_estimates": "bop",
    "read_results": "bop",
    "load_config": "config",
    "GraspSet": "grasps",
    "GripperSpec": "grippers",
    "get_gripper": "grippers",
    "load_object_mesh": "meshes",
    "s_est_table": "metrics",
    "ModelErrorContext": "pose_errors",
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
    "evaluation_stage": "stages",
    "library_stage": "stages",
    "bootstrap_mean_ci": "statistics",
    "paired_comparison": "statistics",
    "s_est_ci_table": "statistics",
    "ResultsStore": "store",
    "ToleranceSweep": "tolerance",
    "axis_error": "tolerance",
    "tolerance_sweep": "tolerance",
    "TrialResult": "trial",
    "TrialSettings": "trial_settings",
    "run_trial": "trial",
}

__all__ = sorted([*_WHERE, "__version__"])


__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
