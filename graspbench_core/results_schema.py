"""The results row schema: one row per simulated trial. Column names, dtypes and allowed values.

This module is the single place that defines what a results row is. The store
(:mod:`graspbench_core.store`) refuses rows that do not match it, the figures
(:mod:`graspbench_core.figures`) read it, and the runner produces it.

Row conventions (what the runner must write)
--------------------------------------------

- ``stage="library"``: a candidate grasp simulated at the canonical object pose. ``condition``,
  ``estimator`` and ``est_mesh`` are ``""``; ``scene_id``, ``im_id``, ``inst`` are ``-1``; the
  pose errors (``te_mm`` ... ``mspd_px``) are NaN. ``mesh_source`` is the mesh the grasps were
  planned and simulated on (``"gt"`` or a reconstruction method name).
- ``stage="gt"``: a library grasp executed at ``T_w2g_gt`` (the true pose) on an object instance.
  ``stage="est"``: the same grasp executed at ``T_w2g_est``. Both carry the ``condition`` and
  ``estimator`` of the evaluation task they belong to, the instance keys (``scene_id``, ``im_id``,
  ``obj_id``, ``inst`` = index of the instance in the image's ``scene_gt.json`` list), and the
  instance's pose errors of that estimate. ``grasp_id`` is the index of the grasp in the
  ``(mesh_source, gripper, obj_id)`` candidate set, so library, gt and est rows link by it.
- Mesh names per condition: ``gt->gt``: ``mesh_source == est_mesh == "gt"``; ``gt->recon``:
  ``mesh_source == "gt"``, ``est_mesh`` a reconstruction; ``recon->recon``: both reconstructions.
- ``outcome == "error"`` rows carry a non-empty ``error_reason``; ``reason`` says on every
  trial row what happened, in numbers (the failing check, or the in-hand motion of a success).
- ``slip_mm`` / ``slip_deg``: how far the object moved / turned in the gripper frame between the
  end of closing and the end of the trial (NaN when the trial ended before closing).
- ``stage="library_on_gt"``: a candidate planned on a reconstruction (``mesh_source``) executed
  on the **GT** object at the canonical pose (the paper's conclusion: flawed meshes lead to
  "collisions with the actual object"). Not written for ``mesh_source == "gt"``, where it is the
  library itself. Instance keys and pose errors as on library rows.
- Missed detections: when the estimator has no estimate for an instance (and the config's
  ``[evaluation] missing = "fail"``), the instance's gt rows are run as usual and every ``G_gt``
  grasp gets an est row with ``outcome="missed"``, ``phase="spawn"``, ``n_steps=0``, NaN pose
  errors; every gt and est row of that task has ``detected=False``. Library rows have
  ``detected=True``.
- ``robust``: ``False`` for a library grasp on a knife edge: a ``stage="library"`` success
  whose outcome changed when it was run again shifted ``robust_shift_m`` along its closing axis
  or turned ``robust_turn_deg`` about its approach axis (the settings hash records
  both sizes). The gt and est rows of that grasp carry the library's flag; every other row
  (failed candidates, ``library_on_gt``) is ``True``: robust S_est is S_est over the ``G_gt``
  grasps with ``robust`` set.
- ``collision_free``: whether the candidate set was collision-filtered by the sampler (the
  paper's candidates are not: ``False``). ``object_mass_kg``: the physical object's mass.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc

from .vocabulary import CONDITIONS, OUTCOMES, PHASES, STAGES

__all__ = [
    "CATEGORICAL_COLUMNS",
    "COLUMNS",
    "MODEL_SOURCES",
    "POSE_ERROR_COLUMNS",
    "SCHEMA",
    "empty_rows",
    "to_table",
]

MODEL_SOURCES: tuple[str, ...] = ("real", "packaged", "approximate")
"""Where the gripper model came from (``GripperSpec.model_source``)."""
POSE_ERROR_COLUMNS: tuple[str, ...] = ("te_mm", "re_deg", "add_mm", "adi_mm", "mssd_mm", "mspd_px")
"""Per-instance pose errors of the estimate (BOP toolkit definitions), NaN for library rows."""

COLUMNS: dict[str, pa.DataType] = {
    "task_id": pa.string(),
    "stage": pa.string(),
    "condition": pa.string(),
    "estimator": pa.string(),
    "obj_id": pa.int32(),
    "gripper": pa.string(),
    "gripper_model_source": pa.string(),
    "mesh_source": pa.string(),
    "est_mesh": pa.string(),
    "scene_id": pa.int32(),
    "im_id": pa.int32(),
    "inst": pa.int32(),
    "grasp_id": pa.int32(),
    "outcome": pa.string(),
    "phase": pa.string(),
    "n_steps": pa.int32(),
    "sim_time_s": pa.float64(),
    "wall_time_s": pa.float64(),
    "error_reason": pa.string(),
    "reason": pa.string(),
    "slip_mm": pa.float64(),
    "slip_deg": pa.float64(),
    "te_mm": pa.float64(),
    "re_deg": pa.float64(),
    "add_mm": pa.float64(),
    "adi_mm": pa.float64(),
    "mssd_mm": pa.float64(),
    "mspd_px": pa.float64(),
    "diameter_mm": pa.float64(),
    "symmetric": pa.bool_(),
    "width_m": pa.float64(),
    "detected": pa.bool_(),
    "collision_free": pa.bool_(),
    "object_mass_kg": pa.float64(),
    "settings_hash": pa.string(),
    "seed": pa.int64(),
    "robust": pa.bool_(),
}
"""Every column, in file order, with its Arrow type. Every row has every column (no nulls)."""

SCHEMA: pa.Schema = pa.schema(
    [pa.field(name, typ, nullable=False) for name, typ in COLUMNS.items()]
)
"""The Arrow schema of a task file."""

CATEGORICAL_COLUMNS: tuple[str, ...] = (
    "stage",
    "condition",
    "estimator",
    "gripper",
    "gripper_model_source",
    "mesh_source",
    "est_mesh",
    "outcome",
    "phase",
)
"""Low-cardinality string columns the store reads back as pandas ``category``."""

_ALLOWED: dict[str, tuple[str, ...]] = {
    "stage": STAGES,
    "outcome": OUTCOMES,
    "phase": PHASES,
    "gripper_model_source": MODEL_SOURCES,
}
_INSTANCE_KEYS = ("scene_id", "im_id", "inst")


def empty_rows() -> pd.DataFrame:
    """A zero-row DataFrame with every column in its pandas dtype."""
    return SCHEMA.empty_table().to_pandas()


def _bad(column: str, values: np.ndarray, expected: str, *, where: str = "") -> ValueError:
    shown = ", ".join(repr(v) for v in pd.unique(values)[:5])
    ctx = f" ({where})" if where else ""
    return ValueError(
        f"results rows: column {column!r}{ctx} has {len(values)} bad value(s) [{shown}]; "
        f"expected {expected}"
    )


def to_table(rows: pd.DataFrame | pa.Table | Mapping[str, object]) -> pa.Table:
    """Check ``rows`` against the schema and return them as an Arrow table in :data:`SCHEMA`.

    Accepts a DataFrame, an Arrow table or a mapping of column -> values. Integer and float columns
    are cast to their schema types (a lossy cast, e.g. ``1.5`` into an int column, is refused).
    Missing values are NaN in float columns and refused in every other column.

    Raises ``ValueError`` naming the missing / unknown column, or the column, the bad values and
    what was expected, when a row breaks a convention of this module's docstring.
    """
    table: pa.Table  # pyarrow has no type information: isinstance cannot narrow to it
    if isinstance(rows, pa.Table):
        table = rows
    elif isinstance(rows, pd.DataFrame):
        table = pa.Table.from_pandas(rows, preserve_index=False)
    else:
        table = pa.table(dict(rows))
    names = set(table.column_names)
    missing = [c for c in COLUMNS if c not in names]
    unknown = sorted(names - set(COLUMNS))
    if missing:
        raise ValueError(
            f"results rows: missing column(s) {missing}; the schema is {list(COLUMNS)}"
        )
    if unknown:
        raise ValueError(
            f"results rows: unknown column(s) {unknown}; add them to "
            "graspbench_core.results_schema.COLUMNS first"
        )
    arrays = []
    for name, typ in COLUMNS.items():
        col = table.column(name)
        if pa.types.is_dictionary(col.type):
            col = col.cast(col.type.value_type)
        if col.null_count and pa.types.is_floating(col.type):
            col = pc.fill_null(col, float("nan"))  # pandas writes NaN as null
        if col.null_count:
            raise ValueError(f"results rows: column {name!r} has {col.null_count} null value(s)")
        try:
            col = col.cast(typ, safe=True)
        except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as exc:
            raise ValueError(
                f"results rows: column {name!r} of type {col.type} cannot be stored as {typ}: {exc}"
            ) from exc
        arrays.append(col)
    table = pa.Table.from_arrays(arrays, schema=SCHEMA)
    _check_values(table)
    return table


def _check_values(table: pa.Table) -> None:
    if table.num_rows == 0:
        return
    col = {name: table.column(name).to_numpy(zero_copy_only=False) for name in COLUMNS}
    for name, allowed in _ALLOWED.items():
        bad = ~np.isin(col[name], allowed)
        if bad.any():
            raise _bad(name, col[name][bad], f"one of {list(allowed)}")
    if (col["grasp_id"] < 0).any():
        raise _bad("grasp_id", col["grasp_id"][col["grasp_id"] < 0], "an index >= 0")
    for name in ("task_id", "gripper", "mesh_source"):
        empty = col[name] == ""
        if empty.any():
            raise _bad(name, col[name][empty], "a non-empty string")

    lib = np.isin(col["stage"], ("library", "library_on_gt"))
    where = "stage=library/library_on_gt"
    for name in ("condition", "estimator", "est_mesh"):
        bad = lib & (col[name] != "")
        if bad.any():
            raise _bad(name, col[name][bad], '"" on library rows', where=where)
    for name in _INSTANCE_KEYS:
        bad = lib & (col[name] != -1)
        if bad.any():
            raise _bad(name, col[name][bad], "-1 on library rows", where=where)
    for name in POSE_ERROR_COLUMNS:
        bad = lib & ~np.isnan(col[name])
        if bad.any():
            raise _bad(name, col[name][bad], "NaN on library rows", where=where)
    bad = lib & ~col["detected"]
    if bad.any():
        raise _bad("detected", col["detected"][bad], "True on library rows", where=where)
    bad = (col["stage"] == "library_on_gt") & (col["mesh_source"] == "gt")
    if bad.any():
        raise _bad(
            "mesh_source", col["mesh_source"][bad], "a reconstruction", where="stage=library_on_gt"
        )
    missed = col["outcome"] == "missed"
    bad = missed & ((col["stage"] != "est") | col["detected"])
    if bad.any():
        raise _bad("outcome", col["outcome"][bad], "'missed' only on est rows with detected=False")
    bad = (col["stage"] == "est") & ~col["detected"] & ~missed
    if bad.any():
        raise _bad("outcome", col["outcome"][bad], "'missed' on est rows with detected=False")

    inst = ~lib
    bad = inst & ~np.isin(col["condition"], CONDITIONS)
    if bad.any():
        raise _bad("condition", col["condition"][bad], f"one of {list(CONDITIONS)}", where="gt/est")
    for name in ("estimator", "est_mesh"):
        bad = inst & (col[name] == "")
        if bad.any():
            raise _bad(name, col[name][bad], "a non-empty string on gt/est rows", where="gt/est")
    for name in _INSTANCE_KEYS:
        bad = inst & (col[name] < 0)
        if bad.any():
            raise _bad(name, col[name][bad], "an id >= 0 on gt/est rows", where="gt/est")

    cond, ms, em = col["condition"], col["mesh_source"], col["est_mesh"]
    rules = (
        ("gt->gt", "mesh_source", ms != "gt", '"gt"'),
        ("gt->gt", "est_mesh", em != "gt", '"gt"'),
        ("gt->recon", "mesh_source", ms != "gt", '"gt"'),
        ("gt->recon", "est_mesh", em == "gt", "a reconstruction method (not gt)"),
        ("recon->recon", "mesh_source", ms == "gt", "a reconstruction method (not gt)"),
        ("recon->recon", "est_mesh", em == "gt", "a reconstruction method (not gt)"),
    )
    for condition, name, wrong, expected in rules:
        bad = (cond == condition) & wrong
        if bad.any():
            raise _bad(name, col[name][bad], expected, where=f"condition={condition}")

    bad = (col["outcome"] == "error") & (col["error_reason"] == "")
    if bad.any():
        raise _bad("error_reason", col["error_reason"][bad], "a reason on outcome=error rows")
