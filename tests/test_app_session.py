"""Inspector sessions without a browser: a session drives a real (client-less) viser server's
scene and GUI; trials run on the real trial function (real YCB-V meshes, real grippers)."""

from __future__ import annotations

import dataclasses
import html
import json
import re
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import viser

from app.model.data import WHAT_IF, InspectorData
from app.view.replay import ReplayPlayer
from app.view.session import ClientSession, SessionOptions
from app.workers.jobs import frames_from_recording
from app.workers.trial_pool import TrialPool
from graspbench_core import metrics
from graspbench_core.trial import run_trial
from graspbench_core.trial_recording import TrialFrame
from graspbench_core.trial_settings import TrialSettings

GDRNPP = (
    Path(__file__).resolve().parents[1].parent / "shared/data/pose_results/gdrnppso_ycbv-test.csv"
)


class ServerAsClient:
    """A viser server's scene and GUI standing in for one connected client."""

    def __init__(self) -> None:
        self.server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        self.scene = self.server.scene
        self.gui = self.server.gui
        self.camera = None
        self.client_id = 0
        self.downloads: list[tuple[str, int]] = []

    def atomic(self):
        return self.server.atomic()

    def send_file_download(self, name: str, content: bytes, *args: object, **kw: object) -> None:
        self.downloads.append((name, len(content)))


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    """Evaluations fill the inspector's results cache: keep it in the test run's folder."""
    monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path_factory.getbasetemp() / "gbcache"))


@pytest.fixture(scope="module")
def data(ycbv_dir: Path, grippers_dir: Path) -> InspectorData:
    return InspectorData(ycbv_dir, results=[GDRNPP], grippers_dir=grippers_dir, n_candidates=12)


@pytest.fixture(scope="module")
def pool():
    p = TrialPool(2, kind="thread")
    yield p
    p.shutdown()


def _session(
    data, pool, tmp_path: Path | None = None, charts: bool = False, first_view: bool = False
) -> ClientSession:
    """A session on the first image's first instance (``first_view``: where a page opens)."""
    client = ServerAsClient()
    opts = SessionOptions(export_dir=str(tmp_path or ""), charts=charts, first_view=first_view)
    return ClientSession(client, data, pool, options=opts)


def _wait_played(session: ClientSession, timeout_s: float = 20.0) -> None:
    end = time.perf_counter() + timeout_s
    job = session.trial.job
    assert job.done.wait(timeout_s)
    while time.perf_counter() < end and session.player.playing:
        time.sleep(0.02)
    assert not session.player.playing
    # the label follows the job's done callback (on the pool's thread)
    while time.perf_counter() < end and "running" in session.trial_panel.outcome.content:
        time.sleep(0.02)


def _direct(session: ClientSession):
    r = session.resolved
    return run_trial(
        session.data.gripper(r.selection.gripper),
        session.data.gt_mesh(r.instance.obj_id),
        r.poses.T_w2o_gt,
        r.T_w2g_exec,
        r.width_m,
        record=True,
        settings=session.trial_request().settings,
    )


def _select_a_grasp_that_closes(s: ClientSession, outcome: str | None = None) -> None:
    """Select a candidate whose trial at the GT pose gets past the approach (unfiltered
    candidates often end there as collisions, with a one-frame replay), and ends in
    ``outcome`` when given."""
    for k in range(len(s.resolved.grasps)):
        s.select(grasp=k, execute_at="gt")
        r = _direct(s)
        if r.n_steps >= 50 and outcome in (None, r.outcome):  # >= 0.2 s simulated
            return
    pytest.fail(f"no candidate of the selection gets past the approach ({outcome or 'any'})")


def test_live_trial_equals_direct_call_and_replays_to_the_end(data, pool) -> None:
    s = _session(data, pool)
    try:
        s.select(grasp=3, execute_at="gt")
        job = s.run_trial()
        assert job is not None
        _wait_played(s)
        direct = _direct(s)
        out = job.outcome
        assert out.outcome == direct.outcome
        assert out.n_steps == direct.n_steps
        assert out.phase == direct.phase
        frames = frames_from_recording(direct.recording)
        assert len(job.frames) == len(frames) > 0
        for a, b in zip(job.frames, frames, strict=True):
            np.testing.assert_array_equal(a.T_w2g, b.T_w2g)
            np.testing.assert_array_equal(a.T_w2o, b.T_w2o)
            assert a.phase == b.phase
        # the gripper node ended at the last recorded pose; the label shows the outcome
        np.testing.assert_allclose(s.view.gripper_pose, frames[-1].T_w2g, atol=1e-12)
        assert f'data-outcome="{direct.outcome}"' in s.trial_panel.outcome.content
        assert s.outcomes_for(s.resolved).gt[3] == direct.outcome
        # the next selection starts from the executed pose again
        s.select(grasp=4)
        np.testing.assert_allclose(s.view.gripper_pose, s.resolved.poses.T_w2g_est, atol=1e-12)
    finally:
        s.close()
        s.client.server.stop()


def test_whole_lift_replays_the_lift_and_the_box_runs_the_batch_protocol(data, pool) -> None:
    """Whole lift (default) replays the 15 cm lift; unticked, the request is the batch's fast
    protocol with its early end (the trial the store holds)."""
    s = _session(data, pool)
    try:
        whole = s.trial_request().settings
        assert whole.protocol == "fast" and not whole.early_lift_end
        s.trial_panel.full_lift.value = False
        batch = s.trial_request().settings
        assert batch == data.trial_settings() and batch.early_lift_end
        s.trial_panel.full_lift.value = True
        # the sugar box of image 49 and the Franka hand: a candidate that holds
        s.select(image=(49, 1), gripper="franka", execute_at="gt")
        assert s.resolved.instance.obj_id == 3
        _select_a_grasp_that_closes(s, outcome="success")
        job = s.run_trial()
        assert job.done.wait(60)
        assert job.outcome.outcome == _direct(s).outcome == "success"
        frames = job.frames
        rise_m = frames[-1].T_w2g[2, 3] - s.resolved.T_w2g_exec[2, 3]
        assert job.outcome.phase == "hold"
        assert rise_m == pytest.approx(TrialSettings().lift_height_m, abs=1e-3)
    finally:
        s.close()
        s.client.server.stop()


def test_two_sessions_are_independent(data, pool) -> None:
    a, b = _session(data, pool), _session(data, pool)
    try:
        a.select(image=data.images[1], grasp=1)
        b.select(image=data.images[2], grasp=5, gripper="robotiq_2f_85")
        ja, jb = a.run_trial(), b.run_trial()
        _wait_played(a)
        _wait_played(b)
        assert a.selection.image == data.images[1] and b.selection.image == data.images[2]
        assert ja.request.spec.name == "franka" and jb.request.spec.name == "robotiq_2f_85"
        assert ja.outcome.outcome == _direct(a).outcome
        assert jb.outcome.outcome == _direct(b).outcome
        assert a.trial_history[-1][0].selection.grasp == 1
        assert b.trial_history[-1][0].selection.grasp == 5
        assert len(a.trial_history) == len(b.trial_history) == 1
    finally:
        for s in (a, b):
            s.close()
            s.client.server.stop()


