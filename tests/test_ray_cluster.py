"""The runner on a real multi-node Ray cluster on this machine.

``ray.cluster_utils.Cluster`` starts a head node (no CPUs: it only hosts the driver's
services) and two worker nodes (one CPU each, their own raylets, object stores and worker
processes). The experiment joins it by address, as ``graspbench run --address`` does; one worker
node is removed (its raylet and workers killed) as soon as the first part of a task comes back.
Ray re-runs the lost parts on the surviving node; a failed task would be retried by the next run
of the same command. Either way the store must end up equal to a serial run's, row for row
(timing columns aside): nothing lost, nothing duplicated.
"""

from __future__ import annotations

import time
from pathlib import Path

import pandas as pd
import pytest

from graspbench_core.config import load_config
from graspbench_core.runner import run_experiment
from graspbench_core.store import ResultsStore

from .conftest import experiment_toml

pytestmark = pytest.mark.slow  # a Ray cluster of three nodes: not in the fast tier

KEYS = ["task_id", "stage", "grasp_id"]
VOLATILE = ["wall_time_s"]


def _rows(store: Path) -> pd.DataFrame:
    df = ResultsStore.open(store, read_only=True).read(categorical=False)
    return df.drop(columns=VOLATILE).sort_values(KEYS).reset_index(drop=True)


def test_a_worker_node_dies_mid_run_and_nothing_is_lost(tmp_path: Path, shared_data: Path):
    pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    # obj 6 (tuna fish can) x franka x 16 candidates: library, gt and est rows (104)
    small = dict(n_candidates=16, objects=(6,))
    serial_cfg = load_config(
        experiment_toml(tmp_path / "serial.toml", store=tmp_path / "serial", **small)
    )
    run_experiment(serial_cfg, executor="serial")
    reference = _rows(serial_cfg.store)
    assert set(reference.stage) == {"library", "gt", "est"}
    cfg = load_config(
        experiment_toml(tmp_path / "cluster.toml", store=tmp_path / "cluster", **small)
    )

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    doomed = cluster.add_node(num_cpus=1, resources={"doomed": 1})
    cluster.add_node(num_cpus=1, resources={"survivor": 1})
    cluster.wait_for_nodes()
    killed: dict[str, float] = {}

    def kill_a_node_once(ev) -> None:
        if not killed and ev.tasks_done < ev.tasks_total:
            cluster.remove_node(doomed, allow_graceful=False)  # SIGKILL its raylet and workers
            killed["at_s"] = ev.elapsed_s

    t0 = time.perf_counter()
    try:
        summary = run_experiment(
            cfg, executor="ray", address=cluster.address, chunk_trials=4, progress=kill_a_node_once
        )
        resumed = False
        if summary.tasks_failed:  # a part Ray could not re-run: the same command resumes
            summary = run_experiment(cfg, executor="ray", address=cluster.address, chunk_trials=4)
            resumed = True
        wall_s = time.perf_counter() - t0
    finally:
        cluster.shutdown()
    assert killed, "the node was never removed (the run had no task in flight)"
    assert not summary.tasks_failed, summary.tasks_failed
    pd.testing.assert_frame_equal(_rows(cfg.store), reference)
    print(
        f"\nworker node killed at {killed['at_s']:.1f} s; "
        f"{'resumed by a second run' if resumed else 'finished by Ray retries'}; "
        f"cluster run {wall_s:.1f} s, {len(_rows(cfg.store))} rows equal to the serial run"
    )


def test_a_cluster_that_loses_every_worker_node_stops_and_resumes(
    tmp_path: Path, shared_data: Path
):
    """Head without CPUs, two worker nodes; both are killed (raylets and workers SIGKILLed)
    after the first task. The run stops within the node-loss timeout plus Ray's own detection
    time, naming the lost nodes, with the finished tasks stored; with a node back, the same
    call resumes and the store equals a serial run's."""
    pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    from graspbench_core.executors import ClusterLostError

    small = dict(n_candidates=16, objects=(6,))
    serial_cfg = load_config(
        experiment_toml(tmp_path / "serial.toml", store=tmp_path / "serial", **small)
    )
    run_experiment(serial_cfg, executor="serial")
    reference = _rows(serial_cfg.store)
    cfg = load_config(
        experiment_toml(tmp_path / "cluster.toml", store=tmp_path / "cluster", **small)
    )
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    workers = [cluster.add_node(num_cpus=1) for _ in range(2)]
    cluster.wait_for_nodes()
    killed: dict[str, float] = {}

    def kill_every_worker_node(ev) -> None:
        if not killed and ev.tasks_done >= 1 and ev.tasks_done < ev.tasks_total:
            for node in workers:
                cluster.remove_node(node, allow_graceful=False)
            killed["at"] = time.perf_counter()

    timeout_s = 10.0
    try:
        with pytest.raises(ClusterLostError, match=r"no node with CPUs for 10 s \(lost: ") as err:
            run_experiment(
                cfg,
                executor="ray",
                address=cluster.address,
                chunk_trials=4,
                progress=kill_every_worker_node,
                node_loss_timeout_s=timeout_s,
            )
        assert killed, "the nodes were never removed (the run had no task in flight)"
        stopped_after_s = time.perf_counter() - killed["at"]
        assert "run the same command again" in str(err.value)
        kept = ResultsStore.open(cfg.store, read_only=True).done_tasks()
        assert kept, "the task finished before the loss is stored"
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        summary = run_experiment(cfg, executor="ray", address=cluster.address, chunk_trials=4)
    finally:
        cluster.shutdown()
    assert not summary.tasks_failed, summary.tasks_failed
    assert summary.tasks_skipped["library"] + summary.tasks_skipped.get("eval", 0) >= len(kept)
    pd.testing.assert_frame_equal(_rows(cfg.store), reference)
    assert stopped_after_s < timeout_s + 60, stopped_after_s  # Ray notices a dead raylet in ~30 s
    print(
        f"\nboth worker nodes killed; the run stopped {stopped_after_s:.1f} s later "
        f"(timeout {timeout_s:g} s) with {len(kept)} task(s) kept; resumed to the serial rows"
    )
