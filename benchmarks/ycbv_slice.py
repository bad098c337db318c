"""The experiment TOML the benchmarks run: a slice of the real YCB-V test split.

One builder for every benchmark that runs the whole pipeline (``runner.py``,
``robust_grasps.py``, ``protocol_sensitivity.py``): the real objects, the nine real grippers'
assets, the GT meshes and the real pose-estimator results in ``../shared/data``, condition
``gt->gt``; and the (object, gripper) pairs with their sampled grasps that the trial benchmarks
(``trial_throughput.py``, ``trial_profile.py``, ``trial_variants.py``, ``contact_variants.py``)
run.
"""

from __future__ import annotations

import json
from pathlib import Path

import trimesh

from graspbench_core.grasps import GraspSet
from graspbench_core.grippers import GripperSpec, get_gripper
from graspbench_core.meshes import load_object_mesh
from graspbench_core.sampling import sample_antipodal_grasps

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
REAL_ESTIMATORS: tuple[tuple[str, str], ...] = (
    ("gdrnppso", "gdrnppso_ycbv-test.csv"),
    ("zs6d", "zs6d_ycbv-test.csv"),
)
"""(name, result file in ``../shared/data/pose_results``): the real estimators' results."""


def write_slice_config(
    path: Path,
    *,
    objects: list[int],
    grippers: list[str],
    n_candidates: int,
    store: Path,
    estimators: tuple[tuple[str, str], ...] = REAL_ESTIMATORS,
    sampling_extra: str = "",
    extra: str = "",
    conditions: tuple[str, ...] = ("gt->gt",),
) -> Path:
    """Write an experiment config to ``path`` and return it.

    ``estimators`` are (name, result file) pairs, every one planned on the GT mesh (none and no
    ``conditions``: a library-only run);
    ``sampling_extra`` holds more ``[sampling]`` keys (TOML lines), ``extra`` more tables.
    """
    ycbv = DATA / "ycbv"
    est = "".join(
        f'[[estimators]]\nname = "{name}"\nmesh = "gt"\n'
        f'results = "{DATA / "pose_results" / file}"\n\n'
        for name, file in estimators
    )
    path.write_text(
        f"""
objects = {objects}
grippers = {grippers}
gripper_assets = "{DATA / "grippers" / "burg_toolkit"}"
conditions = {json.dumps(list(conditions))}

[dataset]
root = "{ycbv}"
split = "test"

[mesh_sources]
gt = "{ycbv / "models"}"

{est}
[sampling]
n_candidates = {n_candidates}
seed = 0
{sampling_extra}
{extra}
[output]
store = "{store}"
""",
        encoding="utf-8",
    )
    return path


def ycbv_mesh_path(obj_id: int) -> Path:
    """The real YCB-V model of object ``obj_id`` (a PLY in millimetres)."""
    return DATA / "ycbv" / "models" / f"obj_{obj_id:06d}.ply"


def sample_pair(
    obj_id: int, gripper: str, n: int, grippers_dir: Path, *, collision_free: bool = False
) -> tuple[trimesh.Trimesh, GripperSpec, GraspSet] | str:
    """The object's mesh (metres), the gripper's spec and ``n`` antipodal grasps on it (seed 0,
    the same grasps in every benchmark; ``collision_free``: the sampler's palm and finger checks
    drop those inside the object), or why there are none (e.g. the WSG 32's 32 mm jaws on the
    cracker box)."""
    mesh = load_object_mesh(ycbv_mesh_path(obj_id))
    spec = get_gripper(gripper, grippers_dir=grippers_dir)
    try:
        grasps = sample_antipodal_grasps(
            mesh, spec, n_candidates=n, seed=0, mesh_units="m", collision_free=collision_free
        )
    except ValueError as exc:
        return str(exc)
    return mesh, spec, grasps