def test_info_names_the_gripper_model(data, pool, ycbv_dir: Path) -> None:
    """Real models are named real; without the asset folder a generated one says APPROXIMATE."""
    s = _session(data, pool)
    try:
        s.select(gripper="robotiq_2f_140")
        assert "Robotiq 2F-140" in s.info.gripper.content
        assert "real model" in s.info.gripper.content
    finally:
        s.close()
        s.client.server.stop()
    embedded = InspectorData(ycbv_dir, results=[GDRNPP], grippers_dir=None, n_candidates=4)
    s = _session(embedded, pool)
    try:
        s.select(gripper="robotiq_2f_140")
        assert embedded.gripper("robotiq_2f_140").model_source == "approximate"
        assert "**APPROXIMATE** model" in s.info.gripper.content
    finally:
        s.close()
        s.client.server.stop()


def test_what_if_moves_the_red_object_and_updates_errors(data, pool) -> None:
    s = _session(data, pool)
    try:
        r = s.select(estimator=WHAT_IF, condition="gt->gt", what_if_t_mm=(0.0, 0.0, 25.0))
        assert "25.0 mm" in s.info.errors.content  # te
        est = s.view._nodes["object_est"].position
        gt = s.view._nodes["object_gt"].position
        assert np.linalg.norm(np.asarray(est) - np.asarray(gt)) == pytest.approx(0.025, abs=1e-6)
        np.testing.assert_allclose(
            s.view.gripper_pose, r.poses.T_w2o_est @ r.T_o2g, atol=1e-12
        )  # the gripper follows the estimate
    finally:
        s.close()
        s.client.server.stop()


def test_leaving_mid_replay_frees_the_work(data, pool) -> None:
    s = _session(data, pool)
    try:
        _select_a_grasp_that_closes(s)
        s.player.speed = 0.05  # a long replay
        job = s.run_trial()
        assert job.done.wait(20)
        time.sleep(0.1)
        assert s.player.playing
        s.close()
        time.sleep(0.3)
        assert not s.player._thread.is_alive()
        assert job.cancelled.is_set()
    finally:
        s.client.server.stop()


def test_a_superseded_trial_never_shows_its_outcome(data, pool) -> None:
    """Run, then Run again on another grasp: the first trial's late end changes nothing."""
    s = _session(data, pool)
    try:
        s.select(grasp=3, execute_at="gt")
        first = s.run_trial()
        s.select(grasp=5)
        second = s.run_trial()
        assert not second.cancelled.is_set()
        _wait_played(s)
        label = s.trial_panel.outcome.content
        assert first.done.wait(30)
        # run_trial cancels a first trial still running; had it ended before seeing the cancel,
        # its done callback would come now, with an outcome
        first.cancelled.set()
        first.outcome = dataclasses.replace(second.outcome, outcome="collision", reason="late")
        first.error = None
        s._trial_done(first, s.resolved)
        assert s.trial_panel.outcome.content == label
        assert s.trial.job is second
    finally:
        s.close()
        s.client.server.stop()


def test_export_writes_recording_and_page(data, pool, tmp_path: Path) -> None:
    s = _session(data, pool, tmp_path)
    try:
        with pytest.raises(ValueError, match="run a trial first"):
            s.export()
        s.select(grasp=2)
        s.run_trial()
        _wait_played(s)
        out = Path(s.export())
        rec = out / "recording.viser"
        assert rec.stat().st_size > 10_000
        assert (out / "index.html").stat().st_size > 100_000  # viser's static client
        assert "playbackPath=recording.viser" in (out / "open.html").read_text()
        meta = json.loads((out / "replay.json").read_text())
        assert meta["outcome"] == s.trial.job.outcome.outcome
        assert meta["n_frames"] == len(s.trial.job.frames)
        assert meta["viser_version"] == viser.__version__
        # the self-contained page holds the recording (opens from disk: no fetch)
        page = (out / "replay.html").read_text()
        assert "window.__VISER_EMBED_DATA__=" in page and len(page) > rec.stat().st_size
        # the page carries the outcome, its reason (the label's) and the legend
        assert 'data-caption="1"' in page and 'data-legend="compact"' in page
        assert html.escape(meta["reason"]) in page and meta["reason"]
        assert (
            meta["reason"] in s.trial_panel.outcome.content
            or html.escape(meta["reason"]) in s.trial_panel.outcome.content
        )
        # the replay as videos rendered on the server: decodable, one frame per sample
        import av
        from PIL import Image

        with av.open(str(out / "replay.mp4")) as video:
            decoded = list(video.decode(video=0))
        assert len(decoded) == len(s.trial.job.frames)
        assert decoded[0].width == 720 and decoded[0].height == 540
        gif = Image.open(out / "replay.gif")
        assert gif.n_frames == (len(s.trial.job.frames) + 1) // 2
        # the GT object's green is in the picture
        px = np.asarray(decoded[-1].to_image()).reshape(-1, 3).astype(int)
        green = (abs(px[:, 1] - 170) < 40) & (px[:, 0] < 90) & (px[:, 2] < 110)
        assert green.sum() > 500
        archive = out.with_suffix(".zip")
        assert s.client.downloads == [(archive.name, archive.stat().st_size)]
        import zipfile

        names = set(zipfile.ZipFile(archive).namelist())
        expected = {"replay.html", "recording.viser", "index.html", "open.html", "replay.json"}
        expected |= {"replay.mp4", "replay.gif"}
        assert {f"{out.name}/{n}" for n in expected} <= names
    finally:
        s.close()
        s.client.server.stop()


def test_evaluate_all_runs_the_protocol_plan(data, pool) -> None:
    """Library on every candidate, the library (only) at the GT pose, exactly G_gt at the
    estimate: the plan of graspbench_core.protocol, as the runner runs it."""
    s = _session(data, pool, charts=True)
    try:
        s.select(image=data.images[5])
        s.evaluate_all(wait=True)
        rows = s.live.frame()  # the opening selection's background evaluation may be there too
        rows = rows[rows["obj_id"] == s.resolved.instance.obj_id]
        n = len(s.resolved.grasps)
        lib = rows[rows["stage"] == "library"]
        assert sorted(lib["grasp_id"]) == list(range(n))
        library = set(lib.loc[lib["outcome"] == "success", "grasp_id"])
        gt = rows[rows["stage"] == "gt"]
        assert set(gt["grasp_id"]) == library  # not every candidate
        gt_ok = set(gt.loc[gt["outcome"] == "success", "grasp_id"])
        assert set(rows[rows["stage"] == "est"]["grasp_id"]) == gt_ok  # S_est's definition
        o = s.outcomes_for(s.resolved)
        assert set(o.gt) == library and set(o.library) == set(range(n))
        if library:  # spot-check one gt outcome against a direct call
            k = min(library)
            s.select(grasp=k, execute_at="gt")
            assert o.gt[k] == _direct(s).outcome
        # the side panel draws the evaluation's rows
        plots = s.open_charts()
        bars = [t for t in plots.outcomes.figure.data if t.type == "bar"]
        total = sum(int(np.sum(t.text)) for t in bars)
        assert total == len(rows)  # the selected object's rows
    finally:
        s.close()
        s.client.server.stop()


