"""The first view worth looking at: an instance and gripper whose grasps hold at the GT pose and
fail at the estimate.

:func:`interesting_selection` picks it from known rows (a store, or the shared results cache).
When none is known yet, :class:`FirstViewScout` evaluates likely selections in the background
(estimates with a moderate error first: a centimetre breaks some grasps and keeps others) until
one shows the effect, leaving every evaluation's rows in the shared cache; a page whose user has
not chosen anything yet moves there. :func:`scout_candidates` is the order it tries.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

import pandas as pd

from app.model.background import background_evaluations
from app.model.data import InspectorData
from app.model.state import Selection, resolve
from app.workers.trial_pool import TrialPool
from graspbench_core.pose_errors import te

__all__ = [
    "FirstView",
    "FirstViewScout",
    "first_view_scout",
    "interesting_selection",
    "scout_candidates",
]

log = logging.getLogger(__name__)

SOURCES_WAIT_S = 600.0
"""How long (s) the scout waits for a background run of the experiment before scouting."""

SCOUT_TE_MM = 12.0
"""The translation error the scout tries first (mm): large enough to break some grasps, small
enough to keep others."""
SCOUT_LIMIT = 12
"""Selections the scout evaluates at most before it gives up."""
SCOUT_PATIENCE = 6
"""Evaluations after which the scout settles for a view where every G_gt grasp fails."""
SCOUT_GRIPPERS: tuple[str, ...] = ("robotiq_2f_85", "franka", "robotiq_3f")
"""Grippers the scout tries first (then the others in the registry's order)."""


@dataclass(frozen=True)
class FirstView:
    """A selection and why it is worth looking at."""

    selection: Selection
    n_gt_success: int
    """Grasps of the library that hold at the GT pose (``G_gt``)."""
    n_est_fail: int
    """Of those, grasps that fail at the estimate."""

    def describe(self) -> str:
        s = self.selection
        where = "" if s.image is None else f"scene {s.image[0]} / image {s.image[1]} #{s.inst}"
        return (
            f"{where}, {s.gripper}, {s.estimator} ({s.condition}): {self.n_est_fail} of "
            f"{self.n_gt_success} grasps that hold at the GT pose fail at the estimate"
        )


def interesting_selection(data: InspectorData, rows: pd.DataFrame | None) -> FirstView | None:
    """The known (instance, gripper, estimator, condition) with the most grasps that hold at the
    GT pose and fail at the estimate, preferring the experiment's grippers (its store or
    background run covers them: the charts beside are full, where another gripper has only the
    few selections evaluated by hand), ones where some still hold (the contrast is what the user
    came to see) and ``gt->gt``; None when no known one shows the effect."""
    if rows is None or not len(rows):
        return None
    need = {"stage", "outcome", "scene_id", "im_id", "inst", "gripper", "estimator"}
    if not need <= set(rows.columns):
        return None
    est = rows[rows["stage"] == "est"]
    if not len(est):
        return None
    keys = ["scene_id", "im_id", "inst", "gripper", "estimator", "mesh_source", "est_mesh"]
    images = set(data.images)
    ours = set(data.experiment.grippers) if data.experiment is not None else None
    best: tuple[tuple[float, ...], FirstView] | None = None
    for key, part in est.groupby(keys, sort=True, observed=True):
        sid, im, inst, gripper, estimator, plan, est_mesh = key
        n = len(part)
        fails = int((part["outcome"].astype(str) != "success").sum())
        missed = int((part["outcome"].astype(str) == "missed").sum())
        if fails == 0 or missed == n or (int(sid), int(im)) not in images:
            continue
        condition = f"{plan}->{est_mesh}"
        if str(estimator) not in data.estimators or condition not in data.conditions(
            str(estimator)
        ):
            continue
        experiment_gripper = ours is None or str(gripper) in ours
        score = (
            float(experiment_gripper),
            float(fails < n),
            float(condition == "gt->gt"),
            float(fails),
            -float(n),
        )
        view = FirstView(
            selection=Selection(
                image=(int(sid), int(im)),
                inst=int(inst),
                gripper=str(gripper),
                estimator=str(estimator),
                condition=condition,
                grasp_filter="gt success -> est fail",
            ),
            n_gt_success=n,
            n_est_fail=fails,
        )
        if best is None or score > best[0]:
            best = (score, view)
    return None if best is None else best[1]


def scout_candidates(data: InspectorData, *, limit: int = SCOUT_LIMIT) -> list[Selection]:
    """Selections likely to show grasps that hold at the GT pose and fail at the estimate:
    the ``gt->gt`` estimates whose translation error is nearest :data:`SCOUT_TE_MM` (in log
    scale), each with the preferred grippers in turn."""
    pairs: list[tuple[float, Selection]] = []
    for name, src in data.sources.items():
        if src.est_mesh != "gt":
            continue
        for image in data.images:
            try:
                insts = data.image_instances(*image)
            except (FileNotFoundError, ValueError):
                continue
            for inst in insts:
                e = data.estimate_for(name, inst)
                if e is None:
                    continue
                te_mm = te(1e3 * e.T_c2o[:3, 3], 1e3 * inst.T_c2o_gt[:3, 3])
                if not math.isfinite(te_mm) or te_mm <= 0:
                    continue
                sel = Selection(
                    image=image, inst=inst.inst, estimator=src.estimator, condition="gt->gt"
                )
                pairs.append((abs(math.log(te_mm / SCOUT_TE_MM)), sel))
    pairs.sort(key=lambda p: p[0])
    names = data.gripper_names()
    grippers = [g for g in SCOUT_GRIPPERS if g in names] + [
        g for g in names if g not in SCOUT_GRIPPERS
    ]
    out: list[Selection] = []
    seen_objects: set[tuple[int, str]] = set()
    for g in grippers:
        for _, sel in pairs:
            inst = data.image_instances(*sel.image)[sel.inst]  # type: ignore[misc]
            if (inst.obj_id, g) in seen_objects:  # one instance per object and gripper
                continue
            seen_objects.add((inst.obj_id, g))
            out.append(sel.with_(gripper=g, grasp_filter="gt success -> est fail"))
            if len(out) >= limit:
                return out
            if len([s for s in out if s.gripper == g]) >= max(2, limit // len(SCOUT_GRIPPERS)):
                break
    return out


class FirstViewScout:
    """Finds the first view: from known rows at once, else by evaluating
    :func:`scout_candidates` in the background (once per server)."""

    def __init__(self, data: InspectorData, pool: TrialPool) -> None:
        self.data = data
        self.pool = pool
        self.found: FirstView | None = None
        self.tried = 0
        self.candidates: list[Selection] = []
        self.done = threading.Event()
        self._listeners: list[Callable[[FirstView | None], None]] = []
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._fallback: Selection | None = None

    def known(self) -> FirstView | None:
        """The first view the known rows give now (None: not yet)."""
        if self.found is None:
            self.found = interesting_selection(self.data, self.data.known_rows())
        return self.found

    def fallback(self) -> Selection | None:
        """What to show while scouting: the scout's first candidate that has grasp candidates
        (all grasps shown: nothing is known yet)."""
        with self._lock:
            if self._fallback is None:
                if not self.candidates:
                    self.candidates = scout_candidates(self.data)
                for sel in self.candidates[:4]:
                    r = resolve(self.data, sel)
                    if r.grasps is not None and len(r.grasps) and r.poses is not None:
                        self._fallback = sel.with_(grasp_filter="all")
                        break
            return self._fallback

    def subscribe(self, callback: Callable[[FirstView | None], None]) -> None:
        """``callback(found)`` once the scout ends (at once when it has)."""
        with self._lock:
            if not self.done.is_set():
                self._listeners.append(callback)
                return
        callback(self.found)

    def unsubscribe(self, callback: Callable[[FirstView | None], None]) -> None:
        with self._lock:
            if callback in self._listeners:
                self._listeners.remove(callback)

    def start(self) -> threading.Thread:
        """Scout in the background (no-op when running or done)."""
        with self._lock:
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="first-view", daemon=True)
                self._thread.start()
            return self._thread

    def _run(self) -> None:
        try:
            # a background run of the experiment (the demo's) answers from its rows: wait for
            # it rather than evaluate the same selections beside it
            self.data.wait_for_row_sources(SOURCES_WAIT_S)
            if self.known() is None and self.data.store_path is None:
                self._scout()
        except Exception:
            log.exception("first-view scout failed")
        finally:
            with self._lock:
                self.done.set()
                listeners, self._listeners = list(self._listeners), []
            if self.found is not None:
                log.info("first view: %s", self.found.describe())
            for cb in listeners:
                try:
                    cb(self.found)
                except Exception:
                    log.debug("first-view listener failed", exc_info=True)

    def _scout(self) -> None:
        evaluations = background_evaluations(self.data, self.pool)
        token = evaluations.token()
        self.fallback()
        for sel in self.candidates:
            r = resolve(self.data, sel)
            if r.instance is None or r.grasps is None or r.poses is None:
                continue
            ev = evaluations.start(r, token)
            ev.finished.wait()
            self.tried += 1
            found = interesting_selection(self.data, self.data.known_rows())
            if found is not None:
                self.found = found
                # grasps that still hold beside those that fail show the effect best: look a
                # little further for such a contrast
                if found.n_est_fail < found.n_gt_success or self.tried >= SCOUT_PATIENCE:
                    return


def first_view_scout(data: InspectorData, pool: TrialPool) -> FirstViewScout:
    """The server's scout (one per data and pool)."""
    return data.cached(("first_view_scout", id(pool)), lambda: FirstViewScout(data, pool))
