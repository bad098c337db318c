"""The inspector's trial workers: worker processes that stream frames, lanes that keep a click
from waiting, cancel and crash handling. Real YCB-V mesh, real gripper, the real trial."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from app.workers.jobs import TrialRequest, frames_from_recording
from app.workers.trial_pool import TrialPool
from graspbench_core.grippers import get_gripper
from graspbench_core.meshes import load_object_mesh
from graspbench_core.sampling import sample_antipodal_grasps
from graspbench_core.trial import run_trial


@pytest.fixture(scope="module")
def requests(ycbv_dir: Path, grippers_dir: Path) -> list[tuple[TrialRequest, object]]:
    """Mustard-bottle candidates with their direct (in-process) trial results."""
    mesh = load_object_mesh(ycbv_dir / "models" / "obj_000005.ply")
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    # collision-free: trials that close and lift (the scheduling tests need long trials)
    grasps = sample_antipodal_grasps(mesh, spec, n_candidates=16, seed=0, collision_free=True)
    out = []
    for k in range(len(grasps)):
        req = TrialRequest(
            spec=spec,
            mesh=mesh,
            T_w2o=np.eye(4),
            T_w2g=grasps.T_o2g[k],
            width_m=float(grasps.width_m[k]),
            mesh_key="gt:5",
        )
        direct = run_trial(spec, mesh, np.eye(4), grasps.T_o2g[k], grasps.width_m[k], record=True)
        out.append((req, direct))
    assert {d.outcome for _, d in out} >= {"success"}
    return out


def _longest(requests):
    """Requests ordered by simulated duration, longest first (successes lift and hold)."""
    return sorted(requests, key=lambda rd: -rd[1].sim_time_s)


def test_process_workers_stream_frames_and_equal_the_direct_trial(requests) -> None:
    pool = TrialPool(1, kind="process", interactive_workers=1)
    try:
        pool.start_workers(warm=requests[0][0]).join(timeout=120)
        for req, direct in requests[:6]:
            job = pool.submit(req)
            assert job.done.wait(60)
            assert job.error is None, job.error
            assert job.outcome.outcome == direct.outcome
            assert job.outcome.n_steps == direct.n_steps
            expected = frames_from_recording(direct.recording)
            assert len(job.frames) == len(expected) > 0
            for a, b in zip(job.frames, expected, strict=True):
                np.testing.assert_array_equal(a.T_w2g, b.T_w2g)
                assert a.phase == b.phase
            assert job.streamed and job.first_frame_s <= job.done_s
    finally:
        pool.shutdown()


def test_cancel_and_a_dead_worker_cost_one_trial(requests) -> None:
    pool = TrialPool(1, kind="process", interactive_workers=0)
    (req, direct), (req2, direct2) = _longest(requests)[:2]
    try:
        pool.start_workers(warm=req).join(timeout=120)
        job = pool.submit(req)
        end = time.perf_counter() + 30
        while not job.frames and time.perf_counter() < end:
            time.sleep(0.001)
        job.cancel()
        assert job.done.wait(30) and job.error == "cancelled"
        # the worker goes on with the next trial
        nxt = pool.submit(req2)
        assert nxt.done.wait(60) and nxt.outcome.outcome == direct2.outcome
        # a worker process killed mid-trial: that trial is an error, the next one runs
        job = pool.submit(req)
        while not job.frames and time.perf_counter() < end + 30:
            time.sleep(0.001)
        os.kill(pool._processes[0]._proc.pid, signal.SIGKILL)
        assert job.done.wait(30)
        assert job.outcome.outcome == "error" and "died" in job.error
        again = pool.submit(req)
        assert again.done.wait(120) and again.error is None
        assert again.outcome.outcome == direct.outcome
        assert again.outcome.n_steps == direct.n_steps
    finally:
        pool.shutdown()


def test_a_click_never_waits_behind_batch_work(requests) -> None:
    """Batch trials (Evaluate all) fill the shared worker; a click runs on the free one."""
    pool = TrialPool(1, kind="process", interactive_workers=1)
    ordered = _longest(requests)
    try:
        pool.start_workers(warm=ordered[0][0]).join(timeout=120)
        batch = [pool.submit(req, interactive=False) for req, _ in ordered[:6]]
        time.sleep(0.05)
        click = pool.submit(ordered[0][0])
        assert click.done.wait(60)
        for j in batch:
            assert j.done.wait(120) and j.error is None
        done_order = sorted(batch, key=lambda j: j.done_s)
        assert click.done_s < done_order[2].done_s, "the click waited behind the batch queue"
        assert click.outcome.outcome == ordered[0][1].outcome
    finally:
        pool.shutdown()