@pytest.mark.slow  # a runner run and the inspector on the same real slice
def test_runner_and_inspector_give_the_same_outcomes(tmp_path, pool, ycbv_dir, grippers_dir):
    """One instance both ways: the runner into a store, the inspector's Evaluate without one:
    the same candidates, the same per-grasp outcomes in every stage, the same S_gen and S_est."""
    from graspbench_core.config import load_config
    from graspbench_core.figures import s_est_table, s_gen_table
    from graspbench_core.runner import run_experiment
    from graspbench_core.store import ResultsStore

    from .conftest import experiment_toml

    cfg = load_config(
        experiment_toml(
            tmp_path / "one.toml", store=tmp_path / "store", objects=(2,), n_candidates=12, seed=0
        )
    )
    run_experiment(cfg, executor="serial")
    stored = ResultsStore.open(cfg.store, read_only=True).read(categorical=False)
    d = InspectorData(ycbv_dir, results=[GDRNPP], grippers_dir=grippers_dir, n_candidates=12)
    s = _session(d, pool)
    try:
        r = s.select(image=(54, 1), inst=0, gripper="franka", estimator="gdrnppso")
        assert r.instance.obj_id == 2 and r.selection.condition == "gt->gt"
        s.evaluate_all(wait=True)
        live = s.live.frame()
        live = live[live["obj_id"] == 2]  # not the opening selection's background evaluation
        shown = s.model.s_est(s.resolved)  # the S_est the page shows for the selection
        shown_robust = s.model.s_est(s.resolved, robust=True)
        assert "S_est, robust grasps" in s.info.errors.content
    finally:
        s.close()
        s.client.server.stop()
    keys = ["task_id", "stage", "grasp_id"]
    mine = stored[(stored["stage"] == "library") | (stored["scene_id"] == 54)]
    cols = [*keys, "outcome", "phase", "n_steps", "reason", "width_m", "settings_hash", "seed"]
    cols.append("robust")  # the same knife-edge check on both sides
    a = mine[cols].sort_values(keys).reset_index(drop=True)
    b = live[cols].sort_values(keys).reset_index(drop=True)
    assert len(a) > 12 and (a["stage"] == "est").any()
    assert a.astype(str).equals(b.astype(str)), a.compare(b)
    assert s_gen_table(mine)["s_gen"].tolist() == s_gen_table(live)["s_gen"].tolist()
    assert s_est_table(mine)["s_est"].tolist() == s_est_table(live)["s_est"].tolist()
    stored = s_est_table(mine)
    value = float(stored.loc[stored["scene_id"] == 54, "s_est"].iloc[0])
    assert shown == pytest.approx(value) or (shown is None and np.isnan(value))
    robust = s_est_table(mine, robust_only=True)
    value = float(robust.loc[robust["scene_id"] == 54, "s_est"].iloc[0])
    assert shown_robust == pytest.approx(value) or (shown_robust is None and np.isnan(value))


def test_serve_config_without_a_store_is_the_runners_experiment(
    tmp_path, pool, ycbv_dir, grippers_dir
):
    """`serve CONFIG` without a store and `run CONFIG` on a real YCB-V experiment with a
    non-default seed, the measured YCB masses and a real reconstruction planned on: the same
    candidate poses, the same rows in every stage (``library_on_gt`` included) and the same
    S_est; Info names the experiment's settings."""
    from graspbench_core.config import load_config
    from graspbench_core.figures import s_est_table
    from graspbench_core.grasps import GraspSet, store_candidates_path
    from graspbench_core.runner import run_experiment
    from graspbench_core.store import ResultsStore

    from .conftest import experiment_toml

    recon = ycbv_dir / "recon" / "berkeley_poisson"
    path = experiment_toml(
        tmp_path / "exp.toml",
        store=tmp_path / "store",
        objects=(6,),
        n_candidates=10,
        seed=5,
        conditions=("recon->recon",),
        results=None,
        extra=f'[[estimators]]\nname = "gdrn_on_poisson"\nmesh = "berkeley_poisson"\n'
        f'results = "{GDRNPP}"\n\n[trial]\nobject_mass = "ycb"\n',
    )
    text = path.read_text().replace(
        "[mesh_sources]\n", f'[mesh_sources]\nberkeley_poisson = "{recon}"\n'
    )
    path.write_text(text)
    cfg = load_config(path)
    run_experiment(cfg, executor="serial")
    stored = ResultsStore.open(cfg.store, read_only=True).read(categorical=False)
    d = InspectorData.from_config(cfg)  # no store: the results cache of this experiment
    assert "seed 5" in d.settings_summary() and "object_mass = ycb" in d.settings_summary()
    assert d.gripper_names()[0] == "franka"
    assert d.conditions("gdrn_on_poisson") == ["berkeley_poisson->berkeley_poisson"]
    s = _session(d, pool)
    try:
        r = s.select(
            image=(48, 1),
            inst=1,
            gripper="franka",
            estimator="gdrn_on_poisson",
            condition="berkeley_poisson->berkeley_poisson",
        )
        assert r.instance.obj_id == 6 and r.plan_mesh == "berkeley_poisson"
        runner_grasps = GraspSet.load(
            store_candidates_path(cfg.store, "berkeley_poisson", "franka", 6)
        )
        np.testing.assert_array_equal(r.grasps.T_o2g, runner_grasps.T_o2g)
        np.testing.assert_array_equal(r.grasps.width_m, runner_grasps.width_m)
        assert "seed 5" in s.info.summary.content
        s.evaluate_all(wait=True)
        live = s.live.frame()
        shown = s.model.s_est(s.resolved)
    finally:
        s.close()
        s.client.server.stop()
    keys = ["task_id", "stage", "grasp_id"]
    mine = stored[stored["mesh_source"] == "berkeley_poisson"]  # (the GT library: S_gen only)
    mine = mine[mine["stage"].isin(["library", "library_on_gt"]) | (mine["scene_id"] == 48)]
    cols = [*keys, "outcome", "phase", "n_steps", "reason", "width_m", "settings_hash", "seed"]
    cols += ["robust", "object_mass_kg", "condition", "estimator", "mesh_source", "est_mesh"]
    a = mine[cols].sort_values(keys).reset_index(drop=True)
    b = live[cols].sort_values(keys).reset_index(drop=True)
    assert set(a["stage"]) >= {"library", "library_on_gt", "gt"}
    assert len(a) == len(b), (a.groupby("stage").size(), b.groupby("stage").size())
    assert a.astype(str).equals(b.astype(str)), a.compare(b)
    table = s_est_table(mine)
    value = float(table.loc[table["scene_id"] == 48, "s_est"].iloc[0])
    assert shown == pytest.approx(value) or (shown is None and np.isnan(value))


