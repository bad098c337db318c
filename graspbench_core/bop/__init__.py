"""The BOP dataset layout: one module per file format (read, write, check), plus the dataset view.

Files are in millimetres; everything returned is in metres (converted here, once).

Naming: BOP's ``cam_R_m2c``/``cam_t_m2c`` map model points into the camera, which in the paper's
naming (``T_a2b`` is the pose of ``b`` in ``a``) is ``T_c2o``. BOP's ``cam_R_w2c``/``cam_t_w2c``
map world points into the camera, i.e. the paper's ``T_c2w``; the camera pose in the world
``T_w2c`` is its inverse.
"""

from .check import DatasetCheck, check_dataset
from .dataset import BopDataset, Instance
from .matching import InstanceMatch, distance_problems, match_estimates
from .models_info import ModelInfo, read_models_info, write_models_info
from .results import Estimate, parse_results_name, read_results, write_results
from .scene_camera import CameraEntry, read_scene_camera, write_scene_camera
from .scene_gt import GtEntry, read_scene_gt, write_scene_gt
from .scene_gt_info import GtInfoEntry, read_scene_gt_info, write_scene_gt_info

__all__ = [
    "BopDataset",
    "CameraEntry",
    "DatasetCheck",
    "Estimate",
    "GtEntry",
    "GtInfoEntry",
    "Instance",
    "InstanceMatch",
    "ModelInfo",
    "check_dataset",
    "distance_problems",
    "match_estimates",
    "parse_results_name",
    "read_models_info",
    "read_results",
    "read_scene_camera",
    "read_scene_gt",
    "read_scene_gt_info",
    "write_models_info",
    "write_results",
    "write_scene_camera",
    "write_scene_gt",
    "write_scene_gt_info",
]
