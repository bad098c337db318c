"""The nine grippers of the paper, one concept per module:

- :mod:`.spec`: :class:`GripperSpec` (the typed spec, frame conventions) and the grippers'
  published facts (:data:`GRIPPER_NAMES`, :func:`gripper_facts`);
- :mod:`.urdf_models`: where each URDF model comes from (a burg-toolkit asset folder, a model a
  registry package ships, or a generated approximate model) and the generators;
- :mod:`.registry`: :func:`get_gripper`, a name resolved to a calibrated spec;
- :mod:`.pybullet_model`: the model loaded in PyBullet (driver and slaved followers, finger
  contacts, the measured jaw-width table);
- :mod:`.display`: posed display meshes (the inspector, rendered videos).

The names below are imported lazily (on first access), so ``import graspbench_core.grippers``
(the config reads :data:`GRIPPER_NAMES`) loads neither PyBullet nor trimesh.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_exports
from .spec import GRIPPER_NAMES as GRIPPER_NAMES
from .spec import GRIPPERS_ENV as GRIPPERS_ENV
from .spec import MIN_WIDTH_M as MIN_WIDTH_M
from .spec import GripperSpec as GripperSpec
from .spec import ModelSource as ModelSource
from .spec import gripper_facts as gripper_facts

if TYPE_CHECKING:
    from .display import GripperDisplay as GripperDisplay
    from .display import display_meshes as display_meshes
    from .pybullet_model import GRIPPER_LATERAL_FRICTION as GRIPPER_LATERAL_FRICTION
    from .pybullet_model import GripperModel as GripperModel
    from .pybullet_model import load_gripper as load_gripper
    from .pybullet_model import measure_width_table as measure_width_table
    from .registry import get_gripper as get_gripper
    from .urdf_models import APPROXIMATE_CLOSING_FORCE_N as APPROXIMATE_CLOSING_FORCE_N
    from .urdf_models import APPROXIMATE_CLOSING_SPEED_M_S as APPROXIMATE_CLOSING_SPEED_M_S
    from .urdf_models import GENERATOR_VERSION as GENERATOR_VERSION
    from .urdf_models import check_urdf_meshes as check_urdf_meshes
    from .urdf_models import gripper_cache_dir as gripper_cache_dir

_WHERE = {
    "GripperDisplay": "display",
    "display_meshes": "display",
    "GRIPPER_LATERAL_FRICTION": "pybullet_model",
    "GripperModel": "pybullet_model",
    "load_gripper": "pybullet_model",
    "measure_width_table": "pybullet_model",
    "get_gripper": "registry",
    "APPROXIMATE_CLOSING_FORCE_N": "urdf_models",
    "APPROXIMATE_CLOSING_SPEED_M_S": "urdf_models",
    "GENERATOR_VERSION": "urdf_models",
    "check_urdf_meshes": "urdf_models",
    "gripper_cache_dir": "urdf_models",
}

__all__ = sorted(
    [*_WHERE, "GRIPPER_NAMES", "GRIPPERS_ENV", "MIN_WIDTH_M", "GripperSpec", "ModelSource",
     "gripper_facts"]
)  # fmt: skip


__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