def test_bad_dataset_page_still_builds(tmp_path: Path, pool) -> None:
    d = InspectorData(tmp_path)
    s = _session(d, pool)
    try:
        assert "models_info.json" in s.info.data_problems.content
        assert s.run_trial() is None
        assert 'data-outcome="error"' in s.trial_panel.outcome.content
    finally:
        s.close()
        s.client.server.stop()


def test_player_plays_in_time_order_and_seeks() -> None:
    shown: list[tuple[int, float]] = []
    eye = np.eye(4)
    frames = [TrialFrame(i / 60, "close", eye, np.zeros(1), eye) for i in range(30)]
    p = ReplayPlayer(lambda f, i, n: shown.append((i, f.t_s)))
    try:
        p.speed = 2.0
        p.load(None, frames)
        t0 = time.perf_counter()
        while p.playing and time.perf_counter() - t0 < 5:
            time.sleep(0.01)
        elapsed = time.perf_counter() - t0
        idx = [i for i, _ in shown]
        assert idx == sorted(idx) and idx[0] == 0 and idx[-1] == 29
        assert 0.2 < elapsed < 1.5  # 0.48 s of replay at 2x is ~0.25 s
        p.seek(10)
        assert shown[-1] == (10, frames[10].t_s) and not p.playing
    finally:
        p.stop()


def test_a_trial_error_shows_error_and_its_reason(data, pool) -> None:
    from dataclasses import replace

    s = _session(data, pool)
    try:
        good = s.trial_request()
        bad = replace(good, width_m=float("nan"))  # the trial refuses it with a reason
        s.trial_request = lambda r=None: bad
        job = s.run_trial()
        assert job.done.wait(20)
        direct = run_trial(
            bad.spec, bad.mesh, bad.T_w2o, bad.T_w2g, bad.width_m, settings=bad.settings
        )
        assert direct.outcome == "error" and "width_m" in direct.reason
        assert job.outcome.outcome == "error" and job.outcome.reason == direct.reason
        end = time.perf_counter() + 5
        while 'data-outcome="error"' not in s.trial_panel.outcome.content:
            assert time.perf_counter() < end
            time.sleep(0.02)
        import html

        assert html.escape(direct.reason) in s.trial_panel.outcome.content
    finally:
        s.close()
        s.client.server.stop()


def test_store_outcomes_are_shown_and_a_mismatch_is_flagged(
    data, pool, tmp_path, ycbv_dir, grippers_dir
):
    from graspbench_core.store import ResultsStore

    # rows of a real evaluation, written to a store as the runner would
    s = _session(data, pool)
    try:
        s.select(image=data.images[5])
        s.evaluate_all(wait=True)
        rows = s.live.frame()
        sel = s.selection
        n_gt = int((rows["stage"] == "gt").sum())
    finally:
        s.close()
        s.client.server.stop()
    rows = rows.assign(task_id="t1")
    # tamper one gt outcome so the live rerun disagrees with the store
    assert n_gt > 0, "the selection has no library grasp to run at the GT pose"
    k = int(rows.loc[rows["stage"] == "gt", "grasp_id"].min())
    i = rows.index[(rows["stage"] == "gt") & (rows["grasp_id"] == k)][0]
    real = rows.loc[i, "outcome"]
    fake = "collision" if real != "collision" else "success"
    rows.loc[i, "outcome"] = fake
    rows.loc[i, "error_reason"] = ""
    store = ResultsStore.open(
        tmp_path / "store",
        config_hash="h",
        settings={"sampling": {"n_candidates": data.n_candidates, "seed": data.seed}},
    )
    store.write_task("t1", rows)
    d2 = InspectorData(
        ycbv_dir, results=[GDRNPP], grippers_dir=grippers_dir, store=tmp_path / "store"
    )
    assert d2.problems == [] and len(d2.store_rows) == len(rows)
    assert d2.sampling() == (data.n_candidates, data.seed)
    s2 = _session(d2, pool)
    try:
        r = s2.select(**{f: getattr(sel, f) for f in ("image", "inst", "gripper")}, grasp=k)
        assert len(r.grasps) == data.n_candidates
        o = s2.outcomes_for(r)
        assert o.gt[k] == fake and len(o.gt) == n_gt
        s2.select(execute_at="gt")
        job = s2.run_trial()
        assert job.done.wait(20)
        end = time.perf_counter() + 5
        while "stored:" not in s2.trial_panel.outcome.content:
            assert time.perf_counter() < end
            time.sleep(0.02)
        html = s2.trial_panel.outcome.content
        assert f'data-outcome="{real}"' in html and f"stored: <b>{fake}</b>" in html
        assert "mismatch" in html
    finally:
        s2.close()
        s2.client.server.stop()


def test_a_store_candidate_set_of_another_gripper_model_is_not_used(
    data, tmp_path: Path, ycbv_dir: Path, grippers_dir: Path
) -> None:
    """The runner's cached candidates are reused only for the same gripper model; otherwise the
    page says so (grasp ids would not mean the store's) and samples its own."""
    from graspbench_core.store import ResultsStore

    obj_id = data.image_instances(*data.images[0])[0].obj_id
    own = data.grasps("gt", "franka", obj_id)
    assert own.gripper_model_source == "real"
    ResultsStore.open(tmp_path / "store", config_hash="h")
    path = tmp_path / "store" / "grasps" / "gt" / "franka" / f"obj_{obj_id:06d}.npz"
    dataclasses.replace(own, gripper_model_source="approximate", gripper_urdf_hash="x").save(path)
    d2 = InspectorData(
        ycbv_dir, results=[GDRNPP], grippers_dir=grippers_dir, store=tmp_path / "store",
        n_candidates=data.n_candidates,
    )  # fmt: skip
    again = d2.grasps("gt", "franka", obj_id)
    assert again.gripper_model_source == "real"
    np.testing.assert_array_equal(again.T_o2g, own.T_o2g)
    assert any("sampled for gripper model franka (approximate" in p for p in d2.problems)


def test_evaluations_are_shared_by_every_tab_and_kept_across_restarts(
    tmp_path, pool, ycbv_dir, grippers_dir, monkeypatch
):
    """Without --store, Evaluate all fills a results cache of the server's (a store under the
    per-user cache): another tab sees the outcomes without evaluating, and so does a new server
    on the same dataset and settings."""
    monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path / "cache"))
    from graspbench_core.store import ResultsStore

    def new_data() -> InspectorData:
        return InspectorData(ycbv_dir, results=[GDRNPP], grippers_dir=grippers_dir, n_candidates=8)

    d = new_data()
    sel = {"image": (54, 1), "inst": 0, "gripper": "franka", "estimator": "gdrnppso"}
    a, b = _session(d, pool), _session(d, pool)
    try:
        r = a.select(**sel)
        assert a.outcomes_for(r).gt == {}  # nothing evaluated yet
        ev = a.evaluate_all(wait=True)  # follows the selection's background evaluation
        assert ev is not None and not ev.error
        mine = a.outcomes_for(r)
        assert mine.library and set(mine.library) == set(range(8))
        theirs = b.outcomes_for(b.select(**sel))  # the other tab: known, nothing to evaluate
        assert b._following is None
        assert (theirs.library, theirs.gt, theirs.est) == (mine.library, mine.gt, mine.est)
    finally:
        for s in (a, b):
            s.close()
            s.client.server.stop()
    cached = ResultsStore.open(d.results_cache_path(), read_only=True).read(categorical=False)
    tasks = set(ev.rows["task_id"].astype(str))
    assert len(cached[cached["task_id"].astype(str).isin(tasks)]) == len(ev.rows)
    d2 = new_data()  # a server restart
    assert d2.results_cache_path() == d.results_cache_path()
    c = _session(d2, pool)
    try:
        again = c.outcomes_for(c.select(**sel))
        assert (again.library, again.gt, again.est) == (mine.library, mine.gt, mine.est)
    finally:
        c.close()
        c.client.server.stop()


