"""What a page knows about its selection, without a GUI: the known rows of the selected
instance, its per-grasp outcomes (with this page's own Run trial clicks on top), S_est by the
store's definition, and why a grasp filter is empty.

:class:`SelectionModel` reads :meth:`app.model.data.InspectorData.known_rows` (the store's rows with
``--store``; else the shared results cache and the demo's background results) and never writes
them; a click's outcome stays in the page (an inspection is not a protocol trial). It is what
:class:`app.view.session.ClientSession` asks; tests drive it without viser.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from app.model.data import InspectorData
from app.model.state import GraspOutcomes, Resolved, store_condition
from graspbench_core import metrics

__all__ = ["SelectionModel", "outcome_key"]


def outcome_key(r: Resolved) -> tuple[object, ...]:
    """What a selection's per-grasp outcomes depend on: instance, gripper, condition and the
    estimate (a what-if pose with its error)."""
    s = r.selection
    est = (
        (s.estimator, "what-if", s.what_if_t_mm, s.what_if_r_deg)
        if s.is_what_if
        else (s.estimator,)
    )
    return (s.image, s.inst, s.gripper, s.condition, *est)


class SelectionModel:
    """One page's knowledge of its selections (see the module docstring)."""

    def __init__(self, data: InspectorData) -> None:
        self.data = data
        self.outcomes: dict[tuple[object, ...], GraspOutcomes] = {}
        """Per-grasp outcomes by :func:`outcome_key`, rebuilt when the known rows change."""
        self._version: dict[tuple[object, ...], int] = {}
        self.clicked: dict[tuple[object, ...], dict[tuple[str, int], str]] = {}
        """This page's Run trial outcomes per key: ``(execute_at, grasp) -> outcome``."""

    # ---- the known rows ---------------------------------------------------------------------
    def instance_rows(self, r: Resolved) -> pd.DataFrame | None:
        """The known rows of ``r``'s instance, gripper, estimator and condition (gt and est
        stages), None when there are none (or for a what-if pose)."""
        df = self.data.known_rows()
        if df is None or r.instance is None or r.selection.is_what_if:
            return None
        inst, s = r.instance, r.selection
        try:
            sub = df[
                (df["scene_id"] == inst.scene_id)
                & (df["im_id"] == inst.im_id)
                & (df["inst"] == inst.inst)
                & (df["gripper"] == s.gripper)
                & (df["condition"] == store_condition(s.condition))
                & (df["estimator"] == s.estimator)
                & (df["mesh_source"] == r.plan_mesh)
                & (df["est_mesh"] == r.est_mesh)
            ]
        except KeyError:
            return None
        return sub if len(sub) else None

    def store_outcomes(self, r: Resolved) -> GraspOutcomes:
        """The known rows' outcomes of ``r``: library (of its planning mesh, gripper and object),
        gt and est (of its instance, estimator and condition)."""
        out = GraspOutcomes()
        df = self.data.known_rows()
        sub = self.instance_rows(r)
        if sub is not None:
            for stage, target in (("gt", out.gt), ("est", out.est)):
                part = sub[sub["stage"] == stage]
                ids, outs = part["grasp_id"].astype(int), part["outcome"].astype(str)
                target.update(dict(zip(ids, outs, strict=True)))
        if df is None or r.instance is None:
            return out
        lib = df[
            (df["stage"] == "library")
            & (df["mesh_source"] == r.plan_mesh)
            & (df["gripper"] == r.selection.gripper)
            & (df["obj_id"] == r.instance.obj_id)
        ]
        ids, outs = lib["grasp_id"].astype(int), lib["outcome"].astype(str)
        out.library.update(dict(zip(ids, outs, strict=True)))
        return out

    def stored_outcome(self, r: Resolved) -> str | None:
        """The known rows' outcome of ``r``'s grasp where it is executed (None: unknown)."""
        return self.store_outcomes(r).at(r.selection.grasp, r.selection.execute_at)

    def s_est(self, r: Resolved, *, robust: bool = False) -> float | None:
        """S_est of ``r`` from the known rows, by the store's own definition
        (:func:`graspbench_core.metrics.s_est_table`; ``robust``: on the knife-edge-checked
        library grasps only); None when not known (yet) or undefined. Clicks never enter it."""
        sub = self.instance_rows(r)
        if sub is None:
            return None
        value = metrics.s_est_table(sub, robust_only=robust)["s_est"]
        return float(value.iloc[0]) if len(value) and np.isfinite(value.iloc[0]) else None

    # ---- the page's outcomes ----------------------------------------------------------------
    def outcomes_for(self, r: Resolved) -> GraspOutcomes:
        """Known outcomes of ``r``'s candidate set: the known rows', then this page's clicks."""
        key = outcome_key(r)
        version = self.data.rows_version
        if key not in self.outcomes or self._version.get(key) != version:
            o = self.store_outcomes(r)
            self._apply_clicks(key, o)
            self.outcomes[key] = o
            self._version[key] = version
        return self.outcomes[key]

    def record_click(self, r: Resolved, outcome: str) -> None:
        """A Run trial of ``r``'s grasp ended in ``outcome`` (kept in the page only)."""
        o = self.outcomes_for(r)
        where = r.selection.execute_at
        (o.est if where == "est" else o.gt)[r.selection.grasp] = outcome
        self.clicked.setdefault(outcome_key(r), {})[(where, r.selection.grasp)] = outcome

    def forget(self, r: Resolved) -> None:
        """Rebuild ``r``'s outcomes from the known rows at the next ask (they changed)."""
        self.outcomes.pop(outcome_key(r), None)

    def keep(self, r: Resolved, outcomes: GraspOutcomes) -> None:
        """Keep an evaluation's outcomes for ``r`` in the page (with a store, which the page
        never writes), this page's clicks on top."""
        key = outcome_key(r)
        o = GraspOutcomes(
            library=dict(outcomes.library), gt=dict(outcomes.gt), est=dict(outcomes.est)
        )
        self._apply_clicks(key, o)
        self.outcomes[key] = o
        self._version[key] = self.data.rows_version

    def _apply_clicks(self, key: tuple[object, ...], o: GraspOutcomes) -> None:
        for (where, grasp), outcome in self.clicked.get(key, {}).items():
            (o.est if where == "est" else o.gt)[grasp] = outcome

    # ---- explanations -----------------------------------------------------------------------
    @staticmethod
    def empty_filter_hint(r: Resolved, o: GraspOutcomes, *, computing: Any = None) -> str:
        """Why no candidate passes ``r``'s filter, and what to do; ``computing``: the progress
        text of the background evaluation of ``r`` while it runs (``""``: starting)."""
        f = r.selection.grasp_filter
        where = "estimate" if r.selection.execute_at == "est" else "GT pose"
        if computing is not None:
            return (
                f"outcomes are being computed in the background ({computing or 'starting'}); "
                "the list fills when they are done"
            )
        if r.selection.is_what_if and f not in ("all", "untested"):
            return (
                "a what-if pose is not evaluated in the background: pick a grasp with the "
                "filter `all` and press Run trial"
            )
        if not (o.library or o.gt or o.est):
            return "no outcomes known yet: press **Evaluate all candidates** (Evaluate folder)"
        lib_ok = sum(v == "success" for v in o.library.values())
        gt_ok = sum(v == "success" for v in o.gt.values())
        if f.startswith("gt success"):
            if o.library and lib_ok == 0:
                return (
                    "no candidate holds even at the canonical pose on the planning mesh "
                    "(S_gen 0): try another gripper"
                )
            if gt_ok == 0:
                return "no grasp holds at the GT pose (G_gt is empty): try another gripper"
            if f == "gt success -> est fail":
                return (
                    f"all {gt_ok} grasps that hold at the GT pose also hold at the estimate (its "
                    "error is harmless here): try an estimate with a larger error (Charts: worst "
                    "cases) or the what-if sliders"
                )
            return f"all {gt_ok} grasps that hold at the GT pose fail at the estimate"
        if f == "untested":
            return f"every candidate has an outcome at the {where}"
        if f == "gt fail":
            return "every tested grasp holds at the GT pose"
        tested = len(o.est if r.selection.execute_at == "est" else o.gt)
        return f"no candidate ended as `{f}` at the {where} ({tested} tested there)"
