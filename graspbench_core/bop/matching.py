"""Matching pose estimates to GT instances.

Per ``(scene_id, im_id, obj_id)``: duplicates are first resolved as BOP does (keep the
``n_instances`` highest-scoring estimates), then each estimate is assigned to a GT instance of
that object by nearest translation (greedy, highest score first). GT instances left without an
estimate are reported as missed (``estimate is None``), never dropped.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..tolerances import tol
from .dataset import Instance
from .results import Estimate, resolve_duplicates

__all__ = ["InstanceMatch", "distance_problems", "match_estimates"]


@dataclass(frozen=True)
class InstanceMatch:
    """A GT instance and the estimate assigned to it (``None`` when missed)."""

    instance: Instance
    estimate: Estimate | None

    @property
    def matched(self) -> bool:
        return self.estimate is not None


def match_estimates(
    instances: Iterable[Instance], estimates: Iterable[Estimate]
) -> list[InstanceMatch]:
    """Assign estimates to GT instances; one :class:`InstanceMatch` per GT instance, in order."""
    instances = list(instances)
    counts = Counter(inst.key for inst in instances)
    kept = (
        resolve_duplicates([e for e in estimates if e.key_tuple in counts], counts)
        if counts
        else []
    )
    by_key: dict[tuple[int, int, int], list[Estimate]] = {}
    for e in kept:
        by_key.setdefault(e.key_tuple, []).append(e)
    assigned: dict[int, Estimate] = {}
    gt_by_key: dict[tuple[int, int, int], list[int]] = {}
    for idx, inst in enumerate(instances):
        gt_by_key.setdefault(inst.key, []).append(idx)
    for key, ests in by_key.items():
        free = list(gt_by_key.get(key, []))
        for e in ests:  # highest score first
            if not free:
                break
            d = [np.linalg.norm(instances[i].T_c2o_gt[:3, 3] - e.T_c2o[:3, 3]) for i in free]
            j = int(np.argmin(d))
            assigned[free.pop(j)] = e
    return [InstanceMatch(inst, assigned.get(i)) for i, inst in enumerate(instances)]


def distance_problems(matches: Iterable[InstanceMatch], *, source: str | Path) -> list[str]:
    """One message per matched estimate whose distance from the camera is off from its GT
    instance's by more than ``tol.estimate_distance_ratio`` (a row in metres, or micrometres,
    among millimetres), naming ``source``'s line. Estimates with ``t = 0`` (failed ones) pass."""
    out = []
    for m in matches:
        e = m.estimate
        if e is None:
            continue
        d_est = float(np.linalg.norm(e.T_c2o[:3, 3]))
        d_gt = float(np.linalg.norm(m.instance.T_c2o_gt[:3, 3]))
        if d_est == 0.0 or d_gt == 0.0:
            continue
        ratio = d_est / d_gt
        if 1.0 / tol.estimate_distance_ratio <= ratio <= tol.estimate_distance_ratio:
            continue
        unit, fix = ("metres", "multiply by 1000") if ratio < 1 else ("micrometres", "divide")
        i = m.instance
        out.append(
            f"{source} line {e.line}: t is {d_est * 1e3:.4g} mm from the camera, its GT "
            f"instance (scene {i.scene_id}, image {i.im_id}, object {i.obj_id}) "
            f"{d_gt * 1e3:.4g} mm ({ratio:.3g}x): this row's t looks like {unit}: {fix} "
            "(BOP files are in millimetres)"
        )
    return out