def test_the_scene_shows_every_instance_once_after_switches(data, pool) -> None:
    """Switching instances (and images) rebuilds the grey context: the selection is drawn once
    (green / red), every other GT instance of the image once in grey, none missing."""
    s = _session(data, pool)
    try:
        image = max(data.images, key=lambda im: len(data.image_instances(*im)))
        insts = data.image_instances(*image)
        assert len(insts) >= 4
        order = [0, 2, 1, 3, 0]
        for k in order:
            r = s.select(image=image, inst=k)
            ctx = sorted(n for n in s.view._nodes if n.startswith("ctx:"))
            expected = sorted(f"ctx:inst{i.inst}_obj{i.obj_id}" for i in insts if i.inst != k)
            assert ctx == expected, (k, ctx)
            assert r.instance.inst == k and "object_gt" in s.view._nodes
        other = next(im for im in data.images if im != image)
        s.select(image=other, inst=0)
        ctx = sorted(n for n in s.view._nodes if n.startswith("ctx:"))
        n_other = len(data.image_instances(*other))
        assert len(ctx) == n_other - 1
    finally:
        s.close()
        s.client.server.stop()


class _Camera:
    """A client camera standing in for the browser's (position, look_at, up_direction)."""

    def __init__(self) -> None:
        self.position = (1.0, 2.0, 3.0)
        self.look_at = (0.0, 0.0, 0.0)
        self.up_direction = (0.0, 0.0, 1.0)


def test_view_toggles_styles_and_the_error_line(data, pool) -> None:
    """Each part hides and shows; the GT object is drawn as asked, and
    translucent by itself while an overlay is on; a labelled line joins GT and estimate."""
    import trimesh

    from app.view.scene import GT_TRANSLUCENT_OPACITY, PARTS

    s = _session(data, pool)
    try:
        r = s.select(estimator=WHAT_IF, condition="gt->gt", what_if_t_mm=(0.0, 12.0, 0.0))
        nodes = s.view._nodes
        label = nodes["error_label"]
        assert label.text == f"error: {r.errors.te_mm:.1f} mm, {r.errors.re_deg:.1f} deg"
        assert "12.0 mm" in label.text
        line = np.asarray(nodes["error_line"].points).reshape(2, 3)
        np.testing.assert_allclose(line[0], r.poses.T_w2o_gt[:3, 3], atol=1e-6)
        np.testing.assert_allclose(line[1], r.poses.T_w2o_est[:3, 3], atol=1e-6)
        for part in PARTS:
            s.set_visible(part, False)
        assert not nodes["object_gt"].visible and not nodes["object_est"].visible
        assert not nodes["error_line"].visible and not nodes["gripper_gt"].visible
        assert not nodes["candidates"].visible and not nodes["selected"].visible
        assert all(not n.visible for k, n in nodes.items() if k.startswith("ctx:"))
        assert not nodes["gripper_est"].visible  # hideable while inspecting
        assert not nodes["object_est_wire"].visible and not nodes["label_est"].visible
        s.select(inst=1)  # rebuilt nodes keep the toggles
        assert not s.view._nodes["object_gt"].visible
        assert all(not n.visible for k, n in s.view._nodes.items() if k.startswith("ctx:"))
        for part in PARTS:
            s.set_visible(part, True)
        assert s.view._nodes["object_gt"].visible and s.view._nodes["gripper_gt"].visible
        s.set_gt_style("wireframe")
        assert s.view._nodes["object_gt"].wireframe
        s.set_gt_style("solid")
        assert s.view._nodes["object_gt"].opacity is None
        s.view.set_overlay(trimesh.creation.box(extents=(0.05, 0.05, 0.05)), np.eye(4))
        assert s.view.effective_gt_style() == "translucent"
        assert s.view._nodes["object_gt"].opacity == GT_TRANSLUCENT_OPACITY
        assert {"colorbar", "colorbar_low", "colorbar_high"} <= set(s.view._nodes)
        s.view.set_overlay(None, np.eye(4))
        assert s.view._nodes["object_gt"].opacity is None
        assert "colorbar" not in s.view._nodes
    finally:
        s.close()
        s.client.server.stop()


def test_camera_frames_each_selection_until_the_user_moves_it(data, pool) -> None:
    """A selection change frames the object and the gripper (both in front of the camera,
    within 1 m); once the user moved the camera it stays; "Frame the grasp" looks at the
    executed TCP; "Re-frame on selection change" frames again."""
    s = _session(data, pool)
    try:
        s.client.camera = cam = _Camera()
        r = s.select(inst=1)
        look = np.asarray(cam.look_at)
        assert tuple(cam.position) != (1.0, 2.0, 3.0)
        view = look - np.asarray(cam.position)
        for p in (r.poses.T_w2o_gt[:3, 3], r.T_w2g_exec[:3, 3]):
            d = p - np.asarray(cam.position)
            assert np.dot(d, view) > 0.8 * np.linalg.norm(d) * np.linalg.norm(view)
            assert np.linalg.norm(d) < 1.0
        s._framed_at -= 10.0  # later than the browser's echo of the placement
        s._on_camera_moved(cam.position, cam.look_at)  # the echo: still following
        assert s._follow
        cam.position = (1.0, 2.0, 3.0)  # the user orbits away
        s._on_camera_moved(cam.position, cam.look_at)
        assert not s._follow and not s.view_panel.follow.value
        s.select(grasp=2)
        assert cam.position == (1.0, 2.0, 3.0)
        assert s.frame_grasp()
        np.testing.assert_allclose(cam.look_at, s.resolved.T_w2g_exec[:3, 3])
        assert 0.2 < np.linalg.norm(np.asarray(cam.position) - cam.look_at) < 1.0
        cam.position = (1.0, 2.0, 3.0)
        s._on_follow(True)
        assert tuple(cam.position) != (1.0, 2.0, 3.0)
    finally:
        s.close()
        s.client.server.stop()


