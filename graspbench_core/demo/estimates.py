"""Synthetic pose estimators for the demo: an accurate and a coarse one, per reference mesh.

Real FoundationPose / MegaPose results on these scenes do not exist, so the demo draws estimates
around the GT poses with error models that mimic the two kinds of estimator (**synthetic**):

- ``fpsynth`` (FoundationPose-like, RGB-D refinement): errors of a few mm, mostly along the
  camera ray, rotation errors around a degree, rare outliers.
- ``mpsynth`` (MegaPose-like, coarse RGB): errors of 1-3 cm, frequent rotation errors,
  symmetric flips, ~10 % outliers.

Against a reconstruction instead of the GT mesh, the noise grows with the reconstruction's
Chamfer distance to the GT (measured per object when given, else the profile's nominal one) and
its scale bias shifts the estimate along the ray (a model too large is placed too far). The
same random draws are used for every reference mesh (common random numbers), so a worse
reconstruction gives larger errors instance by instance, not just on average.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..bop.results import Estimate
from ..transforms import make_transform, rotation_about_axis
from .reconstructions import PROFILES

__all__ = ["ESTIMATORS", "EstimatorProfile", "GtInstance", "synthesize_estimates"]


@dataclass(frozen=True)
class EstimatorProfile:
    """Error model of one synthetic estimator (lengths in mm, angles in degrees)."""

    name: str
    description: str
    lateral_sigma_mm: float
    """Std of the translation error across the camera ray (each of two axes)."""
    depth_sigma_mm: float
    """Std of the translation error along the camera ray."""
    rot_sigma_deg: float
    """Scale of the small rotation error (half-normal angle, random axis)."""
    rot_error_prob: float
    """Probability of a larger rotation error of ``rot_error_deg``."""
    rot_error_deg: tuple[float, float]
    flip_prob: float
    """Probability of returning a symmetric equivalent of the pose (symmetric objects only)."""
    outlier_prob: float
    """Probability of a gross failure (translation off by ``outlier_te_mm``, random rotation)."""
    outlier_te_mm: tuple[float, float]
    recon_scale_mm: float
    """Chamfer distance (mm) of the reference mesh at which noise and outlier rate double."""
    time_per_object_s: float
    """Reported run time per object (the per-image time is this times the objects in it)."""


ESTIMATORS: dict[str, EstimatorProfile] = {
    e.name: e
    for e in (
        EstimatorProfile(
            name="fpsynth",
            description="synthetic FoundationPose-like estimator: few-mm errors mostly along the "
            "camera ray, ~1 deg rotation errors, rare outliers",
            lateral_sigma_mm=0.8,
            depth_sigma_mm=3.0,
            rot_sigma_deg=1.0,
            rot_error_prob=0.02,
            rot_error_deg=(5.0, 15.0),
            flip_prob=0.0,
            outlier_prob=0.02,
            outlier_te_mm=(30.0, 100.0),
            recon_scale_mm=1.5,
            time_per_object_s=1.2,
        ),
        EstimatorProfile(
            name="mpsynth",
            description="synthetic MegaPose-like estimator: 1-3 cm errors, frequent rotation "
            "errors, symmetric flips, ~10 % outliers",
            lateral_sigma_mm=6.0,
            depth_sigma_mm=20.0,
            rot_sigma_deg=5.0,
            rot_error_prob=0.3,
            rot_error_deg=(10.0, 35.0),
            flip_prob=0.3,
            outlier_prob=0.1,
            outlier_te_mm=(50.0, 200.0),
            recon_scale_mm=3.0,
            time_per_object_s=2.5,
        ),
    )
}


@dataclass(frozen=True)
class GtInstance:
    scene_id: int
    im_id: int
    obj_id: int
    T_c2o: np.ndarray
    """(4, 4) true pose, metres."""


def _mesh_quality(mesh: str) -> tuple[float, float]:
    """(nominal Chamfer mm, scale bias) of a reference mesh: ``gt`` or a reconstruction method."""
    if mesh == "gt":
        return 0.0, 0.0
    if mesh not in PROFILES:
        raise ValueError(
            f"unknown reference mesh {mesh!r}; expected 'gt' or one of {list(PROFILES)}"
        )
    p = PROFILES[mesh]
    return float(np.mean(p.chamfer_median_mm)), p.scale_bias


def _random_unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def synthesize_estimates(
    instances: Sequence[GtInstance],
    *,
    estimator: str,
    mesh: str,
    symmetries: Mapping[int, np.ndarray],
    diameters_m: Mapping[int, float],
    seed: int,
    chamfer_mm: Mapping[int, float] | None = None,
) -> list[Estimate]:
    """One synthetic estimate per GT instance (same order), ``T_c2o`` in metres.

    ``symmetries[obj_id]`` is the (S, 4, 4) set of symmetry transforms with the identity first
    (:func:`graspbench_core.symmetries.symmetry_transforms`). ``chamfer_mm[obj_id]``: the
    measured Chamfer distance of the reference ``mesh`` of that object to its GT (default: the
    profile's nominal one for every object). Deterministic for the same inputs.
    """
    if estimator not in ESTIMATORS:
        raise ValueError(f"unknown estimator {estimator!r}; expected one of {list(ESTIMATORS)}")
    prof = ESTIMATORS[estimator]
    nominal_cd_mm, scale_bias = _mesh_quality(mesh)
    if mesh == "gt" or chamfer_mm is None:
        chamfer_mm = {}
    missing = sorted({i.obj_id for i in instances} - set(chamfer_mm)) if chamfer_mm else []
    if missing:
        raise ValueError(f"chamfer_mm: no measured Chamfer distance for objects {missing}")
    rng = np.random.default_rng([seed, list(ESTIMATORS).index(estimator)])
    per_image: dict[tuple[int, int], int] = {}
    for inst in instances:
        per_image[(inst.scene_id, inst.im_id)] = per_image.get((inst.scene_id, inst.im_id), 0) + 1
    out = []
    for inst in instances:
        # the same number of draws for every instance and mesh: common random numbers
        u_out, u_rot, u_flip = rng.uniform(size=3)
        z = rng.normal(size=3)
        axis_small, axis_big, axis_out, dir_out = (_random_unit(rng) for _ in range(4))
        small_deg = abs(rng.normal()) * prof.rot_sigma_deg
        big_deg = rng.uniform(*prof.rot_error_deg)
        out_deg = rng.uniform(20.0, 180.0)
        out_te = rng.uniform(*prof.outlier_te_mm)
        k_flip = rng.uniform()
        score_u = rng.uniform()

        f = 1.0 + chamfer_mm.get(inst.obj_id, nominal_cd_mm) / prof.recon_scale_mm
        T_gt = inst.T_c2o
        R, t = T_gt[:3, :3].copy(), T_gt[:3, 3].copy()
        syms = np.asarray(symmetries.get(inst.obj_id, np.eye(4)[None]))
        if len(syms) > 1 and u_flip < prof.flip_prob:
            S = syms[1 + int(k_flip * (len(syms) - 1)) % (len(syms) - 1)]
            t = t + R @ S[:3, 3]
            R = R @ S[:3, :3]
        outlier = u_out < min(0.9, prof.outlier_prob * f)
        if outlier:
            R = rotation_about_axis(axis_out, np.radians(out_deg)) @ R
            t = t + dir_out * out_te / 1000.0
        else:
            ray = t / np.linalg.norm(t)
            e1 = np.cross(ray, [0.0, 1.0, 0.0])
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(ray, e1)
            radius_mm = diameters_m[inst.obj_id] * 500.0
            d_mm = (
                z[0] * prof.lateral_sigma_mm * f * e1
                + z[1] * prof.lateral_sigma_mm * f * e2
                + (z[2] * prof.depth_sigma_mm * f + scale_bias * radius_mm) * ray
            )
            t = t + d_mm / 1000.0
            ang = big_deg if u_rot < prof.rot_error_prob else small_deg * f
            R = (
                rotation_about_axis(
                    axis_big if u_rot < prof.rot_error_prob else axis_small, np.radians(ang)
                )
                @ R
            )
        score = 0.2 + 0.4 * score_u if outlier else 0.7 + 0.3 * score_u / f
        n_img = per_image[(inst.scene_id, inst.im_id)]
        out.append(
            Estimate(
                scene_id=inst.scene_id,
                im_id=inst.im_id,
                obj_id=inst.obj_id,
                score=round(float(score), 6),
                T_c2o=make_transform(R, t),
                time_s=round(prof.time_per_object_s * n_img, 3),
            )
        )
    return out
