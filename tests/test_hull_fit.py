"""How far collision hulls stand from the mesh, and capped hulls."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from graspbench_core.hull_fit import (
    cap_hull,
    distance_outside_hulls,
    hull_surface_distances,
    read_hulls,
)
from graspbench_core.meshes import load_object_mesh
from graspbench_core.physics_world import convex_decomposition


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path_factory.getbasetemp() / "gbcache"))


def test_a_box_hull_stands_on_the_box_and_an_inflated_one_outside_by_its_margin():
    box = trimesh.creation.box(extents=[0.04, 0.05, 0.08])
    rng = np.random.default_rng(0)
    d = hull_surface_distances(box, [box.convex_hull], n_samples=2000, rng=rng)
    assert len(d) == 2000 and np.max(np.abs(d)) < 1e-9
    big = trimesh.creation.box(extents=[0.046, 0.056, 0.086])  # 3 mm proud on every face
    d = hull_surface_distances(box, [big], n_samples=2000, rng=rng)
    assert np.median(d) == pytest.approx(0.003, abs=1e-6)
    assert np.all(d >= 0.003 - 1e-9)  # outside everywhere: at least the margin (corners more)
    small = trimesh.creation.box(extents=[0.038, 0.048, 0.078])
    surface, _ = trimesh.sample.sample_surface(box, 2000, seed=0)
    assert np.min(distance_outside_hulls(surface, [small])) == pytest.approx(0.001, abs=1e-9)
    assert np.all(distance_outside_hulls(surface, [big]) == 0.0)


def test_samples_inside_another_hull_are_not_on_the_boundary():
    a = trimesh.creation.box(extents=[0.04, 0.04, 0.04])
    b = a.copy()
    b.apply_translation([0.02, 0.0, 0.0])  # overlaps half of a
    union = trimesh.creation.box(extents=[0.06, 0.04, 0.04])
    union.apply_translation([0.01, 0.0, 0.0])
    d = hull_surface_distances(union, [a, b], n_samples=4000, rng=np.random.default_rng(1))
    assert len(d) < 4000 and np.max(np.abs(d)) < 1e-9


def test_capped_hulls_of_a_real_mesh_lie_inside_and_report_their_deviation(ycbv_dir):
    mug = load_object_mesh(ycbv_dir / "models" / "obj_000014.ply")
    hulls = read_hulls(convex_decomposition(mug, name="mug"))
    big = max(hulls, key=lambda h: len(h.vertices))
    assert len(big.vertices) > 32
    capped, dev = cap_hull(big, 32)
    assert len(capped.vertices) <= 32
    outside = np.maximum(
        np.max(
            big.vertices @ capped.face_normals.T
            - np.einsum("ij,ij->i", capped.face_normals, capped.triangles[:, 0]),
            axis=1,
        ),
        0.0,
    )
    assert dev == pytest.approx(outside.max()) and dev > 0
    assert capped.volume <= big.volume + 1e-12
    assert cap_hull(big, len(big.vertices)) == (big, 0.0)
    assert cap_hull(big, 64)[1] <= dev  # more vertices, closer
    with pytest.raises(ValueError, match="max_vertices"):
        cap_hull(big, 3)