def test_outcome_panel_explains_with_numbers_and_a_stale_outcome_is_marked(data, pool) -> None:
    """After a trial the panel states the first touch and the object's motion
    per phase from the trial's own frames; a collision names its penetrating part and depth and
    marks the point in 3D; changing the grasp marks the shown outcome as the previous one's."""
    s = _session(data, pool)
    try:
        _select_a_grasp_that_closes(s)
        job = s.run_trial()
        _wait_played(s)
        story = s.trial_panel.story.content
        touched = [f for f in job.frames if f.contacts]
        assert touched, "a trial that closes touches the object"
        assert f"first touch: **{touched[0].contacts[0][0]}**" in story
        assert f"t = {touched[0].t_s:.2f} s" in story
        for phase in {f.phase for f in job.frames}:
            assert f"| {phase} |" in story
        # the closing phase's motion equals the frames' own numbers
        phases = [f.phase for f in job.frames]
        i = phases.index("close")
        j = next((k for k in range(i, len(phases)) if phases[k] != "close"), len(phases) - 1)
        moved = np.linalg.norm(job.frames[j].T_w2o[:3, 3] - job.frames[i].T_w2o[:3, 3]) * 1e3
        last = j if phases[j] == "close" else j - 1  # the phase's own frames, as the strip
        assert f"| close | {i + 1}–{last + 1} | {moved:.1f} mm |" in story
        # the label's reason is the story's, in its numbers
        from graspbench_core.trial_story import story_reason, trial_story

        reason = story_reason(trial_story(job.frames, job.outcome.result), job.outcome.outcome)
        assert reason and html.escape(reason) in s.trial_panel.outcome.content
        s.select(grasp=(s.selection.grasp + 1) % len(s.resolved.grasps))
        content = s.trial_panel.outcome.content
        assert f'data-stale-outcome="{job.outcome.outcome}"' in content
        assert 'data-outcome=""' in content
        # a collision: part, depth and the magenta point
        for k in range(len(s.resolved.grasps)):
            s.select(grasp=k, execute_at="gt")
            if _direct(s).outcome == "collision":
                break
        else:
            pytest.fail("no candidate of the selection collides")
        job = s.run_trial()
        _wait_played(s)
        pen = job.outcome.result.penetration
        assert pen is not None and pen[2] > 0
        assert (
            f"penetrating: **{pen[0]}**, {pen[2] * 1e3:.1f} mm deep" in s.trial_panel.story.content
        )
        assert pen[0] in job.outcome.reason  # the reason names the same part
        assert f"collision: {pen[0]} {pen[2] * 1e3:.1f} mm inside" in s.trial_panel.outcome.content
        np.testing.assert_allclose(s.view._nodes["penetration"].position, pen[1], atol=1e-6)
        if "before the target" in job.outcome.reason:  # the replay ends where it collided
            end = np.asarray(job.frames[-1].T_w2g)[:3, 3]
            assert np.linalg.norm(end - s.resolved.T_w2g_exec[:3, 3]) > 1e-3
        if not any(f.contacts for f in job.frames):
            assert "in the approach check" in s.trial_panel.story.content
    finally:
        s.close()
        s.client.server.stop()


def test_replay_defaults_to_quarter_speed_steps_phases_and_pauses_on_contact(data, pool) -> None:
    """0.25x by default; previous / next phase jump to phase starts; with
    "Pause on first contact" the replay stops at the first frame where the gripper touches."""
    from app.view.replay import phase_starts

    s = _session(data, pool)
    try:
        assert s.player.speed == 0.25 and s.trial_panel.speed.value == "0.25x"
        _select_a_grasp_that_closes(s)
        s.player.speed = 4.0
        job = s.run_trial()
        _wait_played(s)
        starts = phase_starts(job.frames)
        assert len(starts) >= 3
        assert "data-phase-marks" in s.trial_panel.phase_marks.content
        s.seek(0)
        seen = [s.step_phase(+1) for _ in range(len(starts) - 1)]
        assert seen == [i for i, _ in starts[1:]]
        assert s.step_phase(-1) == starts[-2][0]
        first_touch = next(i for i, f in enumerate(job.frames) if f.contacts)
        s._on_pause_on_contact(True)
        s.player.load(job)
        end = time.perf_counter() + 20
        while time.perf_counter() < end and s.player.playing:
            time.sleep(0.02)
        assert not s.player.playing
        assert s.player.index == first_touch
    finally:
        s.close()
        s.client.server.stop()


def _shows_the_effect(s: ClientSession) -> None:
    """Every grasp the page's filter lists holds at the GT pose and fails at the estimate."""
    ids = s.select_panel.grasp_ids
    o = s.outcomes_for(s.resolved)
    assert s.selection.grasp_filter == "gt success -> est fail"
    assert len(ids) >= 1
    assert all(o.gt[int(i)] == "success" and o.est[int(i)] != "success" for i in ids)
    assert s.selection.grasp in set(ids.tolist())


@pytest.mark.slow  # the first-view scout evaluates up to a dozen selections
def test_pages_open_on_grasps_that_hold_at_gt_and_fail_at_the_estimate(
    tmp_path, monkeypatch, pool, ycbv_dir, grippers_dir
) -> None:
    """On the real slice with GDRNPP and nothing known yet: the scout evaluates
    likely selections in the background; an untouched page moves to what it finds, a page whose
    user chose something stays; a new page opens there; the evaluations stay in the cache."""
    from app.model.first_view import first_view_scout, interesting_selection

    monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path / "empty-cache"))
    d = InspectorData(ycbv_dir, results=[GDRNPP], grippers_dir=grippers_dir, n_candidates=12)
    assert d.known_rows() is None
    a = _session(d, pool, first_view=True)
    b = _session(d, pool, first_view=True)
    try:
        assert "Looking for grasps" in a.info.first_view.content
        b.select(inst=1)
        chosen = b.selection
        a.client.camera = cam = _Camera()
        scout = first_view_scout(d, pool)
        scout.start().join(300)
        found = scout.found
        assert found is not None, f"nothing found in {scout.tried} evaluations"
        assert interesting_selection(d, d.known_rows()) == found  # from the shared cache
        sel = found.selection
        want = (sel.image, sel.inst, sel.gripper, sel.estimator, sel.condition)
        got = a.selection
        assert (got.image, got.inst, got.gripper, got.estimator, got.condition) == want
        _shows_the_effect(a)
        # the camera moved too: onto the object (and the gripper beside it)
        assert np.linalg.norm(np.asarray(cam.look_at) - a.resolved.poses.T_w2o_gt[:3, 3]) < 0.1
        assert "First view" in a.info.first_view.content
        assert f"{found.n_est_fail} of {found.n_gt_success}" in a.info.first_view.content
        assert b.selection == chosen
        c = _session(d, pool, first_view=True)
        try:
            assert (c.selection.image, c.selection.inst, c.selection.gripper) == want[:3]
            _shows_the_effect(c)
        finally:
            c.close()
            c.client.server.stop()
    finally:
        for s in (a, b):
            s.close()
            s.client.server.stop()


