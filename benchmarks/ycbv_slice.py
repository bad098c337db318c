"""The experiment TOML the benchmarks run: a slice of the real YCB-V test split.

One builder for every benchmark that runs the whole pipeline (``runner.py``,
``robust_grasps.py``, ``protocol_sensitivity.py``): the real objects, the nine real grippers'
assets, the GT meshes and the real pose-estimator results in ``../shared/data``, condition
``gt->gt``.
"""

from __future__ import annotations

from pathlib import Path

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
) -> Path:
    """Write an experiment config to ``path`` and return it.

    ``estimators`` are (name, result file) pairs, every one planned on the GT mesh;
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
conditions = ["gt->gt"]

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