def test_outcomes_fill_in_the_background_and_an_empty_filter_says_why(data, pool) -> None:
    """The selection's unknown outcomes are computed without a click (progress
    in the Evaluate folder); an empty filter says why and what to do."""
    s = _session(data, pool)
    try:
        image = data.images[3]
        s.select(image=image, inst=0, gripper="robotiq_3f", grasp_filter="gt success -> est fail")
        ev = s._following
        known_before = s.model.instance_rows(s.resolved) is not None
        if not known_before:
            assert ev is not None  # started by the selection, no click
            if ev.running and not len(s.select_panel.grasp_ids):
                assert "computed in the background" in s.select_panel.grasp_info.content
            assert ev.finished.wait(120)
            assert s.eval_panel.status.content.startswith("done:")
        o = s.outcomes_for(s.resolved)
        assert len(o.library) == len(s.resolved.grasps)  # every candidate has its library row
        ids = s.select_panel.grasp_ids
        if len(ids):
            _shows_the_effect(s)
        else:
            text = s.select_panel.grasp_info.content
            assert "no grasp passes the filter" in text
            assert any(k in text for k in ("S_gen 0", "G_gt is empty", "also hold at the estimate"))
        s.select(estimator=WHAT_IF, condition="gt->gt")
        assert "what-if pose is not evaluated" in s.select_panel.grasp_info.content
        assert s._following is None  # a what-if pose starts no evaluation
    finally:
        s.close()
        s.client.server.stop()


def test_charts_answer_from_every_known_row(data, pool) -> None:
    """With known rows (the shared cache, every evaluation of the server) the
    charts show S_est against each of the six errors for every known instance of the gripper,
    the selection ringed; the worst cases are ranked by S_est; bars have axis titles; numbers
    carry 2 decimals."""
    from app.view.panels.plots import worst_by_s_est

    s = _session(data, pool, charts=True)
    try:
        gripper = "robotiq_2f_85"

        def known() -> pd.DataFrame:
            table = metrics.s_est_table(data.known_rows())
            table = table[(table["gripper"] == gripper) & (table["condition"] == "gt->gt")]
            return table[np.isfinite(table["s_est"].astype(float))]

        for image in data.images:  # evaluate instances until two have an S_est (cached rows)
            s.select(image=image, inst=0, gripper=gripper)
            s.evaluate_all(wait=True)
            if len(known()) >= 2:
                break
        plots = s.open_charts()
        df = data.known_rows()
        table = known()
        assert len(table) >= 2
        fig = plots.s_est.figure
        titles = [a.text for a in fig.layout.annotations]
        assert len(titles) == 6
        # a rho, or why there is none: never "rho = nan"
        want = "ρ = " if len(table) >= 3 else "ρ needs 3"
        assert all(want in t or "ρ undefined" in t for t in titles), titles
        n_points = sum(len(t.x) for t in fig.data if t.name != "selected instance")
        assert n_points == 6 * len(table)  # every known instance, in each of the six panels
        inst = s.resolved.instance
        ring = [t for t in fig.data if t.name == "selected instance"]
        assert len(ring) == 6
        mine = table[(table["scene_id"] == inst.scene_id) & (table["im_id"] == inst.im_id)]
        if len(mine):
            assert list(ring[0].y) == pytest.approx(list(mine["s_est"]))
        assert "%{y:.2f}" in fig.data[0].hovertemplate
        worst = worst_by_s_est(df, gripper=gripper, estimator=s.selection.estimator)
        values = [float(label.split()[1]) for label, _ in worst]
        assert values == sorted(values) and worst[0][0].startswith("S_est ")
        assert plots.worst.options[1:] == tuple(label for label, _ in worst)
        # rows arriving re-rank nothing under the cursor; another gripper (or a pick) does
        shown = plots.worst.options
        plots.set_worst(list(reversed(worst)), key=plots._worst_key)
        assert plots.worst.options == shown
        plots.set_worst(list(reversed(worst)), key=("franka", "x", "gt->gt", True))
        assert plots.worst.options[1:] == tuple(label for label, _ in reversed(worst))
        bars = plots.outcomes.figure.layout
        assert bars.xaxis.title.text and bars.yaxis.title.text == "share of trials"
        assert plots.s_gen.figure.layout.yaxis.title.text.startswith("S_gen")
    finally:
        s.close()
        s.client.server.stop()


def test_a_pushed_away_no_contact_says_so() -> None:
    """The label's reason agrees with the story: a finger touched and the object went 30 mm
    while closing, no finger holds it after: "pushed away", with who, when and how far; with
    nothing touching: "closed on air"."""
    from graspbench_core.trial_story import story_reason, trial_story

    eye = np.eye(4)
    frames = []
    for k in range(31):
        T = np.eye(4)
        T[0, 3] = 0.001 * k  # 1 mm a frame while closing: 30 mm in all
        contacts = (("finger_2", (0.0, 0.0, 0.0)),) if 7 <= k <= 12 else ()
        frames.append(TrialFrame(k / 60, "close", eye, np.zeros(1), T, contacts))

    class Result:
        n_fingers_in_contact = 0
        displacement_m = float("nan")
        rotation_deg = float("nan")
        penetration = None

    reason = story_reason(trial_story(frames, Result()), "no_contact")
    assert reason.startswith("pushed away: finger_2 touched at 0.12 s")
    assert "moved 30 mm" in reason and "0 fingers hold it after the close" in reason
    still = [TrialFrame(f.t_s, f.phase, eye, f.joint_q, eye, ()) for f in frames]
    assert "closed on air" in story_reason(trial_story(still, Result()), "no_contact")


def test_demo_results_are_the_experiments_gt_rows_and_fill_the_known_rows(
    tmp_path, monkeypatch, ycbv_dir, grippers_dir
):
    """The background run of an experiment reduced to gt->gt (real YCB-V, a real
    reconstruction configured beside): its rows are the full run's gt->gt and GT-library rows,
    row for row but wall times; the inspector shows them beside its cache and is told."""
    from app.model.demo_results import DemoResults
    from graspbench_core.config import load_config
    from graspbench_core.runner import run_experiment
    from graspbench_core.store import ResultsStore

    from .conftest import experiment_toml

    monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path / "cache"))
    recon = ycbv_dir / "recon" / "berkeley_poisson"
    path = experiment_toml(
        tmp_path / "exp.toml",
        store=tmp_path / "full",
        objects=(6,),
        n_candidates=8,
        conditions=("gt->gt", "recon->recon"),
        extra=f'[[estimators]]\nname = "on_poisson"\nmesh = "berkeley_poisson"\n'
        f'results = "{GDRNPP}"\n',
    )
    path.write_text(
        path.read_text().replace(
            "[mesh_sources]\n", f'[mesh_sources]\nberkeley_poisson = "{recon}"\n'
        )
    )
    cfg = load_config(path)
    run_experiment(cfg, executor="serial")
    full = ResultsStore.open(cfg.store, read_only=True).read(categorical=False)
    d = InspectorData.from_config(cfg)
    told = []
    bg = DemoResults(cfg, workers=1, on_rows=lambda: (told.append(1), d.rows_changed()))
    d.add_row_source(bg.rows)
    d.background_note = bg.describe
    assert "starting" in d.rows_note()
    bg.start().join(600)
    assert bg.done.is_set() and not bg.error, bg.error
    assert told and "complete" in d.rows_note()
    mine = bg.rows()
    assert set(mine["condition"].astype(str)) <= {"gt->gt", ""}
    assert set(mine["mesh_source"].astype(str)) == {"gt"}
    want = full[(full["mesh_source"] == "gt") & full["condition"].isin(["gt->gt", ""])]
    keys = ["task_id", "stage", "grasp_id"]
    a = want.drop(columns=["wall_time_s"]).sort_values(keys).reset_index(drop=True)
    b = mine.drop(columns=["wall_time_s"]).sort_values(keys).reset_index(drop=True)
    assert len(a) and a.astype(str).equals(b.astype(str)), a.compare(b)
    known = d.known_rows()
    assert len(known) == len(mine)  # nothing evaluated in the cache yet: the run's rows


def test_what_if_is_a_mode_that_starts_at_the_estimate_and_sweeps(data, pool) -> None:
    """The sliders start at the estimate's own error (they reproduce its pose); moving one
    turns what-if mode on without touching the Estimator dropdown; Reset returns to the
    estimate; the tolerance sweep runs the grasp at 0-2x that error with the experiment's
    settings (1x: the est trial itself) and refuses a what-if pose."""
    from app.model.poses import what_if_T_c2o
    from app.model.sweeps import SWEEP_STEPS

    s = _session(data, pool)
    try:
        r = s.select(estimator="gdrnppso", condition="gt->gt", grasp=0)
        assert r.T_c2o_est is not None and r.estimate_error is not None
        t, rot = s.whatif.get()
        T = what_if_T_c2o(r.instance.T_c2o_gt, t, rot)
        assert np.linalg.norm(T[:3, 3] - r.T_c2o_est[:3, 3]) < 1.5e-3  # 0.5 mm slider steps
        assert not s.whatif.mode.value and not s.selection.what_if
        moved = (t[0] + 5.0, t[1], t[2])
        s._on_what_if(moved, rot)  # the user drags tx
        assert s.selection.what_if and s.selection.estimator == "gdrnppso"
        assert s.select_panel.estimator.value == "gdrnppso" and s.whatif.mode.value
        assert "What-if mode" in s.what_if_banner.content
        np.testing.assert_allclose(
            s.resolved.T_c2o_est, what_if_T_c2o(r.instance.T_c2o_gt, moved, rot), atol=1e-12
        )
        s.tolerance_sweep("the estimate's error", wait=True)
        assert "cannot sweep" in s.whatif.sweep_status.content
        assert "what-if mode off" in s.whatif.sweep_status.content
        s.reset_what_if()
        assert not s.selection.what_if and not s.whatif.mode.value
        assert s.what_if_banner.content == ""
        np.testing.assert_allclose(s.resolved.T_c2o_est, r.T_c2o_est, atol=1e-12)
        s.tolerance_sweep("the estimate's error", wait=True)
        sweep = s.last_sweep
        assert sweep is not None and len(sweep.outcomes) == SWEEP_STEPS
        assert sweep.scales[5] == pytest.approx(1.0)
        s.trial_panel.full_lift.value = False  # the experiment's settings: the stored trial
        direct = _direct(s)  # the grasp at the estimate
        assert sweep.outcomes[5] == direct.outcome
        assert sweep.summary() in s.whatif.sweep_status.content
        assert s.whatif.sweep_plot is not None
    finally:
        s.close()
        s.client.server.stop()


def test_overlay_of_a_real_reconstruction_reads_and_follows_the_condition(tmp_path, pool, ycbv_dir):
    """The real Poisson reconstruction of the tuna can: the overlay's numbers are the
    registration's (mean and 95th percentile distance to the GT surface), its colours run to
    the 95th percentile (on the colour bar) or a fixed range, it is the condition's
    reconstruction under recon->recon and labelled as another one's under gt->gt."""
    import json

    from app.view.panels.overlay import CONDITION
    from graspbench_core.config import load_config

    from .conftest import experiment_toml

    recon = ycbv_dir / "recon" / "berkeley_poisson"
    reg = json.loads((recon / "registration.json").read_text())["6"]
    path = experiment_toml(
        tmp_path / "exp.toml",
        store=tmp_path / "store",
        objects=(6,),
        conditions=("gt->gt", "recon->recon"),
        extra=f'[[estimators]]\nname = "on_poisson"\nmesh = "berkeley_poisson"\n'
        f'results = "{GDRNPP}"\n',
    )
    path.write_text(
        path.read_text().replace(
            "[mesh_sources]\n", f'[mesh_sources]\nberkeley_poisson = "{recon}"\n'
        )
    )
    d = InspectorData.from_config(load_config(path))
    s = _session(d, pool)
    try:
        s.select(image=(48, 1), inst=1, estimator="on_poisson",
                 condition="berkeley_poisson->berkeley_poisson")  # fmt: skip
        s.set_overlay(CONDITION)
        text = s.overlay.stats.content
        assert "**berkeley_poisson**: the selected condition's reconstruction" in text
        mean = float(re.search(r"mean (\d+\.\d+) mm", text)[1])
        p95 = float(re.search(r"95% (\d+\.\d+) mm", text)[1])
        assert abs(mean - reg["recon_to_gt_mean_mm"]) < 0.35, (mean, reg)
        assert abs(p95 - reg["recon_to_gt_p95_mm"]) < 0.6, (p95, reg)
        high = s.view._nodes["colorbar_high"].text
        assert f">= {p95:.1f} mm from GT (95th percentile)" == high
        assert s.overlay.histogram is not None and s.overlay.histogram.visible
        s.set_overlay_range("fixed 5 mm")
        assert s.view._nodes["colorbar_high"].text == ">= 5.0 mm from GT"
        s.select(estimator="gdrnppso", condition="gt->gt")
        assert "uses no reconstruction" in s.overlay.stats.content
        s.set_overlay("berkeley_poisson")
        assert "not the selected condition's (gt->gt)" in s.overlay.stats.content
    finally:
        s.close()
        s.client.server.stop()


@pytest.mark.slow  # a dozen whole-lift trials on one worker
def test_a_click_waiting_for_a_worker_says_queued(data) -> None:
    """One busy worker: a Run trial click says "queued (n ahead)" until the worker takes it,
    then runs; the timing line says how long it waited."""
    one = TrialPool(1, kind="thread", interactive_workers=0)
    s = _session(data, one)
    try:
        for image in data.images:  # a grasp that holds: the whole lift, the longest trials
            s.select(image=image, inst=0, gripper="robotiq_2f_85")
            try:
                _select_a_grasp_that_closes(s, "success")
                break
            except pytest.fail.Exception:
                continue
        req = s.trial_request()
        busy = [one.submit(req) for _ in range(12)]  # the worker's and 11 queued first
        job = s.run_trial()
        deadline = time.perf_counter() + 30
        while "queued" not in s.trial_panel.phase.content and time.perf_counter() < deadline:
            time.sleep(0.05)
        assert re.search(r"queued \(\d+ ahead\)", s.trial_panel.phase.content)
        assert job.done.wait(120) and all(b.done.wait(120) for b in busy)
        _wait_played(s)
        assert "waited" in s.trial_panel.timing.content
        assert s.trial_panel.outcome.content.count('data-outcome="') == 1
    finally:
        s.close()
        s.client.server.stop()
        one.shutdown()
